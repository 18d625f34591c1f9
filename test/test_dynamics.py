"""The simulated dynamics (lfd_sim/dynamics.py) against the paper's section 5.2 and Table 1.

Expected values are worked out by hand from Eq. 4-8 with dt (written out as literals, not
recomputed with the code under test), at the default control rate of 25 Hz: dt = 0.04 s, so
one step of the acceleration limit is 3.0 * 0.04 = 0.12 m/s and 7.0 * 0.04 = 0.28 rad/s.
"""

from __future__ import annotations

import math

import pytest
from lfd_learner.command import STOP, Command, Limits
from lfd_sim.dynamics import BallState, RobotState, step_ball, step_robot

DT = 0.04
TABLE_1 = Limits()
ALPHA = 0.99  # section 5.4


def test_default_limits_are_table_1() -> None:
    limits = (TABLE_1.v_dot_max, TABLE_1.omega_dot_max, TABLE_1.v_max, TABLE_1.omega_max)
    assert limits == (3.0, 7.0, 2.0, 3.0)


def holding(robot: RobotState) -> Command:
    """The command that keeps the robot's speeds, so that a step shows Eq. 4-6 alone."""
    return Command(robot.v, robot.omega)


def pose(robot: RobotState) -> tuple[float, float, float]:
    return robot.x, robot.y, robot.theta


@pytest.mark.parametrize(("robot", "expected"), [
    # straight along +x at 1 m/s: x += 1 * cos(0) * 0.04
    (RobotState(0.0, 0.0, 0.0, 1.0, 0.0), (0.04, 0.0, 0.0)),
    # facing +y at 2 m/s: y += 2 * sin(pi/2) * 0.04
    (RobotState(1.0, 2.0, math.pi / 2, 2.0, 0.0), (1.0, 2.08, math.pi / 2)),
    # turning in place at 2.5 rad/s: theta += 2.5 * 0.04
    (RobotState(0.0, 0.0, 0.0, 0.0, 2.5), (0.0, 0.0, 0.1)),
    # facing -x at 0.5 m/s while turning at -1 rad/s: x += 0.5 * cos(pi) * 0.04, theta -= 0.04
    (RobotState(1.0, 1.0, math.pi, 0.5, -1.0), (0.98, 1.0, math.pi - 0.04)),
])
def test_one_step_of_eq_4_to_6(robot: RobotState, expected: tuple[float, float, float]) -> None:
    after = step_robot(robot, holding(robot), TABLE_1, DT)
    assert pose(after) == pytest.approx(expected, abs=1e-12)
    assert (after.v, after.omega) == (robot.v, robot.omega)


def test_steps_of_eq_4_to_6_use_the_heading_of_the_step_before() -> None:
    """Explicit Euler: step 2 moves along the heading reached after step 1 (0.04 rad)."""
    robot = RobotState(0.0, 0.0, 0.0, 0.5, 1.0)
    after_one = step_robot(robot, holding(robot), TABLE_1, DT)
    assert pose(after_one) == pytest.approx((0.02, 0.0, 0.04), abs=1e-12)
    after_two = step_robot(after_one, holding(robot), TABLE_1, DT)
    # x = 0.02 + 0.5 cos(0.04) 0.04, y = 0.5 sin(0.04) 0.04, theta = 0.08
    assert pose(after_two) == pytest.approx((0.03998400213321956, 0.0007997866837326832, 0.08), abs=1e-12)


def test_heading_stays_wrapped_to_minus_pi_pi() -> None:
    robot = RobotState(2.0, 2.0, 3.1, 0.0, 3.0)
    after = step_robot(robot, holding(robot), TABLE_1, DT)
    assert after.theta == pytest.approx(3.22 - 2 * math.pi, abs=1e-12)
    assert -math.pi <= after.theta < math.pi


def test_speeds_reach_a_command_within_one_step_of_acceleration() -> None:
    robot = RobotState(0.0, 0.0, 0.0, 1.0, -1.0)
    after = step_robot(robot, Command(1.05, -1.2), TABLE_1, DT)
    assert (after.v, after.omega) == pytest.approx((1.05, -1.2), abs=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize(("speed", "step", "limit"), [("v", 0.12, 2.0), ("omega", 0.28, 3.0)])
def test_far_command_is_followed_at_the_acceleration_limit_up_to_the_speed_limit(
        speed: str, step: float, limit: float, sign: float) -> None:
    """Table 1: from rest, a command of 1e9 (either sign) changes the speed by exactly the
    acceleration limit times dt per step, until the speed limit, which it never passes."""
    command = Command(sign * 1e9, 0.0) if speed == "v" else Command(0.0, sign * 1e9)
    robot = RobotState(2.0, 0.0, 0.0, 0.0, 0.0)
    speeds = []
    for _ in range(30):
        robot = step_robot(robot, command, TABLE_1, DT)
        speeds.append(getattr(robot, speed))
    expected = [sign * min((k + 1) * step, limit) for k in range(30)]
    assert speeds == pytest.approx(expected, abs=1e-12)
    assert max(abs(value) for value in speeds) == limit  # exactly at the limit, not beyond


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_braking_and_reversing_are_limited_too(sign: float) -> None:
    """From top speed, a far command the other way brakes by only one step of acceleration."""
    robot = RobotState(2.0, 0.0, 0.0, sign * 2.0, sign * 3.0)
    after = step_robot(robot, Command(-sign * 1e9, -sign * 1e9), TABLE_1, DT)
    assert (after.v, after.omega) == pytest.approx((sign * 1.88, sign * 2.72), abs=1e-12)


def test_speed_limits_hold_at_the_limit() -> None:
    robot = RobotState(2.0, 0.0, 0.0, 2.0, -3.0)
    after = step_robot(robot, Command(1e9, -1e9), TABLE_1, DT)
    assert (after.v, after.omega) == (2.0, -3.0)


def test_a_command_moves_the_robot_from_the_step_after_next() -> None:
    """The delay stated in dynamics.py: a command sets the speeds of the next state, and the pose
    moves with those speeds one step later, even if the next command is a stop."""
    rest = RobotState(0.0, 0.0, 0.0, 0.0, 0.0)
    one = step_robot(rest, Command(1.0, 1.0), TABLE_1, DT)
    assert pose(one) == (0.0, 0.0, 0.0)
    assert (one.v, one.omega) == pytest.approx((0.12, 0.28), abs=1e-12)
    two = step_robot(one, STOP, TABLE_1, DT)
    # x = 0.12 * 0.04, theta = 0.28 * 0.04
    assert pose(two) == pytest.approx((0.0048, 0.0, 0.0112), abs=1e-12)
    assert (two.v, two.omega) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_ball_decays_once_per_step() -> None:
    """Eq. 7-8 with the velocity decayed once per step: after step 2, x = 1 - 0.04 - 0.99 * 0.04
    (Eq. 8 as printed would decay twice and move by only 0.99^2 * 0.04 in step 2)."""
    ball = BallState(1.0, 2.0, -1.0, -0.5)
    one = step_ball(ball, ALPHA, DT)
    assert (one.x, one.y, one.vx, one.vy) == pytest.approx((0.96, 1.98, -0.99, -0.495), abs=1e-12)
    two = step_ball(one, ALPHA, DT)
    assert (two.x, two.y, two.vx, two.vy) == pytest.approx((0.9204, 1.9602, -0.9801, -0.49005), abs=1e-12)


@pytest.mark.parametrize("k", [1, 10, 150])
def test_ball_after_k_steps_is_the_geometric_series(k: int) -> None:
    """velocity = alpha^k v0 and position = x0 + v0 dt (1 - alpha^k) / (1 - alpha)."""
    x0, y0, vx0, vy0 = 4.0, 3.0, -2.0, -1.5
    ball = BallState(x0, y0, vx0, vy0)
    for _ in range(k):
        ball = step_ball(ball, ALPHA, DT)
    factor = DT * (1 - ALPHA**k) / (1 - ALPHA)
    assert (ball.vx, ball.vy) == pytest.approx((ALPHA**k * vx0, ALPHA**k * vy0), rel=1e-12)
    assert (ball.x, ball.y) == pytest.approx((x0 + vx0 * factor, y0 + vy0 * factor), rel=1e-12)


def test_ball_without_decay_keeps_its_velocity_and_with_full_decay_stops_after_one_step() -> None:
    ball = BallState(4.0, 3.0, -2.0, -1.0)
    for _ in range(10):
        ball = step_ball(ball, 1.0, DT)
    assert (ball.x, ball.y, ball.vx, ball.vy) == pytest.approx((3.2, 2.6, -2.0, -1.0), abs=1e-12)
    ball = step_ball(step_ball(BallState(4.0, 3.0, -2.0, -1.0), 0.0, DT), 0.0, DT)
    assert (ball.x, ball.y, ball.vx, ball.vy) == pytest.approx((3.92, 2.96, 0.0, 0.0), abs=1e-12)
