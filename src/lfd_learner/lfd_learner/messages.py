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
# The readers at an offset (cdr_*, *_at) take the byte order (cdr_byte_order) and an offset in
# the payload, and give what they read and the offset after it, for messages within messages.

_CDR_BYTE_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}  # encapsulation id: CDR_BE, CDR_LE
_PAYLOAD = 4  # the encapsulation header; alignment counts from the end of it


def cdr_byte_order(data: bytes) -> str | None:
    """The struct byte order of plain CDR data; None for any other encapsulation."""
    return _CDR_BYTE_ORDER.get(bytes(data[:2]))


def _aligned(offset: int, alignment: int) -> int:
    return -(-offset // alignment) * alignment


def cdr_string(data: bytes, order: str, offset: int) -> tuple[str, int]:
    offset = _aligned(offset, 4)
    (length,) = struct.unpack_from(order + "I", data, _PAYLOAD + offset)  # with its NUL
    start = _PAYLOAD + offset + 4
    return data[start : start + length - 1].decode(), offset + 4 + length


def cdr_array(data: bytes, order: str, offset: int, code: str, count: int) -> tuple[tuple, int]:
    """count values of struct code ("B" uint8, "I" uint32, "d" float64) at offset."""
    size = struct.calcsize(code)
    offset = _aligned(offset, size)
    return struct.unpack_from(f"{order}{count}{code}", data, _PAYLOAD + offset), offset + count * size


def cdr_sequence(data: bytes, order: str, offset: int, code: str) -> tuple[tuple, int]:
    """The values of a sequence: its uint32 length, then its elements."""
    (count,), offset = cdr_array(data, order, offset, "I", 1)
    return cdr_array(data, order, offset, code, count)


def cdr_stamp(data: bytes, order: str, offset: int) -> tuple[int, int]:
    """A builtin_interfaces/Time (int32 sec, uint32 nanosec), in ns."""
    (sec, nanosec), offset = cdr_array(data, order, offset, "i", 2)
    return sec * 1_000_000_000 + nanosec, offset


def header_at(data: bytes, order: str, offset: int) -> tuple[int, str, int]:
    """The stamp (ns) and frame_id of a std_msgs/Header."""
    stamp_ns, offset = cdr_stamp(data, order, offset)
    frame_id, offset = cdr_string(data, order, offset)
    return stamp_ns, frame_id, offset


def _cdr_header(data: bytes) -> tuple[str, int, str, int] | None:
    """(byte order, stamp in ns, frame_id, payload offset after it) of a message that begins with
    a std_msgs/Header; None if it is not plain CDR."""
    order = cdr_byte_order(data)
    if order is None:
        return None
    return order, *header_at(data, order, 0)


def stamp_from_cdr(data: bytes) -> int | None:
    """The stamp (ns) of a serialized message that begins with one (a std_msgs/Header's, a
    rosgraph_msgs/Clock), read alone (None: not plain CDR)."""
    order = cdr_byte_order(data)
    return None if order is None else cdr_stamp(data, order, 0)[0]


def odometry_from_cdr(data: bytes) -> Odometry | None:
    """odometry_from_msg of a serialized nav_msgs/Odometry (None: not plain CDR)."""
    header = _cdr_header(data)
    if header is None:
        return None
    order, stamp_ns, frame_id, offset = header
    child_frame_id, offset = cdr_string(data, order, offset)
    (x, y, _, qx, qy, qz, qw), _ = cdr_array(data, order, offset, "d", 7)  # pose.pose
    return Odometry(stamp_ns, frame_id, child_frame_id, Pose2D(x, y, yaw_from_quaternion(qx, qy, qz, qw)))


def ball_from_cdr(data: bytes) -> BallPose | None:
    """ball_from_msg of a serialized geometry_msgs/PoseStamped (None: not plain CDR)."""
    header = _cdr_header(data)
    if header is None:
        return None
    order, stamp_ns, frame_id, offset = header
    (x, y), _ = cdr_array(data, order, offset, "d", 2)  # pose.position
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
        plain = cdr_byte_order(data)
        if plain is None:
            return None
        order, stamp_ns, offset = plain, None, 0
    (v, _, _, _, _, omega), _ = cdr_array(data, order, offset, "d", 6)  # linear, angular
    return stamp_ns, Command(v, omega)


def decision_from_cdr(data: bytes) -> tuple[int, Step, int] | None:
    """The episode id, step_from_decision and memory revision of a serialized lfd_msgs/Decision
    (None: not plain CDR)."""
    order = cdr_byte_order(data)
    return None if order is None else decision_at(data, order, 0)[:3]


def decision_at(data: bytes, order: str, offset: int) -> tuple[int, Step, int, int]:
    """decision_from_cdr of an lfd_msgs/Decision at offset, and the offset after it."""
    stamp_ns, _, offset = header_at(data, order, offset)
    (episode_id, index, memory_revision), offset = cdr_array(data, order, offset, "I", 3)
    observation, offset = cdr_array(data, order, offset, "d", 6)
    datapoints, offset = cdr_sequence(data, order, offset, "I")
    distances, offset = cdr_sequence(data, order, offset, "d")
    (v, _, _, _, _, omega), offset = cdr_array(data, order, offset, "d", 6)  # command
    neighbours, offset = cdr_sequence(data, order, offset, "I")
    (desired_v, _, _, _, _, desired_omega), offset = cdr_array(data, order, offset, "d", 6)
    command, desired = Command(v, omega), Command(desired_v, desired_omega)
    step = Step(stamp_ns=stamp_ns, index=index, observation=np.array(observation, dtype=np.float64),
                command=command, datapoints=datapoints, distances=distances, neighbours=neighbours,
                desired=None if desired == command else desired)
    return episode_id, step, memory_revision, offset


# The per-step outputs as serialized bytes, which rclpy publishes as they are: publishing an
# Odometry or a Decision to a reader in another process took 1.3-3.3 times as long from message
# classes, which rclpy turns into bytes, as from these, building them included
# (bench/bench_sim.py). Plain little-endian CDR, which rclpy reads back as the same message.

_LITTLE_ENDIAN = b"\x00\x01\x00\x00"  # the encapsulation header of plain little-endian CDR


_STAMP = (("i", 1), ("I", 1))  # a builtin_interfaces/Time: int32 sec, uint32 nanosec


@functools.cache
def _format(fields: tuple[tuple[str, int], ...], start: int) -> tuple[str, int]:
    """The struct format of fields (struct code, count) written from a payload offset that is
    start modulo 8, and the bytes they take: "s" a string of count bytes with its NUL, after its
    uint32 length; "B" (uint8), "i" (int32), "I" (uint32) or "d" (float64) count values; "z"
    count float64 zeros, not passed to pack. Each value is aligned to its size from the
    payload's start; an empty array is not aligned."""
    parts, offset = [], start
    for code, count in fields:
        items = [("I", 1, 4), ("s", count, 1)] if code == "s" else \
            [("x", 8 * count, 8)] if code == "z" else [(code, count, struct.calcsize(code))]
        for item, n, size in items:
            if n == 0:
                continue
            padding = -offset % size
            parts.append(f"{padding}x{n}{item}" if padding else f"{n}{item}")
            offset += padding + (n if item == "x" else n * size)
    return "".join(parts), offset - start


@functools.cache
def _layout(fields: tuple[tuple[str, int], ...]) -> struct.Struct:
    """The struct of a whole message that begins with a stamp (a std_msgs/Header's or a Clock's),
    then fields as _format takes them."""
    return struct.Struct("<4s" + _format(_STAMP + fields, 0)[0])


class CdrWriter:
    """A message of plain little-endian CDR, written field after field (_format's codes) and
    packed at once: for messages whose shape is not known beforehand (sequences of messages)."""

    def __init__(self) -> None:
        self._formats = ["<4s"]
        self._values: list = [_LITTLE_ENDIAN]
        self._offset = 0

    def write(self, fields: tuple[tuple[str, int], ...], *values: object) -> None:
        form, size = _format(fields, self._offset % 8)
        self._formats.append(form)
        self._values.extend(values)
        self._offset += size

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """A std_msgs/Header."""
        frame = cdr_text(frame_id)
        self.write((*_STAMP, ("s", frame[0])), *divmod(stamp_ns, 1_000_000_000), *frame)

    def bytes(self) -> bytes:
        return struct.pack("".join(self._formats), *self._values)


def _stamp(ns: int) -> tuple[bytes, int, int]:
    return (_LITTLE_ENDIAN, *divmod(ns, 1_000_000_000))


def cdr_text(text: str) -> tuple[int, bytes]:
    """A string's length with its NUL and its bytes: the two values of an "s" field."""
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
    frame, child = cdr_text(frame_id), cdr_text(child_frame_id)
    layout = _layout((("s", frame[0]), ("s", child[0]), ("d", 7), ("z", 36), ("d", 6), ("z", 36)))
    return layout.pack(*_stamp(stamp_ns), *frame, *child, x, y, 0.0, *quaternion_from_yaw(yaw), v,
                       0.0, 0.0, 0.0, 0.0, omega)


def point_pose_cdr(stamp_ns: int, frame_id: str, x: float, y: float) -> bytes:
    """A geometry_msgs/PoseStamped at (x, y, 0), unrotated."""
    frame = cdr_text(frame_id)
    return _layout((("s", frame[0]), ("d", 7))).pack(*_stamp(stamp_ns), *frame, x, y, 0.0, 0.0,
                                                      0.0, 0.0, 1.0)


_TWIST = struct.Struct("<4s6d")


def command_cdr(command: Command, stamp_ns: int | None = None, frame_id: str = "") -> bytes:
    """A geometry_msgs/TwistStamped of the command, or a Twist when stamp_ns is None."""
    twist = (float(command.v), 0.0, 0.0, 0.0, 0.0, float(command.omega))
    if stamp_ns is None:
        return _TWIST.pack(_LITTLE_ENDIAN, *twist)
    frame = cdr_text(frame_id)
    return _layout((("s", frame[0]), ("d", 6))).pack(*_stamp(stamp_ns), *frame, *twist)


def _decision(step: Step, episode_id: int, memory_revision: int) -> tuple[tuple[tuple[str, int], ...], tuple]:
    """The fields (_format's) and values of a Decision after its header's stamp."""
    datapoints, distances, neighbours = step.datapoints, step.distances, step.neighbours
    fields = (("s", 1), ("I", 3), ("d", 6), ("I", 1), ("I", len(datapoints)), ("I", 1),
              ("d", len(distances)), ("d", 6), ("I", 1), ("I", len(neighbours)), ("d", 6))
    command, wanted = step.command, step.wanted
    values = (1, b"\x00", episode_id, step.index, memory_revision, *map(float, step.observation),
              len(datapoints), *datapoints, len(distances), *map(float, distances),
              float(command.v), 0.0, 0.0, 0.0, 0.0, float(command.omega), len(neighbours),
              *neighbours, float(wanted.v), 0.0, 0.0, 0.0, 0.0, float(wanted.omega))
    return fields, values


def decision_cdr(step: Step, episode_id: int, memory_revision: int) -> bytes:
    """decision_msg(step, episode_id, memory_revision), serialized."""
    fields, values = _decision(step, episode_id, memory_revision)
    return _layout(fields).pack(*_stamp(step.stamp_ns), *values)


def write_decision(writer: CdrWriter, step: Step, episode_id: int, memory_revision: int) -> None:
    """decision_cdr's message, within a message."""
    fields, values = _decision(step, episode_id, memory_revision)
    writer.write(_STAMP + fields, *divmod(step.stamp_ns, 1_000_000_000), *values)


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
