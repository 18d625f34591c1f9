"""Dynamics of the simulated world, paper section 5.2, with the control period dt in every step.

Robot (Eq. 4-6): the pose advances with the current speeds, explicit Euler as printed,

    x^(t+1) = x^t + v^t cos(theta^t) dt
    y^(t+1) = y^t + v^t sin(theta^t) dt
    theta^(t+1) = theta^t + omega^t dt

then the speeds follow the command the way a base's low-level controller tracks commanded
speeds: toward the command by at most the acceleration limit times dt, within the speed limits
(Table 1). A command therefore moves the robot from the step after next.

Ball (Eq. 7-8): constant velocity with an exponential decay, applied once per step,

    x_B^(t+1) = x_B^t + xdot_B^t dt,    xdot_B^(t+1) = alpha xdot_B^t

Eq. 8 as printed multiplies the already decayed velocity by alpha^t again, decaying the ball
twice; here the velocity decays by alpha once per step, which is what Eq. 7 states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lfd_learner.command import Command, Limits, limit_command
from lfd_learner.geometry import wrap_angle


@dataclass(frozen=True)
class RobotState:
    """Pose in the odom frame and speeds: the paper's s_R = (x_R, y_R, theta, v, omega)."""

    x: float
    y: float
    theta: float
    v: float
    omega: float


@dataclass(frozen=True)
class BallState:
    """Ball position and velocity in the odom frame: the paper's s_B."""

    x: float
    y: float
    vx: float
    vy: float


def step_robot(robot: RobotState, command: Command, limits: Limits, dt: float) -> RobotState:
    """Eq. 4-6, then the speeds track the command (lfd_learner.command.limit_command, from the
    current speeds).

    Raises:
        ValueError: the command is not finite.
    """
    speeds = limit_command(command, Command(robot.v, robot.omega), limits, dt)
    return RobotState(
        x=robot.x + robot.v * math.cos(robot.theta) * dt,
        y=robot.y + robot.v * math.sin(robot.theta) * dt,
        theta=wrap_angle(robot.theta + robot.omega * dt),
        v=speeds.v,
        omega=speeds.omega,
    )


def step_ball(ball: BallState, alpha: float, dt: float) -> BallState:
    """Eq. 7-8, the velocity decayed once per step."""
    return BallState(ball.x + ball.vx * dt, ball.y + ball.vy * dt, alpha * ball.vx, alpha * ball.vy)
