"""Advice operators on hand-made executions: what each does to the commands, executed on a
repeat (update execute) and credited to the datapoints (update credit), and what is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lfd_learner.command import Command, Limits
from lfd_learner.controller import Controller
from lfd_learner.geometry import Pose2D
from lfd_learner.learner import AdvisedPolicy
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.operators import LEAD, OPERATORS, SPEED, TURN, Advice, OperatorError, advice_of, offset
from lfd_learner.policy import Action, NearestNeighbourPolicy, PolicyOptions, targets

DT = 0.04
# phi, phi_dot, theta_dot, d, d_dot, dr_dot: the ball's bearing drifts by 0.01 + 0.02 rad a step
OBSERVATION = np.array([0.3, 0.01, 0.02, 2.0, -0.05, 0.04])
DRIFT = (0.01 + 0.02) / DT  # rad/s


@pytest.mark.parametrize(("text", "kind", "u"), [
    ("lead_more:2", LEAD, 2.0 * DRIFT),
    ("lead_less:1.5", LEAD, -1.5 * DRIFT),
    ("turn_more:0.5", TURN, 0.5 * 1.2),
    ("turn_less:0.25", TURN, -0.25 * 1.2),
    ("faster:0.3", SPEED, 0.3),
    ("slower:0.7", SPEED, -0.7),
])
def test_each_operator_offsets_its_command(text: str, kind: int, u: float) -> None:
    advice = Advice.parse(text)
    assert (advice.operator.kind, str(advice)) == (kind, text)
    assert offset(kind, advice.signed, OBSERVATION, 1.2, DT) == pytest.approx(u, rel=1e-12)


@pytest.mark.parametrize(("text", "message"), [
    ("lead_harder:1", "unknown operator 'lead_harder'"),
    ("lead_more", "expected name:strength"),
    ("lead_more:x", "expected name:strength"),
    ("lead_more:0", r"strength must be in \(0, 5\]"),
    ("lead_more:-1", r"strength must be in \(0, 5\]"),
    ("turn_more:1.5", r"strength must be in \(0, 1\]"),
    ("faster:nan", r"strength must be in \(0, 2\]"),
])
def test_unknown_operators_and_strengths_out_of_range_are_refused(text: str, message: str) -> None:
    with pytest.raises(OperatorError, match=message):
        Advice.parse(text)


def test_per_step_operators_of_a_request() -> None:
    assert advice_of([], [], 3) == [None, None, None]
    assert advice_of(["", "faster"], [0.0, 0.5], 2) == [None, Advice.of("faster", 0.5)]
    with pytest.raises(OperatorError, match="2 operators and 1 strengths for 2 steps"):
        advice_of(["", "faster"], [0.5], 2)
    assert set(OPERATORS) == {"lead_more", "lead_less", "turn_more", "turn_less", "faster", "slower"}


class Constant:
    """A policy that commands the same speeds, as a delta (deltas) or as a command."""

    def __init__(self, command: Command, delta: bool) -> None:
        self.command, self.delta = command, delta

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        if self.delta:
            return Action(Command(previous.v + self.command.v, previous.omega + self.command.omega))
        return Action(self.command)


@pytest.mark.parametrize("delta", [False, True])
def test_an_executed_operator_offsets_the_commands_over_its_steps_and_does_not_integrate(delta: bool) -> None:
    """faster:0.5 at steps 2-4 of a six-step execution: the commands there are 0.5 m/s above the
    policy's, before and after exactly the policy's; a delta policy gets u_t - u_(t-1), so the
    offset does not pile up over the steps."""
    base = Command(0.1 if delta else 1.0, 0.0)
    controller = Controller(None, Limits(v_max=10.0, v_dot_max=1e6), DT)  # limits that do not bind
    controller.policy = AdvisedPolicy(Constant(base, delta), {k: Advice.of("faster", 0.5) for k in (2, 3, 4)},
                                      delta, DT, controller)
    commands = [controller.step(index, Pose2D(0.0, 0.0, 0.0), 1.0, 1.0).command.v for index in range(6)]
    unadvised = [0.1 * (k + 1) for k in range(6)] if delta else [1.0] * 6
    np.testing.assert_allclose(np.array(commands) - unadvised, [0, 0, 0.5, 0.5, 0.5, 0], atol=1e-12)


def memory_of_one_trajectory() -> Memory:
    observations = np.tile(OBSERVATION, (3, 1))
    observations[:, 0] = [0.1, 0.2, 0.3]
    return Memory.from_demonstrations([(1, Trajectory(observations, np.full((3, 2), 0.1),
                                                      np.array([[1.0, 0.5], [1.1, 0.6], [1.2, 0.7]])))])


def test_credited_advice_offsets_a_datapoints_command_or_its_delta_along_its_trajectory() -> None:
    """lead_more:2 on datapoint 1 of a trajectory: its command's omega is offset by 2 * drift; as
    deltas, its delta gains u and the next one loses it (u_1 - u_0, u_2 - u_1), so replayed the
    commands are offset at datapoint 1 alone."""
    memory = memory_of_one_trajectory()
    advice = np.zeros((3, 3))
    advice[1, LEAD] = 2.0
    advised = memory.with_update(advice=advice)
    commands = targets(advised, PolicyOptions(actions="command", dt=DT))
    np.testing.assert_allclose(commands[:, 0] - memory.commands[:, 0], [0, 2.0 * DRIFT, 0], atol=1e-12)
    np.testing.assert_array_equal(commands[:, 1], memory.commands[:, 1])
    deltas = targets(advised, PolicyOptions(actions="delta", dt=DT))
    np.testing.assert_allclose(np.cumsum(deltas[:, 0]) - np.cumsum(memory.actions[:, 0]),
                               [0, 2.0 * DRIFT, 0], atol=1e-12)
    assert targets(memory, PolicyOptions()) is memory.actions  # no advice: the actions themselves


def test_a_policy_acts_with_the_advice_on_its_datapoints() -> None:
    memory = memory_of_one_trajectory()
    advice = np.zeros((3, 3))
    advice[:, SPEED] = -0.25
    options = PolicyOptions(actions="command", dt=DT)
    policy = NearestNeighbourPolicy(memory.with_update(advice=advice), options)
    action = policy.act(memory.observations[2], Command(0.0, 0.0))
    assert action.datapoints == (2, 0)  # the v group's inputs are the same for all: the lowest index
    assert math.isclose(action.command.v, 0.5 - 0.25) and math.isclose(action.command.omega, 1.2)
