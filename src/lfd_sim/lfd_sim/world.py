"""The ball-interception world (paper sections 5.2-5.4): episodes from an initial condition to an
outcome, as a simulator with a gymnasium-like reset/step.

The world, as read here: the paper's 5 m x 10 m world with the robot starting at (0, 0) facing
+x (REP-103: x forward) is x in [0, 5], y in [-5, 5]. The paper's symmetry statement (flip the
sign of x and omega) would turn a robot facing +x around; the symmetry of this world is the
mirror y -> -y with omega -> -omega, and initial conditions are drawn in the quadrant
x, y in [0, 5], the ball ahead and to the left of the robot and moving towards it. Robot and
ball must both stay inside the (closed) bounds; the ball may cross into y < 0.

Outcomes (section 5.3), checked on every state in this order:
    out of bounds: robot or ball outside the bounds (failure)
    success:       robot-ball distance below success_distance
    timeout:       time_limit has passed (truncated)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

from lfd_learner.command import Command, Limits, control_period
from lfd_learner.geometry import Pose2D, quaternion_from_yaw, wrap_angle, yaw_from_quaternion
from lfd_learner.inputs import Inputs

from lfd_sim.dynamics import BallState, RobotState, step_ball, step_robot
from lfd_sim.errors import LfdSimError


class Outcome(IntEnum):
    """How an episode ended; the values are lfd_msgs/EpisodeEvent's OUTCOME_* constants."""

    NONE = 0
    SUCCESS = 1
    OUT_OF_BOUNDS = 2
    TIMEOUT = 3
    ABORTED = 4


@dataclass(frozen=True)
class EpisodeInfo:
    """What an episode's START and END events say about it (lfd_msgs/EpisodeEvent): the
    simulator's running episode, the critic's episodes. end_ns is None while it runs."""

    episode_id: int
    phase: str
    initial: InitialCondition
    start_ns: int
    end_ns: int | None = None
    outcome: Outcome = Outcome.NONE
    steps: int = 0


@dataclass(frozen=True)
class Bounds:
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class WorldConfig:
    """Every constant of the world; from_parameters documents where each comes from."""

    dt: float
    limits: Limits
    alpha: float
    ball_speed_max: float
    bounds: Bounds
    success_distance: float
    time_limit: float

    def __post_init__(self) -> None:
        checks = {
            "dt": self.dt > 0.0,
            "alpha": 0.0 <= self.alpha <= 1.0,
            "ball_speed_max": self.ball_speed_max > 0.0,
            "bounds": self.bounds.x_min < self.bounds.x_max and self.bounds.y_min < self.bounds.y_max,
            "success_distance": self.success_distance > 0.0,
            "time_limit": self.time_limit > 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"world parameter {name} is out of range: {getattr(self, name)!r}")

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> WorldConfig:
        """From the simulator's ROS parameters (config/lfd.yaml explains each).

        Raises:
            ValueError: a parameter is missing, not a number, or out of range.
        """
        p: dict[str, float] = {}
        for name in ("control_rate", "v_max", "omega_max", "v_dot_max", "omega_dot_max", "alpha",
                     "ball_speed_max", "x_min", "x_max", "y_min", "y_max", "success_distance",
                     "time_limit"):
            value = parameters.get(name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"world parameter {name} must be a number, got {value!r}")
            p[name] = float(value)
        return cls(
            dt=control_period(p["control_rate"]),
            limits=Limits.from_parameters(p),
            alpha=p["alpha"],
            ball_speed_max=p["ball_speed_max"],
            bounds=Bounds(p["x_min"], p["x_max"], p["y_min"], p["y_max"]),
            success_distance=p["success_distance"],
            time_limit=p["time_limit"],
        )

    @property
    def max_steps(self) -> int:
        """Steps until the time limit."""
        return round(self.time_limit / self.dt)


@dataclass(frozen=True)
class InitialCondition:
    """An episode's starting state (section 5.4): the ball's position and velocity, the robot's
    pose; the robot is at rest."""

    ball_x: float
    ball_y: float
    ball_vx: float
    ball_vy: float
    robot_x: float = 0.0
    robot_y: float = 0.0
    robot_theta: float = 0.0
    set: str = ""
    index: int = 0


@dataclass(frozen=True)
class WorldState:
    robot: RobotState
    ball: BallState
    step: int  # control steps since the episode started

    @property
    def distance(self) -> float:
        """Robot-ball distance d."""
        return math.hypot(self.ball.x - self.robot.x, self.ball.y - self.robot.y)


def measured_inputs(state: WorldState, stamp_ns: int) -> Inputs:
    """What a controller receives of this state through the simulator's messages: the heading
    passes through the odometry's quaternion, positions pass unchanged."""
    yaw = yaw_from_quaternion(*quaternion_from_yaw(state.robot.theta))
    return Inputs(stamp_ns, Pose2D(state.robot.x, state.robot.y, yaw), state.ball.x, state.ball.y, stamp_ns)


class InvalidInitialCondition(LfdSimError, ValueError):
    """An initial condition the world cannot start from."""


def outcome_of(state: WorldState, config: WorldConfig) -> Outcome:
    """The outcome reached in this state, or NONE while the episode goes on."""
    bounds = config.bounds
    if not (bounds.contains(state.robot.x, state.robot.y) and bounds.contains(state.ball.x, state.ball.y)):
        return Outcome.OUT_OF_BOUNDS
    if state.distance < config.success_distance:
        return Outcome.SUCCESS
    if state.step >= config.max_steps:
        return Outcome.TIMEOUT
    return Outcome.NONE


class World:
    """One episode at a time: reset(initial condition), then step(command) until an outcome."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self._state: WorldState | None = None

    @property
    def state(self) -> WorldState | None:
        return self._state

    def check(self, initial: InitialCondition) -> None:
        """Raises InvalidInitialCondition unless the world can start from initial."""
        values = [initial.ball_x, initial.ball_y, initial.ball_vx, initial.ball_vy,
                  initial.robot_x, initial.robot_y, initial.robot_theta]
        if not all(math.isfinite(value) for value in values):
            raise InvalidInitialCondition(f"initial condition has non-finite values: {initial}")
        speed = math.hypot(initial.ball_vx, initial.ball_vy)
        if speed >= self.config.ball_speed_max:
            raise InvalidInitialCondition(
                f"ball speed {speed:.3f} m/s is not below the limit {self.config.ball_speed_max} m/s")
        bounds = self.config.bounds
        if not (bounds.contains(initial.ball_x, initial.ball_y)
                and bounds.contains(initial.robot_x, initial.robot_y)):
            raise InvalidInitialCondition(f"initial condition is out of bounds {bounds}: {initial}")
        distance = math.hypot(initial.ball_x - initial.robot_x, initial.ball_y - initial.robot_y)
        if distance < self.config.success_distance:
            # An episode that is won before it starts (e.g. a Reset with an all-zero condition).
            raise InvalidInitialCondition(
                f"ball starts {distance:.3f} m from the robot, within the success distance "
                f"{self.config.success_distance} m: {initial}")

    def reset(self, initial: InitialCondition) -> WorldState:
        """Start an episode.

        Raises:
            InvalidInitialCondition: not finite, ball too fast, out of bounds, or the ball
                already within the success distance.
        """
        self.check(initial)
        self._state = WorldState(
            RobotState(initial.robot_x, initial.robot_y, wrap_angle(initial.robot_theta), 0.0, 0.0),
            BallState(initial.ball_x, initial.ball_y, initial.ball_vx, initial.ball_vy),
            0,
        )
        return self._state

    def step(self, command: Command) -> tuple[WorldState, Outcome]:
        """Apply the command for one control period; the new state and its outcome.

        Raises:
            ValueError: the command is not finite (the simulator node takes such a one as a stop).
        """
        if self._state is None:
            raise RuntimeError("step() before reset()")
        state = self._state
        config = self.config
        self._state = WorldState(
            step_robot(state.robot, command, config.limits, config.dt),
            step_ball(state.ball, config.alpha, config.dt),
            state.step + 1,
        )
        return self._state, outcome_of(self._state, config)
