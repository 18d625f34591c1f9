"""The pure Learner beyond the paper: its learner options, operators in a critique (credited or
executed on the repeat), approved executions, and refusals that leave the memory as it was."""

from __future__ import annotations

import numpy as np
import pytest
from lfd_learner.command import Command, Limits
from lfd_learner.critique_update import CritiqueError
from lfd_learner.geometry import Pose2D
from lfd_learner.inputs import Inputs
from lfd_learner.learner import Learner
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.memory import APPROVED, DEMONSTRATION, OPERATOR, Memory, Trajectory
from lfd_learner.memory_file import memory_bytes
from lfd_learner.operators import LEAD, Advice
from lfd_learner.policy import local_linear

DT = 0.04
LOCAL = {"actions": "command", "omega_model": "local_linear", "omega_neighbours": 8,
         "v_inputs": ("phi", "d")}


def settings(**options: object) -> LearnerSettings:
    return LearnerSettings(Limits(), DT, **options)  # type: ignore[arg-type]


def demonstrations(seed: int = 0) -> Memory:
    """Three demonstrations of a smooth rule: omega = 2 phi, v = 0.5 d, commanded as such."""
    rng = np.random.default_rng(seed)
    trajectories = []
    for trajectory_id in (1, 2, 3):
        observations = rng.uniform(-1.0, 1.0, size=(20, 6))
        observations[:, 3] = rng.uniform(0.5, 3.0, size=20)
        commands = np.column_stack([2.0 * observations[:, 0], 0.5 * observations[:, 3]])
        actions = np.diff(np.vstack([[0.0, 0.0], commands]), axis=0)
        trajectories.append((trajectory_id, Trajectory(observations, actions, commands)))
    return Memory.from_demonstrations(trajectories)


def drive(learner: Learner, episode_id: int, robots: list[tuple[float, float, float]],
          ball: tuple[float, float] = (2.0, 1.0)) -> list:
    learner.begin_episode(episode_id)
    steps = [learner.step(episode_id, Inputs(i, Pose2D(*robot), *ball, i)) for i, robot in enumerate(robots)]
    learner.end_episode(episode_id, len(robots))
    return steps


PATH = [(0.05 * k, 0.02 * k, 0.03 * k) for k in range(10)]


def test_a_local_linear_fit_reproduces_a_linear_rule_exactly() -> None:
    rng = np.random.default_rng(1)
    points = rng.normal(size=(12, 3))
    values = (points @ [1.0, -2.0, 0.5] + 0.3).reshape(-1, 1)
    z = np.array([0.1, 0.2, -0.1])
    distances = np.sort(((points - z) ** 2).sum(axis=1))
    order = np.argsort(((points - z) ** 2).sum(axis=1))
    fitted = local_linear(points[order], values[order], z, distances)
    assert fitted[0] == pytest.approx(z @ [1.0, -2.0, 0.5] + 0.3, abs=1e-9)


def test_the_learner_of_commands_follows_the_demonstrated_rule_between_datapoints() -> None:
    """With local linear fits over commands, the turn rate at a new observation is the rule's
    (omega = 2 phi) within the fit's error; the paper's 1-NN on deltas copies one datapoint's
    delta instead. The decision reports every neighbour the fit used."""
    learner = Learner(demonstrations(), settings(**LOCAL))
    step = drive(learner, 1, PATH[:2])[1]
    phi = step.observation[0]
    assert step.wanted.omega == pytest.approx(2.0 * phi, abs=0.05)
    assert step.neighbours == (8, 1) and len(step.datapoints) == 9


def test_credited_advice_changes_the_datapoints_the_flagged_steps_used() -> None:
    learner = Learner(demonstrations(), settings(**LOCAL))
    steps = drive(learner, 7, PATH)
    result = learner.critique(7, [2, 3], [0.0, 0.0], [Advice.of("lead_more", 2.0)] * 2)
    used = {j for step in steps[2:4] for j in step.datapoints[:8]}
    assert {change.datapoint for change in result.advice_changes} == used
    assert all(change.kind == LEAD and change.after == 2.0 for change in result.advice_changes)
    assert result.changes == [] and result.pending == {}
    assert learner.memory.advice.any() == False  # noqa: E712 (not applied until apply())
    learner.apply(result)
    np.testing.assert_array_equal(np.flatnonzero(learner.memory.advice[:, LEAD]), sorted(used))


def test_an_executed_operator_is_applied_on_the_repeat_and_its_steps_become_datapoints() -> None:
    """Update execute: the critique raises m by Eq. 3 and leaves lead_more pending; the next
    driven episode executes it at steps 3-5 only, and those steps enter the memory as one
    trajectory of origin operator, with the commands the learner gave there."""
    learner = Learner(demonstrations(), settings(**LOCAL, operator_update="execute"))
    drive(learner, 7, PATH)
    result = learner.critique(7, [3, 4, 5], [0.0] * 3, [Advice.of("lead_more", 3.0)] * 3)
    assert result.pending.keys() == {3, 4, 5} and result.changes and not result.advice_changes
    learner.apply(result)
    memory = learner.memory
    first = drive(Learner(memory, learner.settings), 7, PATH)  # the same memory, no operator
    learner.begin_episode(8)
    repeat = [learner.step(8, Inputs(i, Pose2D(*r), 2.0, 1.0, i)) for i, r in enumerate(PATH)]
    synthesised = learner.end_episode(8, len(PATH))
    offsets = [r.wanted.omega - f.wanted.omega for r, f in zip(repeat, first, strict=True)]
    drift = [(o[1] + o[2]) / DT * 3.0 for o in (step.observation for step in repeat)]
    np.testing.assert_allclose(offsets[3:6], drift[3:6], atol=1e-9)
    assert offsets[:3] == [0.0] * 3
    assert synthesised is not None and len(synthesised) == len(memory) + 3
    np.testing.assert_array_equal(synthesised.origin[-3:], [OPERATOR] * 3)
    np.testing.assert_array_equal(synthesised.trajectory[-3:], [8] * 3)
    np.testing.assert_array_equal(synthesised.commands[-3:],
                                  [[s.wanted.omega, s.wanted.v] for s in repeat[3:6]])
    learner.use(synthesised)
    learner.begin_episode(9)  # executed once: nothing pending any more
    assert learner.end_episode(9, 0) is None


def test_an_approved_execution_enters_the_memory_once() -> None:
    learner = Learner(demonstrations(), settings(**LOCAL))
    steps = drive(learner, 7, PATH)
    approved = learner.approve(7)
    assert len(approved) == len(learner.memory) + len(steps)
    np.testing.assert_array_equal(approved.origin[-len(steps):], [APPROVED] * len(steps))
    np.testing.assert_array_equal(approved.origin[:-len(steps)], [DEMONSTRATION] * len(learner.memory))
    np.testing.assert_array_equal(approved.observations[-len(steps):], [s.observation for s in steps])
    learner.use(approved)
    with pytest.raises(CritiqueError, match="approved already"):
        learner.approve(7)


@pytest.mark.parametrize(("request_", "message"), [
    (lambda learner: learner.approve(99), "not one this learner drove"),
    (lambda learner: learner.critique(99, [0], [0.0]), "not one this learner drove"),
    (lambda learner: learner.critique(7, [0], [1.0], [Advice.of("faster", 0.5)]), "on a step labelled good"),
    (lambda learner: learner.critique(7, [0, 1], [0.0, 0.0], [Advice.of("faster", 0.5)]),
     "2 steps but 1 operators"),
    (lambda learner: learner.critique(7, [42], [0.0], [Advice.of("faster", 0.5)]), "no step 42"),
])
def test_refused_requests_leave_the_memory_unchanged(request_, message: str) -> None:
    learner = Learner(demonstrations(), settings(**LOCAL))
    drive(learner, 7, PATH)
    learner.begin_episode(8)  # an episode that has not ended
    before = memory_bytes(learner.memory)
    with pytest.raises(CritiqueError, match=message):
        request_(learner)
    with pytest.raises(CritiqueError, match="has not ended"):
        learner.approve(8)
    assert memory_bytes(learner.memory) == before


@pytest.mark.parametrize(("options", "message"), [
    ({"actions": "absolute"}, "unknown actions"),
    ({"omega_model": "nearest", "omega_neighbours": 5}, "nearest takes neighbours 1"),
    ({"omega_model": "local_linear", "omega_neighbours": 3}, "needs more neighbours"),
    ({"v_inputs": ("phi", "speed")}, "v_inputs must be distinct observations"),
    ({"operator_update": "ignore"}, "unknown operator_update"),
    ({"lookup": "joint", "omega_model": "local_linear", "omega_neighbours": 8}, "joint lookup"),
])
def test_learner_options_out_of_range_are_refused(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        settings(**options)


def test_the_paper_learner_is_the_default() -> None:
    assert settings().policy_options().groups is None
    assert settings().groups == Memory.empty().groups
    command = Learner(demonstrations(), settings()).controller.step(0, Pose2D(0, 0, 0), 1.0, 0.0).command
    assert isinstance(command, Command)


@pytest.mark.parametrize("update", ["credit", "execute"])
def test_advised_commands_stay_within_the_limits_of_table_1(update: str) -> None:
    """The strongest operators of each kind on every step of an execution: what the advised
    repeat sends never leaves Table 1's speeds or accelerations, though what it wants does."""
    limits = Limits()
    learner = Learner(demonstrations(), settings(**LOCAL, operator_update=update))
    path = [(0.1 * k, 0.3 * (-1) ** k, 0.4 * k) for k in range(20)]
    drive(learner, 7, path)
    for advice in (Advice.of("lead_more", 5.0), Advice.of("turn_more", 1.0), Advice.of("faster", 2.0)):
        learner.apply(learner.critique(7, list(range(20)), [0.0] * 20, [advice] * 20))
    learner.begin_episode(8)
    repeat = [learner.step(8, Inputs(i, Pose2D(*r), 2.0, 1.0, i)) for i, r in enumerate(path)]
    assert max(abs(s.wanted.omega) for s in repeat) > limits.omega_max
    previous = Command(0.0, 0.0)
    for step in repeat:
        c = step.command
        assert abs(c.v) <= limits.v_max + 1e-12 and abs(c.omega) <= limits.omega_max + 1e-12
        assert abs(c.v - previous.v) <= limits.v_dot_max * DT + 1e-12
        assert abs(c.omega - previous.omega) <= limits.omega_dot_max * DT + 1e-12
        previous = c


def test_an_executed_operator_is_applied_when_the_controller_is_stepped_directly() -> None:
    """The learner node steps its Learner's controller itself (ControllerNode) and records the
    steps: the operators are executed at the same steps as through Learner.step."""
    def repeat(direct: bool) -> list:
        learner = Learner(demonstrations(), settings(**LOCAL, operator_update="execute"))
        drive(learner, 7, PATH)
        learner.apply(learner.critique(7, [3, 4, 5], [0.0] * 3, [Advice.of("lead_more", 3.0)] * 3))
        learner.begin_episode(8)
        steps = []
        for i, robot in enumerate(PATH):
            if direct:
                steps.append(learner.controller.step(i, Pose2D(*robot), 2.0, 1.0))
                learner.record(8, steps[-1])
            else:
                steps.append(learner.step(8, Inputs(i, Pose2D(*robot), 2.0, 1.0, i)))
        assert learner.end_episode(8, len(PATH)) is not None
        return [s.wanted for s in steps]

    assert repeat(direct=True) == repeat(direct=False)
