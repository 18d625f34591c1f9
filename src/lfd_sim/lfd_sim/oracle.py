"""An interception controller that knows the world's true state: the ball's position and
velocity and the robot's speeds, which neither the teacher nor the learner observes. It measures
how much success the condition sets allow above the teacher (the headroom); it is never a
teacher or a learner.

At each step it predicts the ball (Eq. 7-8, the decay included) for every future step while the
ball is in the bounds and the time limit has not passed, and aims at the first predicted
position the robot can reach in time: turning at omega_max towards it, then driving straight at
the Table 1 limits from its current speed (lfd_sim/initial_conditions.reach). With no such
position it aims at the one it misses by the least time. It turns towards the aim point at
k_turn times the heading error and drives at v_max cos(error), turning in place beyond
turn_in_place; the commands are limited as any controller's (Table 1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from lfd_learner.command import STOP, Command, limit_command
from lfd_learner.geometry import wrap_angle

from lfd_sim.world import InitialCondition, Outcome, World, WorldConfig, WorldState


@dataclass(frozen=True)
class OracleConfig:
    """The controller's gains (config/lfd.yaml, section oracle)."""

    k_turn: float = 4.0  # rad/s per rad of heading error to the aim point
    turn_in_place: float = 1.57  # rad: beyond this heading error, turn without driving

    def __post_init__(self) -> None:
        for name in ("k_turn", "turn_in_place"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"oracle parameter {name} must be finite and > 0, got {value!r}")

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> OracleConfig:
        return cls(**{name: float(parameters[name]) for name in cls.__dataclass_fields__  # type: ignore[arg-type]
                      if name in parameters})


class Oracle:
    def __init__(self, config: OracleConfig, world: WorldConfig) -> None:
        self.config = config
        self.world = world

    def aim(self, state: WorldState) -> tuple[float, float]:
        """The predicted ball position to head for."""
        world, robot, ball = self.world, state.robot, state.ball
        steps = np.arange(world.max_steps - state.step + 1)
        decay = (1.0 - world.alpha ** steps) / (1.0 - world.alpha) if world.alpha < 1.0 else steps
        x = ball.x + ball.vx * world.dt * decay
        y = ball.y + ball.vy * world.dt * decay
        b = world.bounds
        inside = (x >= b.x_min) & (x <= b.x_max) & (y >= b.y_min) & (y <= b.y_max)
        stop = int(np.argmin(inside)) if not inside.all() else len(steps)
        x, y, times = x[: max(stop, 1)], y[: max(stop, 1)], steps[: max(stop, 1)] * world.dt
        bearing = np.arctan2(y - robot.y, x - robot.x) - robot.theta
        error = np.abs(np.arctan2(np.sin(bearing), np.cos(bearing)))
        turning = error / world.limits.omega_max
        gap = np.hypot(x - robot.x, y - robot.y) - world.success_distance
        limits = world.limits
        v = max(robot.v, 0.0)
        t_accel = (limits.v_max - v) / limits.v_dot_max  # from the current speed to top speed
        d_accel = v * t_accel + 0.5 * limits.v_dot_max * t_accel ** 2
        driving = np.where(gap <= d_accel,
                           (np.sqrt(v * v + 2.0 * limits.v_dot_max * np.maximum(gap, 0.0)) - v)
                           / limits.v_dot_max,
                           t_accel + (gap - d_accel) / limits.v_max)
        late = turning + driving - times
        reachable = np.flatnonzero(late <= 0.0)
        k = int(reachable[0]) if len(reachable) else int(np.argmin(late))
        return float(x[k]), float(y[k])

    def command(self, state: WorldState) -> Command:
        robot = state.robot
        x, y = self.aim(state)
        error = wrap_angle(math.atan2(y - robot.y, x - robot.x) - robot.theta)
        v = self.world.limits.v_max * math.cos(error) if abs(error) < self.config.turn_in_place else 0.0
        return Command(max(v, 0.0), self.config.k_turn * error)


def run_oracle(world: World, oracle: Oracle, initial: InitialCondition) -> tuple[Outcome, int]:
    """One episode driven by the oracle: its outcome and steps."""
    state = world.reset(initial)
    previous = STOP
    outcome = Outcome.NONE
    while outcome is Outcome.NONE:
        previous = limit_command(oracle.command(state), previous, world.config.limits, world.config.dt)
        state, outcome = world.step(previous)
    return outcome, state.step
