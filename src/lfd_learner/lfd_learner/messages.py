"""Conversions between ROS messages and the plain types of this package (no node, no rclpy)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg

from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D, yaw_from_quaternion
from lfd_learner.inputs import BallPose, Odometry
from lfd_msgs.msg import Decision


def to_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def to_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def odometry_from_msg(msg: OdometryMsg) -> Odometry:
    q = msg.pose.pose.orientation
    pose = Pose2D(msg.pose.pose.position.x, msg.pose.pose.position.y,
                  yaw_from_quaternion(q.x, q.y, q.z, q.w))
    return Odometry(to_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id, pose)


def ball_from_msg(msg: PoseStamped) -> BallPose:
    return BallPose(to_ns(msg.header.stamp), msg.header.frame_id, msg.pose.position.x,
                    msg.pose.position.y)


def twist_from_command(command: Command) -> Twist:
    twist = Twist()
    twist.linear.x = float(command.v)
    twist.angular.z = float(command.omega)
    return twist


def command_from_twist(msg: Twist | TwistStamped) -> Command:
    """The planar command in a Twist (or TwistStamped); other components are ignored."""
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return Command(twist.linear.x, twist.angular.z)


def decision_msg(step: Step, episode_id: int, memory_revision: int) -> Decision:
    msg = Decision()
    msg.header.stamp = to_time(step.stamp_ns)
    msg.episode_id = episode_id
    msg.step = step.index
    msg.memory_revision = memory_revision
    msg.observation = [float(value) for value in step.observation]
    msg.datapoint = list(step.datapoints)
    msg.distance = [float(value) for value in step.distances]
    msg.command = twist_from_command(step.command)
    return msg
