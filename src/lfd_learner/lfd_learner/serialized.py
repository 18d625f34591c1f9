"""The per-step messages from their serialized bytes, as raw subscriptions deliver them: read by
the plain-CDR readers of messages.py, or decoded by rclpy when they are in another encoding."""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.serialization import deserialize_message

from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.inputs import BallPose, Odometry
from lfd_learner.messages import (
    ball_from_cdr,
    ball_from_msg,
    command_from_cdr,
    command_from_twist,
    decision_from_cdr,
    odometry_from_cdr,
    odometry_from_msg,
    step_from_decision,
    to_ns,
)
from lfd_msgs.msg import Decision


def odometry_from_data(data: bytes) -> Odometry:
    return odometry_from_cdr(data) or odometry_from_msg(deserialize_message(data, OdometryMsg))


def ball_from_data(data: bytes) -> BallPose:
    return ball_from_cdr(data) or ball_from_msg(deserialize_message(data, PoseStamped))


def command_from_data(data: bytes, stamped: bool) -> tuple[int | None, Command]:
    """The stamp (ns; None for a Twist) and command of a Twist or TwistStamped."""
    read = command_from_cdr(data, stamped)
    if read is None:
        msg = deserialize_message(data, TwistStamped if stamped else Twist)
        read = to_ns(msg.header.stamp) if stamped else None, command_from_twist(msg)
    return read


def decision_from_data(data: bytes) -> tuple[int, Step, int]:
    """The episode id, step and memory revision of an lfd_msgs/Decision."""
    read = decision_from_cdr(data)
    if read is None:
        msg = deserialize_message(data, Decision)
        read = msg.episode_id, step_from_decision(msg), msg.memory_revision
    return read
