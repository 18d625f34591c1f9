"""Bags written message by message for the offline tools' tests (test_offline_*.py): what the
graph's nodes would have published, with the log and publish times a recorder would give them.

    with TestBag(tmp_path / "bag") as bag:
        bag.inputs(stamp_ns, State(...))                  # odometry and ball pose of one step
        bag.command(stamp_ns, Command(0.1, 0.2))          # TwistStamped (Twist: stamped=False)
        bag.episode(EpisodeEvent.START, 1, "train", start_ns)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from lfd_bag.bag_writer import BagWriter
from lfd_bag.schema import Durability, QosProfile
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D, quaternion_from_yaw
from lfd_learner.inputs import Inputs, pair
from lfd_learner.messages import (
    ball_from_msg,
    decision_msg,
    odometry_from_msg,
    to_time,
    twist_from_command,
)
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from lfd_msgs.msg import Critique, DemonstrationEvent, EpisodeEvent, MemoryStatus

DT_NS = 40_000_000  # config/lfd.yaml: control_rate 25 Hz
_TYPES = {
    "/odom": "nav_msgs/msg/Odometry",
    "/ball": "geometry_msgs/msg/PoseStamped",
    "/lfd/episode": "lfd_msgs/msg/EpisodeEvent",
    "/lfd/demonstration": "lfd_msgs/msg/DemonstrationEvent",
    "/lfd/decision": "lfd_msgs/msg/Decision",
    "/lfd/critique": "lfd_msgs/msg/Critique",
    "/lfd/memory": "lfd_msgs/msg/MemoryStatus",
}
_LATCHED = ("/lfd/episode", "/lfd/demonstration", "/lfd/critique", "/lfd/memory")


@dataclass(frozen=True)
class State:
    """One step's world as the inputs give it."""

    robot: Pose2D
    ball_x: float
    ball_y: float


def states(count: int, seed: int = 0) -> list[State]:
    """A smooth made-up run: the robot curving forward, the ball rolling towards it."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0.5, 1.5, 2)
    return [State(Pose2D(0.04 * i, 0.3 * math.sin(0.05 * a * i), 0.4 * math.sin(0.04 * b * i)),
                  3.0 - 0.03 * i, 1.5 - 0.02 * a * i) for i in range(count)]


def commands(count: int, seed: int = 0) -> list[Command]:
    """Commands that change by more than the acceleration limits allow now and then."""
    rng = np.random.default_rng(seed + 100)
    return [Command(float(v), float(w)) for v, w in zip(np.cumsum(rng.uniform(-0.1, 0.2, count)),
                                                        rng.uniform(-2.0, 2.0, count), strict=True)]


def to_robot(robot: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A point of the odometry frame in the robot's frame (base_link)."""
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    dx, dy = x - robot.x, y - robot.y
    return c * dx + s * dy, -s * dx + c * dy


def odometry_msg(stamp_ns: int, robot: Pose2D) -> Odometry:
    msg = Odometry()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y = robot.x, robot.y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(robot.theta)
    return msg


def ball_msg(stamp_ns: int, x: float, y: float, frame_id: str = "odom") -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = x, y
    msg.pose.orientation.w = 1.0
    return msg


def inputs_of(odometry: Odometry, ball: PoseStamped) -> Inputs:
    """The inputs a controller node takes from a step's two messages."""
    return pair(odometry_from_msg(odometry), ball_from_msg(ball))


class TestBag:
    """A bag being written; each message is logged at log_ns (default: its stamp plus 1 ms)
    and published at publish_ns (default: its log time)."""

    __test__ = False  # not a pytest test class

    def __init__(self, path: Path, stamped: bool = True) -> None:
        self.path = path
        self.stamped = stamped
        self._writer = BagWriter(path)
        self._topics: set[str] = set()

    def __enter__(self) -> TestBag:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self._writer.close()

    def write(self, topic: str, msg: object, log_ns: int, publish_ns: int | None = None) -> None:
        if topic not in self._topics:
            type_name = _TYPES.get(topic) or (
                "geometry_msgs/msg/TwistStamped" if self.stamped else "geometry_msgs/msg/Twist")
            durability = Durability.TRANSIENT_LOCAL if topic in _LATCHED else Durability.VOLATILE
            self._writer.add_topic(topic, type_name, [QosProfile(durability=durability)])
            self._topics.add(topic)
        self._writer.write(topic, serialize_message(msg), log_ns,
                           log_ns if publish_ns is None else publish_ns)

    def odometry(self, stamp_ns: int, robot: Pose2D, log_ns: int | None = None) -> Odometry:
        msg = odometry_msg(stamp_ns, robot)
        self.write("/odom", msg, stamp_ns + 1_000_000 if log_ns is None else log_ns)
        return msg

    def ball(self, stamp_ns: int, x: float, y: float, frame_id: str = "odom",
             log_ns: int | None = None) -> PoseStamped:
        msg = ball_msg(stamp_ns, x, y, frame_id)
        self.write("/ball", msg, stamp_ns + 1_000_000 if log_ns is None else log_ns)
        return msg

    def inputs(self, stamp_ns: int, state: State, ball_frame: str = "odom",
               ball_first: bool = False) -> Inputs:
        """A step's odometry and ball pose (the ball in ball_frame, logged first if ball_first);
        the inputs a node takes from them."""
        x, y = state.ball_x, state.ball_y
        if ball_frame == "base_link":
            x, y = to_robot(state.robot, x, y)
        if ball_first:
            ball = self.ball(stamp_ns, x, y, ball_frame, log_ns=stamp_ns + 500_000)
            odometry = self.odometry(stamp_ns, state.robot)
        else:
            odometry = self.odometry(stamp_ns, state.robot)
            ball = self.ball(stamp_ns, x, y, ball_frame)
        return inputs_of(odometry, ball)

    def command(self, stamp_ns: int, command: Command, log_ns: int | None = None) -> None:
        """A TwistStamped stamped stamp_ns; a plain Twist logged at stamp_ns (its receive time)."""
        twist = twist_from_command(command)
        if self.stamped:
            msg = TwistStamped()
            msg.header.stamp = to_time(stamp_ns)
            msg.twist = twist
            self.write("/cmd_vel", msg, stamp_ns + 2_000_000 if log_ns is None else log_ns)
        else:
            self.write("/cmd_vel", twist, stamp_ns)

    def episode(self, event: int, episode_id: int, phase: str, start_ns: int, end_ns: int = 0,
                steps: int = 0, outcome: int = EpisodeEvent.OUTCOME_NONE,
                log_ns: int | None = None) -> None:
        msg = EpisodeEvent(event=event, episode_id=episode_id, phase=phase, outcome=outcome,
                           start_stamp=to_time(start_ns), end_stamp=to_time(end_ns), steps=steps)
        at = (end_ns if event == EpisodeEvent.END else start_ns) + 500_000
        self.write("/lfd/episode", msg, at if log_ns is None else log_ns)

    def mark(self, event: int, demonstration_id: int, start_ns: int, end_ns: int = 0,
             datapoints: int = 0) -> None:
        """A demonstration's START or STOP mark, as the learner publishes it (the STOP once the
        demonstration is in its memory, after its last step)."""
        msg = DemonstrationEvent(event=event, demonstration_id=demonstration_id,
                                 start_stamp=to_time(start_ns), end_stamp=to_time(end_ns),
                                 datapoints=datapoints, reason="stopped")
        at = (end_ns + 50_000_000 if event == DemonstrationEvent.STOP else start_ns) + 700_000
        self.write("/lfd/demonstration", msg, at)

    def decision(self, step: Step, episode_id: int, revision: int) -> None:
        self.write("/lfd/decision", decision_msg(step, episode_id, revision), step.stamp_ns + 3_000_000)

    def critique(self, episode_id: int, steps: list[int], g: list[float], revision: int,
                 updated: int, log_ns: int, publish_ns: int | None = None) -> None:
        msg = Critique(episode_id=episode_id, steps=steps, g=g, memory_revision=revision,
                       datapoints_updated=updated, source="test")
        self.write("/lfd/critique", msg, log_ns, publish_ns)

    def status(self, datapoints: int, revision: int, log_ns: int) -> None:
        self.write("/lfd/memory", MemoryStatus(lookup="grouped", datapoints=datapoints,
                                               revision=revision), log_ns)
