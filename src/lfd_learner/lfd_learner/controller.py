"""One control step of a policy driving the base: inputs -> observation -> policy -> command.

The learner node, the teacher node and the headless experiment all run their policies through
this class, so that one sequence of inputs gives one sequence of commands whichever runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lfd_learner.command import STOP, Command, Limits, limit_command
from lfd_learner.errors import LfdLearnerError
from lfd_learner.geometry import Pose2D
from lfd_learner.observations import ObservationTracker
from lfd_learner.policy import Action


class Policy(Protocol):
    """A control policy in the robot's observation space, pi: O -> A."""

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        """The action at this step, given the observation and the command of the step before."""
        ...


@dataclass(frozen=True)
class Step:
    """One control step as it was taken."""

    stamp_ns: int  # stamp of the inputs
    index: int  # steps since the last reset
    observation: np.ndarray
    command: Command  # what was sent: the policy's command within the limits
    datapoints: tuple[int, ...]  # group after group (policy.Action)
    distances: tuple[float, ...]
    neighbours: tuple[int, ...] = ()  # datapoints per group; empty: one each
    desired: Command | None = None  # the policy's command before the limits (None: as sent)

    @property
    def wanted(self) -> Command:
        """What the policy commanded, before the limits."""
        return self.command if self.desired is None else self.desired


POSITION_LIMIT = 1000.0  # m: config/lfd.yaml's position_limit


class InvalidObservation(LfdLearnerError, ValueError):
    """The inputs gave an observation with NaN or infinite values or positions beyond the
    position limit, or the policy a command that is not finite: do not drive on it."""


class Controller:
    """A policy, the observations it is fed, and the command it last sent. Without a policy
    (a learner that has not been shown anything yet) it can only observe."""

    def __init__(self, policy: Policy | None, limits: Limits, dt: float, *,
                 position_limit: float = POSITION_LIMIT) -> None:
        if not position_limit > 0.0:
            raise ValueError(f"position_limit must be > 0, got {position_limit!r}")
        self.policy = policy
        self.limits = limits
        self.dt = dt
        self.position_limit = position_limit
        self._tracker = ObservationTracker()
        self._previous = STOP
        self._index = 0

    @property
    def index(self) -> int:
        """The index the next step will have."""
        return self._index

    def reset(self) -> None:
        """Start afresh, as at an episode's start: no previous step, the base at rest, steps
        counted from 0."""
        self.interrupt()
        self._index = 0

    def interrupt(self) -> None:
        """The base was stopped within an episode (inputs stale or not finite, driving disabled):
        the next step starts from rest, with no previous observation to difference against.
        Steps go on being counted, so that every step of an episode keeps an index of its own
        (a critique labels steps by it)."""
        self._tracker.reset()
        self._previous = STOP

    def observe(self, robot: Pose2D, ball_x: float, ball_y: float) -> np.ndarray:
        """The observation at this step, without acting on it.

        Raises:
            InvalidObservation: the inputs are not finite, or a position is farther than
                position_limit from the origin (no world is that large: broken odometry or
                tracking; near 1e154 the lookup's squared distances overflow); the controller
                is interrupted.
        """
        limit = self.position_limit
        if not all(abs(value) <= limit for value in (robot.x, robot.y, ball_x, ball_y)):
            self.interrupt()
            raise InvalidObservation(f"robot {robot}, ball ({ball_x}, {ball_y}): not finite, or "
                                     f"beyond position_limit ({limit:g} m)")
        observation = self._tracker.observe(robot, ball_x, ball_y)
        if not np.isfinite(observation).all():
            self.interrupt()
            raise InvalidObservation(f"observation {observation} from robot {robot}, "
                                     f"ball ({ball_x}, {ball_y}) is not finite")
        return observation

    def step(self, stamp_ns: int, robot: Pose2D, ball_x: float, ball_y: float) -> Step:
        """Observe, act, and limit the command.

        Raises:
            InvalidObservation: as observe(); or the policy's command was not finite.
        """
        if self.policy is None:
            raise RuntimeError("the controller has no policy to step with")
        observation = self.observe(robot, ball_x, ball_y)
        action = self.policy.act(observation, self._previous)
        if not action.command.is_finite():
            self.interrupt()
            raise InvalidObservation(f"policy command {action.command} is not finite")
        command = limit_command(action.command, self._previous, self.limits, self.dt)
        step = Step(stamp_ns, self._index, observation, command, action.datapoints, action.distances,
                    action.neighbours, None if action.command == command else action.command)
        self._previous = command
        self._index += 1
        return step
