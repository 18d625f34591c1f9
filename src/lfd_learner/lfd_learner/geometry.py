"""Planar geometry shared by the robot's messages and its observations (REP-103: x forward, yaw CCW)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the odom frame: position in m, heading in rad."""

    x: float
    y: float
    theta: float


def wrap_angle(angle: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by yaw about +z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The rotation about +z of a quaternion (its roll and pitch are ignored); NaN for one that is
    not finite (atan2 makes (0, 0, inf, 1) a finite 3 pi / 4, which a learner drove on)."""
    if not all(math.isfinite(c) for c in (x, y, z, w)):
        return math.nan
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def to_odom(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A point given in the robot's base_link frame, in the odom frame."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return pose.x + c * x - s * y, pose.y + s * x + c * y
