"""The oracle (lfd_sim.oracle): an interception controller that knows the ball's true motion."""

from __future__ import annotations

import math

import pytest
from conftest import CONFIG
from lfd_learner.parameter_file import node_parameters
from lfd_sim.dynamics import BallState, RobotState, step_ball
from lfd_sim.initial_conditions import reach
from lfd_sim.oracle import Oracle, OracleConfig, run_oracle
from lfd_sim.world import InitialCondition, Outcome, World, WorldConfig, WorldState

WORLD = WorldConfig.from_parameters(node_parameters(CONFIG / "lfd.yaml", "simulator"))
ORACLE = Oracle(OracleConfig.from_parameters(node_parameters(CONFIG / "lfd.yaml", "oracle")), WORLD)


REST = RobotState(0.0, 0.0, 0.0, 0.0, 0.0)


def test_a_ball_at_rest_is_aimed_at_where_it_is() -> None:
    assert ORACLE.aim(WorldState(REST, BallState(3.0, 1.0, 0.0, 0.0), 0)) == pytest.approx((3.0, 1.0))


def test_a_moving_ball_is_aimed_ahead_of_it_on_its_path() -> None:
    # crossing in front of the robot at 1 m/s (decaying): the aim is on its path, ahead of it,
    # and at the first predicted position a robot at rest can reach in time
    x, y = ORACLE.aim(WorldState(REST, BallState(3.0, 2.0, -1.0, 0.0), 0))
    assert y == pytest.approx(2.0) and 1.0 < x < 3.0
    ball, k = BallState(3.0, 2.0, -1.0, 0.0), 0
    while ball.x > x + 1e-9:
        ball, k = step_ball(ball, WORLD.alpha, WORLD.dt), k + 1
    turn = math.atan2(y, x) / WORLD.limits.omega_max
    assert reach(k * WORLD.dt - turn, WORLD) >= math.hypot(x, y) - WORLD.success_distance - 1e-9


def test_it_intercepts_a_ball_rolling_past_which_it_must_turn_for() -> None:
    outcome, steps = run_oracle(World(WORLD), ORACLE, InitialCondition(2.0, 3.0, -0.5, -0.8))
    assert outcome is Outcome.SUCCESS and 0 < steps < WORLD.max_steps


def test_its_gains_must_be_positive() -> None:
    with pytest.raises(ValueError, match="k_turn"):
        OracleConfig(k_turn=0.0)
