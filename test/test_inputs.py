"""Pairing odometry and ball poses into control steps (exact and latest), ball frames, the
inputs, commands and decisions read from their serialized bytes, and the per-step messages
written as bytes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D, quaternion_from_yaw
from lfd_learner.inputs import BallPose, FrameError, Inputs, InputSync, Odometry, pair
from lfd_learner.messages import (
    ball_from_cdr,
    ball_from_msg,
    clock_cdr,
    command_cdr,
    command_from_cdr,
    command_from_twist,
    decision_cdr,
    decision_from_cdr,
    decision_msg,
    odometry_cdr,
    odometry_from_cdr,
    odometry_from_msg,
    point_pose_cdr,
    step_from_decision,
    to_time,
    twist_from_command,
)
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock

ROBOT = Pose2D(1.0, 2.0, math.pi / 2)
DECISION_MSG = Path(__file__).resolve().parents[1] / "src" / "lfd_msgs" / "msg" / "Decision.msg"
T = TypeVar("T")


def odometry(stamp_ns: int, pose: Pose2D = ROBOT) -> Odometry:
    return Odometry(stamp_ns, "odom", "base_link", pose)


def ball(stamp_ns: int, x: float = 3.0, y: float = 4.0, frame_id: str = "odom") -> BallPose:
    return BallPose(stamp_ns, frame_id, x, y)


def test_a_ball_in_the_odometry_frame_is_taken_as_it_is() -> None:
    assert pair(odometry(5), ball(5)) == Inputs(5, ROBOT, 3.0, 4.0, 5)


def test_a_ball_in_the_robot_frame_is_moved_into_the_odometry_frame() -> None:
    # The robot at (1, 2) faces +y: 1 m ahead and 0.5 m to its left is (0.5, 3) in odom.
    inputs = pair(odometry(5), ball(5, 1.0, 0.5, frame_id="base_link"))
    assert (inputs.ball_x, inputs.ball_y) == pytest.approx((0.5, 3.0), abs=1e-12)
    assert inputs.robot == ROBOT


def test_a_ball_in_another_frame_is_refused_with_the_frames_named() -> None:
    with pytest.raises(FrameError, match=r"'map'.*'odom'.*'base_link'"):
        pair(odometry(5), ball(5, frame_id="map"))


@pytest.mark.parametrize("ball_first", [False, True])
def test_exact_pairs_the_same_stamp_whichever_arrives_first(ball_first: bool) -> None:
    sync = InputSync(exact=True)
    adds = [lambda: sync.add_odometry(odometry(40)), lambda: sync.add_ball(ball(40))]
    if ball_first:
        adds.reverse()
    assert adds[0]() is None
    assert adds[1]() == Inputs(40, ROBOT, 3.0, 4.0, 40)
    assert sync.latest() is None  # exact mode only hands out steps as they complete


def test_exact_waits_for_the_matching_stamp() -> None:
    sync = InputSync(exact=True)
    assert sync.add_odometry(odometry(40)) is None
    assert sync.add_odometry(odometry(80)) is None
    assert sync.add_ball(ball(80)) == Inputs(80, ROBOT, 3.0, 4.0, 80)
    # 40 is older than the step just handed out: its ball, arriving late, makes no step.
    assert sync.add_ball(ball(40)) is None


def test_exact_uses_each_stamp_once() -> None:
    sync = InputSync(exact=True)
    sync.add_odometry(odometry(40))
    assert sync.add_ball(ball(40)) is not None
    assert sync.add_ball(ball(40)) is None
    assert sync.add_odometry(odometry(40)) is None


def test_exact_keeps_a_bounded_number_of_unpaired_inputs() -> None:
    sync = InputSync(exact=True)
    for stamp in range(1, 201):
        assert sync.add_odometry(odometry(stamp)) is None
    # The oldest unpaired odometry was dropped, the newest are still waiting for their ball.
    assert sync.add_ball(ball(1)) is None
    assert sync.add_ball(ball(200)) == Inputs(200, ROBOT, 3.0, 4.0, 200)


def test_exact_refuses_a_ball_in_another_frame_when_its_step_completes() -> None:
    sync = InputSync(exact=True)
    sync.add_odometry(odometry(40))
    with pytest.raises(FrameError):
        sync.add_ball(ball(40, frame_id="map"))
    assert sync.add_ball(ball(40)) is None  # the stamp was used up; no step on it
    sync.add_odometry(odometry(80))
    assert sync.add_ball(ball(80)) is not None


def test_latest_pairs_the_newest_of_each() -> None:
    sync = InputSync(exact=False)
    assert sync.latest() is None
    assert sync.add_odometry(odometry(40)) is None
    assert sync.latest() is None  # no ball yet
    assert sync.add_ball(ball(30, 1.0, 1.0)) is None
    assert sync.latest() == Inputs(40, ROBOT, 1.0, 1.0, 30)
    other = Pose2D(0.0, 0.0, 0.0)
    sync.add_odometry(odometry(80, other))
    sync.add_odometry(odometry(60))  # older than the newest: ignored
    sync.add_ball(ball(70, 2.0, 2.0))
    assert sync.latest() == Inputs(80, other, 2.0, 2.0, 70)


def test_latest_takes_one_step_per_odometry() -> None:
    sync = InputSync(exact=False)
    sync.add_odometry(odometry(40))
    sync.add_ball(ball(40))
    assert sync.latest() is not None
    assert sync.latest() is None  # the robot state was acted on already
    sync.add_ball(ball(80, 1.0, 1.0))
    assert sync.latest() is None  # a new ball alone does not make a new robot state
    sync.add_odometry(odometry(120))
    assert sync.latest() == Inputs(120, ROBOT, 1.0, 1.0, 80)


def test_latest_refuses_a_ball_in_another_frame() -> None:
    sync = InputSync(exact=False)
    sync.add_odometry(odometry(40))
    sync.add_ball(ball(40, frame_id="camera"))
    with pytest.raises(FrameError, match="camera"):
        sync.latest()
    assert sync.latest() is None  # no retry on the same odometry
    sync.add_odometry(odometry(80))
    sync.add_ball(ball(80))
    assert sync.latest() == Inputs(80, ROBOT, 3.0, 4.0, 80)


def test_a_steps_freshness_is_the_older_of_its_odometry_and_ball() -> None:
    sync = InputSync(exact=False)
    sync.add_odometry(odometry(100))
    sync.add_ball(ball(40))
    assert sync.latest().oldest_ns == 40  # the ball is the older
    sync.add_ball(ball(160))
    sync.add_odometry(odometry(120))
    assert sync.latest().oldest_ns == 120  # the odometry is
    exact = InputSync(exact=True)
    exact.add_odometry(odometry(100))
    assert exact.add_ball(ball(100)).oldest_ns == 100


def test_a_stamp_later_than_its_arrival_counts_as_its_arrival() -> None:
    """A sender's clock ahead of the node's must not make a step look fresh."""
    sync = InputSync(exact=False)
    sync.add_odometry(odometry(10_000), received_ns=90)
    sync.add_ball(ball(95), received_ns=100)
    assert sync.latest().oldest_ns == 90  # the odometry arrived at 90, stamped 10,000
    sync.add_odometry(odometry(20_000), received_ns=130)
    sync.add_ball(ball(120), received_ns=140)
    assert sync.latest().oldest_ns == 120  # a stamp earlier than its arrival counts as it is
    exact = InputSync(exact=True)
    exact.add_odometry(odometry(10_000), received_ns=50)
    assert exact.add_ball(ball(10_000), received_ns=60).oldest_ns == 50


def odometry_message(rng: np.random.Generator, frame_id: str, child_frame_id: str) -> OdometryMsg:
    msg = OdometryMsg()
    msg.header.stamp.sec, msg.header.stamp.nanosec = (int(rng.integers(0, 2**31)),
                                                      int(rng.integers(0, 10**9)))
    msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = rng.normal(size=3)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = rng.normal(size=4)
    msg.pose.covariance = rng.normal(size=36)
    msg.twist.twist.linear.x = rng.normal()
    return msg


def ball_message(rng: np.random.Generator, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = (int(rng.integers(0, 2**31)),
                                                      int(rng.integers(0, 10**9)))
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = rng.normal(size=3)
    return msg


def test_inputs_read_from_their_bytes_equal_the_decoded_messages() -> None:
    """Every frame-name length up to 9 puts the fields after it at every alignment."""
    rng = np.random.default_rng(0)
    for first in range(10):
        for second in range(10):
            odometry = odometry_message(rng, "o" * first, "b" * second)
            assert odometry_from_cdr(serialize_message(odometry)) == odometry_from_msg(odometry)
        ball = ball_message(rng, "f" * first)
        assert ball_from_cdr(serialize_message(ball)) == ball_from_msg(ball)


@pytest.mark.parametrize("component", [math.inf, -math.inf, math.nan])
def test_an_orientation_that_is_not_finite_gives_a_heading_that_is_not_finite(component: float) -> None:
    """So that the controllers refuse it like a NaN position (bench/bench_faults.py's hostile
    odometry: (0, 0, inf, 1) was read as a heading of 3 pi / 4 and driven on)."""
    msg = OdometryMsg()
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = component, 1.0
    for odometry in (odometry_from_msg(msg), odometry_from_cdr(serialize_message(msg))):
        assert math.isnan(odometry.pose.theta)


def test_big_endian_cdr_is_read_too() -> None:
    """Big-endian bytes from rosbags' serializer (rclpy only writes little-endian)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(1)
    odometry, ball = odometry_message(rng, "odom", "base_link"), ball_message(rng, "base_link")
    cases = ((odometry, "nav_msgs/msg/Odometry", odometry_from_cdr, odometry_from_msg),
             (ball, "geometry_msgs/msg/PoseStamped", ball_from_cdr, ball_from_msg))
    for msg, typename, from_cdr, from_msg in cases:
        same = store.deserialize_cdr(bytes(serialize_message(msg)), typename)
        big = bytes(store.serialize_cdr(same, typename, little_endian=False))
        assert big[:2] == b"\x00\x00"
        assert from_cdr(big) == from_msg(msg)


def test_other_encodings_are_left_to_rclpy() -> None:
    data = bytearray(serialize_message(ball_message(np.random.default_rng(2), "odom")))
    data[1] = 0x07  # XCDR2 little-endian: alignment rules differ
    assert ball_from_cdr(bytes(data)) is None
    assert odometry_from_cdr(bytes(data)) is None


# Commands and decisions read from their bytes.

STAMPS = (0, 1, -1, 1_234_567_890_123_456, (2**31 - 1) * 1_000_000_000 + 999_999_999,
          -(2**31) * 1_000_000_000)
FRAMES = tuple("f" * n for n in range(10)) + ("base_link_with_a_long_name",)


def stamped(msg: T, stamp_ns: int, frame_id: str) -> T:
    msg.header.stamp, msg.header.frame_id = to_time(stamp_ns), frame_id
    return msg


def random_step(rng: np.random.Generator, groups: int, stamp_ns: int) -> Step:
    return Step(stamp_ns=stamp_ns, index=int(rng.integers(0, 2**32)), observation=rng.normal(size=6),
                command=Command(*rng.normal(size=2)),
                datapoints=tuple(int(j) for j in rng.integers(0, 2**32, size=groups)),
                distances=tuple(float(d) for d in rng.normal(size=groups)))


def comparable(step: Step) -> Step:
    """The step with its observation as a tuple (steps with arrays do not compare with ==)."""
    return dataclasses.replace(step, observation=tuple(step.observation))


def test_commands_and_decisions_read_from_their_bytes_equal_the_decoded_messages() -> None:
    """Every frame-name length up to 9, with every component of the twists set (only v and
    omega are read)."""
    rng = np.random.default_rng(6)
    for stamp in STAMPS:
        for frame_id in FRAMES:
            twist = Twist()
            twist.linear.x, twist.linear.y, twist.linear.z = rng.normal(scale=10.0, size=3)
            twist.angular.x, twist.angular.y, twist.angular.z = rng.normal(scale=10.0, size=3)
            msg = stamped(TwistStamped(twist=twist), stamp, frame_id)
            assert command_from_cdr(serialize_message(msg), stamped=True) == (stamp, command_from_twist(msg))
            assert command_from_cdr(serialize_message(twist), stamped=False) == \
                (None, command_from_twist(twist))
            for groups in (0, 1, 2, 3, 1000):
                step = random_step(rng, groups, stamp)
                decision = stamped(decision_msg(step, 7, 2**32 - 1), stamp, frame_id)
                decision.command.linear.y = decision.command.angular.x = 1.0
                episode_id, read, revision = decision_from_cdr(serialize_message(decision))
                assert (episode_id, comparable(read), revision) == (7, comparable(step), 2**32 - 1)
                assert comparable(read) == comparable(step_from_decision(decision))


def test_big_endian_commands_and_decisions_are_read_too() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(DECISION_MSG.read_text(), "lfd_msgs/msg/Decision"))

    def big_endian(msg: object, typename: str) -> bytes:
        big = bytes(store.serialize_cdr(store.deserialize_cdr(bytes(serialize_message(msg)), typename),
                                        typename, little_endian=False))
        assert big[:2] == b"\x00\x00"
        return big

    rng = np.random.default_rng(7)
    command = Command(*rng.normal(size=2))
    twist = stamped(TwistStamped(twist=twist_from_command(command)), 123_456_789_012, "base_link")
    assert command_from_cdr(big_endian(twist, "geometry_msgs/msg/TwistStamped"), stamped=True) == \
        (123_456_789_012, command)
    assert command_from_cdr(big_endian(twist.twist, "geometry_msgs/msg/Twist"), stamped=False) == \
        (None, command)
    for groups in (0, 3):
        step = random_step(rng, groups, 123_456_789_012)
        data = big_endian(decision_msg(step, 4, 5), "lfd_msgs/msg/Decision")
        episode_id, read, revision = decision_from_cdr(data)
        assert (episode_id, comparable(read), revision) == (4, comparable(step), 5)


def test_commands_and_decisions_in_other_encodings_are_left_to_rclpy() -> None:
    twist = twist_from_command(Command(1.0, 2.0))
    step = random_step(np.random.default_rng(8), 2, 5)
    for msg, read in ((twist, lambda data: command_from_cdr(data, stamped=False)),
                      (stamped(TwistStamped(twist=twist), 5, "odom"),
                       lambda data: command_from_cdr(data, stamped=True)),
                      (decision_msg(step, 1, 0), decision_from_cdr)):
        data = bytearray(serialize_message(msg))
        data[1] = 0x07  # XCDR2 little-endian
        assert read(bytes(data)) is None


# The per-step messages written as bytes (the simulator's and the controllers').

def test_the_messages_written_as_bytes_are_the_messages_rclpy_and_rosbags_read() -> None:
    """Every frame-name length up to 9 puts the fields after it at every alignment; rosbags, a
    reader nobody here wrote, reads the bytes as it reads rclpy's (whose padding bytes are left
    as they were in memory, so that the bytes themselves differ)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(DECISION_MSG.read_text(), "lfd_msgs/msg/Decision"))

    def same(data: bytes, msg: object, typename: str) -> None:
        assert deserialize_message(data, type(msg)) == msg
        ours, theirs = (bytes(store.serialize_cdr(store.deserialize_cdr(bytes(raw), typename), typename))
                        for raw in (data, serialize_message(msg)))
        assert ours == theirs

    rng = np.random.default_rng(9)
    for stamp in STAMPS:
        for frame_id in FRAMES:
            x, y, yaw, v, omega = (float(value) for value in rng.normal(size=5))
            odometry = stamped(OdometryMsg(child_frame_id=frame_id[:3]), stamp, frame_id)
            odometry.pose.pose.position.x, odometry.pose.pose.position.y = x, y
            q = odometry.pose.pose.orientation
            q.x, q.y, q.z, q.w = quaternion_from_yaw(yaw)
            odometry.twist.twist.linear.x, odometry.twist.twist.angular.z = v, omega
            same(odometry_cdr(stamp, frame_id, frame_id[:3], x, y, yaw, v, omega), odometry,
                 "nav_msgs/msg/Odometry")
            ball = stamped(PoseStamped(), stamp, frame_id)
            ball.pose.position.x, ball.pose.position.y, ball.pose.orientation.w = x, y, 1.0
            same(point_pose_cdr(stamp, frame_id, x, y), ball, "geometry_msgs/msg/PoseStamped")
            command = Command(v, omega)
            twist = stamped(TwistStamped(twist=twist_from_command(command)), stamp, frame_id)
            same(command_cdr(command, stamp, frame_id), twist, "geometry_msgs/msg/TwistStamped")
            for groups in (0, 1, 2, 3, 1000):
                step = dataclasses.replace(random_step(rng, groups, stamp),
                                           neighbours=tuple(range(1, groups % 4)),
                                           desired=Command(*rng.normal(size=2)) if groups % 2 else None)
                same(decision_cdr(step, 7, 2**32 - 1), decision_msg(step, 7, 2**32 - 1),
                     "lfd_msgs/msg/Decision")
        same(clock_cdr(stamp), Clock(clock=to_time(stamp)), "rosgraph_msgs/msg/Clock")
    command = Command(*rng.normal(size=2))
    same(command_cdr(command), twist_from_command(command), "geometry_msgs/msg/Twist")
