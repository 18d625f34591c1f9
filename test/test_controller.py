"""One control step: inputs -> observation -> policy -> limited command; reset; bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lfd_learner.command import STOP, Command, Limits, limit_command
from lfd_learner.controller import Controller, InvalidObservation
from lfd_learner.geometry import Pose2D
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.observations import ObservationTracker
from lfd_learner.policy import Action, NearestNeighbourPolicy

DT = 0.04


class Wanting:
    """A policy that always asks for the same command, and remembers what it was shown."""

    def __init__(self, command: Command) -> None:
        self.command = command
        self.seen: list[tuple[np.ndarray, Command]] = []

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        self.seen.append((observation, previous))
        return Action(self.command)


def path(count: int) -> list[tuple[Pose2D, float, float]]:
    """Robot poses and ball positions of a smooth made-up run."""
    return [(Pose2D(0.05 * i, 0.01 * i * i, 0.1 * i), 3.0 - 0.04 * i, 1.0 + 0.02 * i)
            for i in range(count)]


def test_steps_count_from_the_last_reset_and_carry_the_stamp() -> None:
    controller = Controller(Wanting(Command(0.05, 0.05)), Limits(), DT)
    steps = [controller.step(1000 + i, *inputs) for i, inputs in enumerate(path(3))]
    assert [(s.stamp_ns, s.index) for s in steps] == [(1000, 0), (1001, 1), (1002, 2)]
    controller.reset()
    assert controller.step(5000, *path(1)[0]).index == 0


def test_the_policy_sees_the_observations_and_the_last_command_sent() -> None:
    policy = Wanting(Command(5.0, -5.0))
    controller = Controller(policy, Limits(), DT)
    tracker = ObservationTracker()
    sent = []
    for i, (robot, x, y) in enumerate(path(4)):
        step = controller.step(i, robot, x, y)
        np.testing.assert_array_equal(step.observation, tracker.observe(robot, x, y))
        sent.append(step.command)
    assert [previous for _, previous in policy.seen] == [STOP, *sent[:-1]]
    # Asked for far more than the base can: each command one period's acceleration further.
    assert [c.v for c in sent] == pytest.approx([0.12, 0.24, 0.36, 0.48])
    assert [c.omega for c in sent] == pytest.approx([-0.28, -0.56, -0.84, -1.12])


def test_commands_stay_within_the_speed_limits() -> None:
    controller = Controller(Wanting(Command(-50.0, 50.0)), Limits(), DT)
    for i, inputs in enumerate(path(100)):
        command = controller.step(i, *inputs).command
    assert (command.v, command.omega) == (-2.0, 3.0)


def test_reset_starts_from_rest_with_no_previous_observation() -> None:
    policy = Wanting(Command(1.0, 1.0))
    controller = Controller(policy, Limits(), DT)
    for i, inputs in enumerate(path(3)):
        controller.step(i, *inputs)
    controller.reset()
    step = controller.step(9, *path(5)[4])
    observation, previous = policy.seen[-1]
    assert previous == STOP
    assert observation[1:3].tolist() == [0.0, 0.0] and observation[4:].tolist() == [0.0, 0.0]
    assert step.command == limit_command(Command(1.0, 1.0), STOP, Limits(), DT)


@pytest.mark.parametrize("inputs", [
    (Pose2D(math.nan, 0.0, 0.0), 1.0, 1.0),
    (Pose2D(0.0, 0.0, math.inf), 1.0, 1.0),
    (Pose2D(0.0, 0.0, 0.0), math.nan, 1.0),
])
def test_an_observation_that_is_not_finite_interrupts(inputs: tuple) -> None:
    policy = Wanting(Command(1.0, 1.0))
    controller = Controller(policy, Limits(), DT)
    controller.step(0, *path(1)[0])
    with pytest.raises(InvalidObservation, match="not finite"):
        controller.step(1, *inputs)
    assert len(policy.seen) == 1  # the policy never saw it
    step = controller.step(2, *path(3)[2])
    # From rest and without differences against the bad step, but still the episode's next
    # index: no two steps of an episode share one.
    assert policy.seen[-1][1] == STOP
    assert policy.seen[-1][0][[1, 2, 4, 5]].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert step.index == 1


@pytest.mark.parametrize("inputs", [
    (Pose2D(1e154, 0.0, 0.0), 1.0, 1.0),  # issue 13: the lookup's squared distances overflowed
    (Pose2D(0.0, 0.0, 0.0), 1.0, -1e300),
    (Pose2D(0.0, -1000.5, 0.0), 1.0, 1.0),
])
def test_a_position_beyond_the_limit_interrupts_before_the_lookup(inputs: tuple) -> None:
    rng = np.random.default_rng(0)
    memory = Memory.from_demonstrations(
        [(1, Trajectory(rng.normal(size=(50, 6)), rng.normal(size=(50, 2)) * 0.05))])
    controller = Controller(NearestNeighbourPolicy(memory), Limits(), DT, position_limit=1000.0)
    controller.step(0, *path(1)[0])
    with pytest.raises(InvalidObservation, match=r"beyond position_limit \(1000 m\)"):
        controller.step(1, *inputs)
    assert controller.step(2, Pose2D(0.0, 999.0, 0.0), 1.0, 1.0).index == 1  # within: driven
    with pytest.raises(ValueError, match="position_limit"):
        Controller(None, Limits(), DT, position_limit=0.0)


def test_a_policy_command_that_is_not_finite_interrupts() -> None:
    controller = Controller(Wanting(Command(0.01, 0.0)), Limits(), DT)
    controller.step(0, *path(1)[0])
    controller.policy = Wanting(Command(math.nan, 0.0))
    with pytest.raises(InvalidObservation, match="policy command"):
        controller.step(1, *path(2)[1])
    controller.policy = policy = Wanting(Command(0.01, 0.0))
    assert controller.step(2, *path(3)[2]).index == 1
    assert policy.seen[-1][1] == STOP


def test_interrupt_keeps_counting_and_reset_does_not() -> None:
    policy = Wanting(Command(1.0, 1.0))
    controller = Controller(policy, Limits(), DT)
    for i, inputs in enumerate(path(3)):
        controller.step(i, *inputs)
    controller.interrupt()
    step = controller.step(3, *path(4)[3])
    assert step.index == 3
    assert policy.seen[-1][1] == STOP
    assert step.observation[[1, 2, 4, 5]].tolist() == [0.0, 0.0, 0.0, 0.0]
    controller.reset()
    assert controller.step(4, *path(5)[4]).index == 0


def test_without_a_policy_it_only_observes() -> None:
    controller = Controller(None, Limits(), DT)
    robot, x, y = path(1)[0]
    assert controller.observe(robot, x, y).shape == (6,)
    with pytest.raises(RuntimeError, match="no policy"):
        controller.step(0, robot, x, y)
    with pytest.raises(InvalidObservation):
        controller.observe(robot, math.nan, y)


def test_a_memory_policy_step_reports_its_datapoints_and_distances() -> None:
    rng = np.random.default_rng(0)
    memory = Memory.from_demonstrations(
        [(1, Trajectory(rng.normal(size=(50, 6)), rng.normal(size=(50, 2)) * 0.05))])
    policy = NearestNeighbourPolicy(memory)
    controller = Controller(policy, Limits(), DT)
    previous = STOP
    for i, inputs in enumerate(path(10)):
        step = controller.step(i, *inputs)
        action = policy.act(step.observation, previous)
        assert (step.datapoints, step.distances) == (action.datapoints, action.distances)
        assert step.command == limit_command(action.command, previous, Limits(), DT)
        previous = step.command
