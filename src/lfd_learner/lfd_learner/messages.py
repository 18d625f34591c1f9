"""Conversions between ROS messages and the plain types of this package (no node, no rclpy)."""

from __future__ import annotations

import struct

import numpy as np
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


# The inputs straight from their serialized bytes. rclpy takes about 100 us to turn a serialized
# Odometry into its message classes (every nested message is built twice), more than the rest
# of a control step; the few fields a step needs are read from the bytes in a few microseconds,
# with the same values. Plain CDR (XCDR1, either byte order: what ROS 2's middlewares send);
# for any other encapsulation these give None and the caller lets rclpy decode the message.

_CDR_BYTE_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}  # encapsulation id: CDR_BE, CDR_LE
_PAYLOAD = 4  # the encapsulation header; alignment counts from the end of it


def _aligned(offset: int, alignment: int) -> int:
    return -(-offset // alignment) * alignment


def _cdr_string(data: bytes, order: str, offset: int) -> tuple[str, int]:
    """The string at offset (of the payload) and the offset after it."""
    offset = _aligned(offset, 4)
    (length,) = struct.unpack_from(order + "I", data, _PAYLOAD + offset)  # with its NUL
    start = _PAYLOAD + offset + 4
    return data[start : start + length - 1].decode(), offset + 4 + length


def _cdr_header(data: bytes) -> tuple[str, int, str, int] | None:
    """(byte order, stamp in ns, frame_id, payload offset after it) of a message that begins with
    a std_msgs/Header; None if it is not plain CDR."""
    order = _CDR_BYTE_ORDER.get(bytes(data[:2]))
    if order is None:
        return None
    sec, nanosec = struct.unpack_from(order + "iI", data, _PAYLOAD)
    frame_id, offset = _cdr_string(data, order, 8)
    return order, sec * 1_000_000_000 + nanosec, frame_id, offset


def stamp_from_cdr(data: bytes) -> int | None:
    """The stamp (ns) of a serialized message that begins with one (a std_msgs/Header's, a
    rosgraph_msgs/Clock), read alone (None: not plain CDR)."""
    order = _CDR_BYTE_ORDER.get(bytes(data[:2]))
    if order is None:
        return None
    sec, nanosec = struct.unpack_from(order + "iI", data, _PAYLOAD)
    return sec * 1_000_000_000 + nanosec


def _cdr_array(data: bytes, order: str, offset: int, code: str, count: int) -> tuple[tuple, int]:
    """count values of struct code ("I" uint32, "d" float64) at offset, and the offset after them."""
    size = struct.calcsize(code)
    offset = _aligned(offset, size)
    return struct.unpack_from(f"{order}{count}{code}", data, _PAYLOAD + offset), offset + count * size


def _cdr_sequence(data: bytes, order: str, offset: int, code: str) -> tuple[tuple, int]:
    """The values of a sequence (its uint32 length, then its elements) at offset, and the offset after it."""
    (count,), offset = _cdr_array(data, order, offset, "I", 1)
    return _cdr_array(data, order, offset, code, count)


def odometry_from_cdr(data: bytes) -> Odometry | None:
    """odometry_from_msg of a serialized nav_msgs/Odometry (None: not plain CDR)."""
    header = _cdr_header(data)
    if header is None:
        return None
    order, stamp_ns, frame_id, offset = header
    child_frame_id, offset = _cdr_string(data, order, offset)
    (x, y, _, qx, qy, qz, qw), _ = _cdr_array(data, order, offset, "d", 7)  # pose.pose
    return Odometry(stamp_ns, frame_id, child_frame_id, Pose2D(x, y, yaw_from_quaternion(qx, qy, qz, qw)))


def ball_from_cdr(data: bytes) -> BallPose | None:
    """ball_from_msg of a serialized geometry_msgs/PoseStamped (None: not plain CDR)."""
    header = _cdr_header(data)
    if header is None:
        return None
    order, stamp_ns, frame_id, offset = header
    (x, y), _ = _cdr_array(data, order, offset, "d", 2)  # pose.position
    return BallPose(stamp_ns, frame_id, x, y)


def command_from_cdr(data: bytes, stamped: bool) -> tuple[int | None, Command] | None:
    """The stamp (ns; None for a Twist) and command_from_twist of a serialized
    geometry_msgs/TwistStamped (stamped) or Twist (None: not plain CDR)."""
    if stamped:
        header = _cdr_header(data)
        if header is None:
            return None
        order, stamp_ns, _, offset = header
    else:
        plain = _CDR_BYTE_ORDER.get(bytes(data[:2]))
        if plain is None:
            return None
        order, stamp_ns, offset = plain, None, 0
    (v, _, _, _, _, omega), _ = _cdr_array(data, order, offset, "d", 6)  # linear, angular
    return stamp_ns, Command(v, omega)


def decision_from_cdr(data: bytes) -> tuple[int, Step, int] | None:
    """The episode id, step_from_decision and memory revision of a serialized lfd_msgs/Decision
    (None: not plain CDR)."""
    header = _cdr_header(data)
    if header is None:
        return None
    order, stamp_ns, _, offset = header
    (episode_id, index, memory_revision), offset = _cdr_array(data, order, offset, "I", 3)
    observation, offset = _cdr_array(data, order, offset, "d", 6)
    datapoints, offset = _cdr_sequence(data, order, offset, "I")
    distances, offset = _cdr_sequence(data, order, offset, "d")
    (v, _, _, _, _, omega), offset = _cdr_array(data, order, offset, "d", 6)  # command
    neighbours, offset = _cdr_sequence(data, order, offset, "I")
    (desired_v, _, _, _, _, desired_omega), _ = _cdr_array(data, order, offset, "d", 6)
    command, desired = Command(v, omega), Command(desired_v, desired_omega)
    step = Step(stamp_ns=stamp_ns, index=index, observation=np.array(observation, dtype=np.float64),
                command=command, datapoints=datapoints, distances=distances, neighbours=neighbours,
                desired=None if desired == command else desired)
    return episode_id, step, memory_revision


def twist_from_command(command: Command) -> Twist:
    twist = Twist()
    set_twist(twist, command)
    return twist


def set_twist(twist: Twist, command: Command) -> None:
    """Fill a Twist in place: refilling one message costs a tenth of building a new one."""
    twist.linear.x = float(command.v)
    twist.angular.z = float(command.omega)


def set_time(stamp: Time, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def command_from_twist(msg: Twist | TwistStamped) -> Command:
    """The planar command in a Twist (or TwistStamped); other components are ignored."""
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return Command(twist.linear.x, twist.angular.z)


def decision_msg(step: Step, episode_id: int, memory_revision: int,
                 msg: Decision | None = None) -> Decision:
    """The Decision of a step, filled into msg if given: a node that publishes one at every step
    refills one message, as building it anew costs several times the filling."""
    msg = Decision() if msg is None else msg
    set_time(msg.header.stamp, step.stamp_ns)
    msg.episode_id = episode_id
    msg.step = step.index
    msg.memory_revision = memory_revision
    msg.observation = np.asarray(step.observation, dtype=np.float64)
    msg.datapoint = list(step.datapoints)
    msg.distance = [float(value) for value in step.distances]
    set_twist(msg.command, step.command)
    msg.neighbours = list(step.neighbours)
    set_twist(msg.desired, step.wanted)
    return msg


def step_from_decision(msg: Decision) -> Step:
    """The step a Decision reports (the inverse of decision_msg)."""
    command, desired = command_from_twist(msg.command), command_from_twist(msg.desired)
    return Step(
        stamp_ns=to_ns(msg.header.stamp),
        index=msg.step,
        observation=np.array(msg.observation, dtype=np.float64),
        command=command,
        datapoints=tuple(int(j) for j in msg.datapoint),
        distances=tuple(float(value) for value in msg.distance),
        neighbours=tuple(int(k) for k in msg.neighbours),
        desired=None if desired == command else desired,
    )
