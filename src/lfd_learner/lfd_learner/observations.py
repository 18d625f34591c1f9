"""The robot's observations of the world, paper section 5.1.

o = (phi, phi_dot, theta_dot, d, d_dot, dr_dot):
    phi        robot-relative ball angle (rad, 0 straight ahead, CCW positive)
    phi_dot    1-step difference phi^t - phi^(t-1) (wrapped)
    theta_dot  1-step difference of the robot's heading theta^t - theta^(t-1) (wrapped)
    d          robot-ball distance (m)
    d_dot      1-step difference d^t - d^(t-1)
    dr_dot     distance the robot travelled in the last step ||p^t - p^(t-1)||

Differences are per control step, not per second, as in the paper. At the first step of an
episode (or after the inputs resumed) there is no previous step and the differences are 0.
"""

from __future__ import annotations

import math

import numpy as np

from lfd_learner.geometry import Pose2D, wrap_angle

OBSERVATION_NAMES = ("phi", "phi_dot", "theta_dot", "d", "d_dot", "dr_dot")
PHI, PHI_DOT, THETA_DOT, D, D_DOT, DR_DOT = range(6)


class ObservationTracker:
    """Turns successive (robot pose, ball position) pairs into observations."""

    def __init__(self) -> None:
        self._previous: tuple[Pose2D, float, float] | None = None

    def reset(self) -> None:
        """Forget the previous step: the next observation has zero differences."""
        self._previous = None

    def observe(self, robot: Pose2D, ball_x: float, ball_y: float) -> np.ndarray:
        """The observation at this step, given the robot pose and ball position in one frame."""
        dx, dy = ball_x - robot.x, ball_y - robot.y
        phi = wrap_angle(math.atan2(dy, dx) - robot.theta)
        d = math.hypot(dx, dy)
        if self._previous is None:
            differences = (0.0, 0.0, 0.0, 0.0)
        else:
            last, last_phi, last_d = self._previous
            differences = (
                wrap_angle(phi - last_phi),
                wrap_angle(robot.theta - last.theta),
                d - last_d,
                math.hypot(robot.x - last.x, robot.y - last.y),
            )
        self._previous = (robot, phi, d)
        phi_dot, theta_dot, d_dot, dr_dot = differences
        return np.array((phi, phi_dot, theta_dot, d, d_dot, dr_dot))
