"""Conversions between ROS messages and the plain types of this package (no node, no rclpy)."""

from __future__ import annotations

import functools
import struct

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg

from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D, quaternion_from_yaw, yaw_from_quaternion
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


# The per-step outputs as serialized bytes, which rclpy publishes as they are: publishing an
# Odometry or a Decision to a reader in another process took 1.3-3.3 times as long from message
# classes, which rclpy turns into bytes, as from these, building them included
# (bench/bench_sim.py). Plain little-endian CDR, which rclpy reads back as the same message.

_LITTLE_ENDIAN = b"\x00\x01\x00\x00"  # the encapsulation header of plain little-endian CDR


@functools.cache
def _layout(fields: tuple[tuple[str, int], ...]) -> struct.Struct:
    """The struct of a message that begins with a stamp (a std_msgs/Header's or a Clock's: int32
    sec, uint32 nanosec), then fields of (struct code, count): "s" a string of count bytes with
    its NUL, after its uint32 length; "I" (uint32) or "d" (float64) count values; "z" count
    float64 zeros, not passed to pack. Each value is aligned to its size from the payload's
    start; an empty array is not aligned."""
    parts, offset = ["<4siI"], 8
    for code, count in fields:
        items = [("I", 1, 4), ("s", count, 1)] if code == "s" else \
            [("x", 8 * count, 8)] if code == "z" else [(code, count, struct.calcsize(code))]
        for item, n, size in items:
            if n == 0:
                continue
            padding = -offset % size
            parts.append(f"{padding}x{n}{item}" if padding else f"{n}{item}")
            offset += padding + (n if item == "x" else n * size)
    return struct.Struct("".join(parts))


def _stamp(ns: int) -> tuple[bytes, int, int]:
    return (_LITTLE_ENDIAN, *divmod(ns, 1_000_000_000))


def _string(text: str) -> tuple[int, bytes]:
    raw = text.encode() + b"\x00"
    return len(raw), raw


_CLOCK = _layout(())


def clock_cdr(ns: int) -> bytes:
    """A rosgraph_msgs/Clock at ns."""
    return _CLOCK.pack(*_stamp(ns))


def odometry_cdr(stamp_ns: int, frame_id: str, child_frame_id: str, x: float, y: float, yaw: float,
                 v: float, omega: float) -> bytes:
    """A nav_msgs/Odometry of a planar pose and twist (v, omega in child_frame_id), with
    covariances of zero."""
    frame, child = _string(frame_id), _string(child_frame_id)
    layout = _layout((("s", frame[0]), ("s", child[0]), ("d", 7), ("z", 36), ("d", 6), ("z", 36)))
    return layout.pack(*_stamp(stamp_ns), *frame, *child, x, y, 0.0, *quaternion_from_yaw(yaw), v,
                       0.0, 0.0, 0.0, 0.0, omega)


def point_pose_cdr(stamp_ns: int, frame_id: str, x: float, y: float) -> bytes:
    """A geometry_msgs/PoseStamped at (x, y, 0), unrotated."""
    frame = _string(frame_id)
    return _layout((("s", frame[0]), ("d", 7))).pack(*_stamp(stamp_ns), *frame, x, y, 0.0, 0.0,
                                                      0.0, 0.0, 1.0)


_TWIST = struct.Struct("<4s6d")


def command_cdr(command: Command, stamp_ns: int | None = None, frame_id: str = "") -> bytes:
    """A geometry_msgs/TwistStamped of the command, or a Twist when stamp_ns is None."""
    twist = (float(command.v), 0.0, 0.0, 0.0, 0.0, float(command.omega))
    if stamp_ns is None:
        return _TWIST.pack(_LITTLE_ENDIAN, *twist)
    frame = _string(frame_id)
    return _layout((("s", frame[0]), ("d", 6))).pack(*_stamp(stamp_ns), *frame, *twist)


def decision_cdr(step: Step, episode_id: int, memory_revision: int) -> bytes:
    """decision_msg(step, episode_id, memory_revision), serialized."""
    datapoints, distances, neighbours = step.datapoints, step.distances, step.neighbours
    layout = _layout((("s", 1), ("I", 3), ("d", 6), ("I", 1), ("I", len(datapoints)), ("I", 1),
                      ("d", len(distances)), ("d", 6), ("I", 1), ("I", len(neighbours)), ("d", 6)))
    command, wanted = step.command, step.wanted
    return layout.pack(*_stamp(step.stamp_ns), 1, b"\x00", episode_id, step.index, memory_revision,
                       *map(float, step.observation), len(datapoints), *datapoints, len(distances),
                       *map(float, distances), float(command.v), 0.0, 0.0, 0.0, 0.0,
                       float(command.omega), len(neighbours), *neighbours, float(wanted.v), 0.0,
                       0.0, 0.0, 0.0, float(wanted.omega))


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
    """The Decision of a step, filled into msg if given: refilling one message costs a fraction
    of building it anew (the nodes publish decision_cdr's bytes instead)."""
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
