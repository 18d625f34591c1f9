"""What a bag recorded of the graph, in the learner's own types, for offline use.

One pass over a bag (bag_reader.read_messages) turns its messages into what the live nodes make
of them, with the same conversions (lfd_learner.messages):

    odom, ball     lfd_learner.inputs Odometry and BallPose, in the order they were recorded
    cmd_vel        Commands, stamped as the learner stamps them (learner_node.py): a TwistStamped
                   by its header stamp, a plain Twist by its receive time, which in a bag is its
                   log time (so record on the clock the odometry is stamped with: with
                   use_sim_time when the graph runs on sim time)
    lfd/episode    the episodes, from their END events (which carry the start and end stamps,
                   the phase and the steps); an episode with no END in the bag never finished
    lfd/demonstration
                   the demonstrations a person marked, from their STOP marks (which carry the
                   start and end stamps); one with no STOP in the bag was never added
    lfd/decision   the learner's steps (lfd_learner.messages.step_from_decision)
    lfd/critique   the critiques the critic had applied (lfd_msgs/Critique), with their operators
    lfd/approval   the executions the learner approved into its memory (lfd_msgs/Approval)
    lfd/memory     the learner's memory status after each change

Order. A bag's log times are when the recorder took each message, and a recorder that falls
behind (a lockstep run is fast) takes each topic's backlog in turn: across topics, log-time
order is not the order of publication (an END can be logged after the critique of its
episode). So episodes, critiques and statuses are put in the order they were published (their
publish times, the publishers' source timestamps: causal on one machine), and in exact mode
inputs are paired in stamp order. Only what has no other time (a plain Twist, latest pairing)
goes by log time.

Steps are formed from the inputs with lfd_learner.inputs.InputSync, as a controller node forms
them (controller_node.py, parameter input_sync):

    exact   odometry and ball pose with equal stamps make a step (the simulator's bags)
    latest  at ticks every control period of log time, from the first recorded input on, the
            newest odometry with the newest ball pose recorded by then, once per odometry (a
            base driver and a separate ball tracker: a teleop recorded with `ros2 bag record`)
    auto    exact if more than half of the odometry messages have a ball pose of equal stamp,
            latest otherwise

A ball pose in a frame the learner cannot use makes no step, as in the node; such steps are
counted in Recording.frame_errors.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from geometry_msgs.msg import TwistStamped
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.inputs import BallPose, FrameError, Inputs, InputSync, Odometry
from lfd_learner.messages import (
    ball_from_msg,
    command_from_twist,
    odometry_from_msg,
    step_from_decision,
    to_ns,
)
from lfd_learner.operators import Advice

from lfd_bag.bag_reader import BagReadError, read_messages, read_topics
from lfd_bag.errors import LfdBagError
from lfd_msgs.msg import DemonstrationEvent, EpisodeEvent


class OfflineError(LfdBagError):
    """A bag cannot give what was asked of it: the message says which bag and what is missing."""


TOPICS: dict[str, str] = {
    "odom": "/odom",
    "ball": "/ball",
    "cmd_vel": "/cmd_vel",
    "lfd/episode": "/lfd/episode",
    "lfd/demonstration": "/lfd/demonstration",
    "lfd/decision": "/lfd/decision",
    "lfd/critique": "/lfd/critique",
    "lfd/approval": "/lfd/approval",
    "lfd/memory": "/lfd/memory",
}
"""The graph's topics, by the names the nodes use, as a bag of the root namespace holds them."""


class Sync(StrEnum):
    AUTO = "auto"
    EXACT = "exact"
    LATEST = "latest"


@dataclass(frozen=True)
class RecordedEpisode:
    """An episode that ended, from its END event."""

    episode_id: int
    phase: str
    start_ns: int
    end_ns: int  # stamp of its last state, on which nobody acts
    steps: int  # control steps the episode took
    outcome: int
    published_ns: int

    @property
    def aborted(self) -> bool:
        return self.outcome == EpisodeEvent.OUTCOME_ABORTED


@dataclass(frozen=True)
class RecordedDemonstration:
    """A demonstration a person marked, from its STOP mark."""

    demonstration_id: int
    start_ns: int  # stamp of its first step
    end_ns: int  # steps stamped before it are in it
    datapoints: int  # what the learner added from it
    published_ns: int


@dataclass(frozen=True)
class RecordedCommand:
    stamp_ns: int  # header stamp of a TwistStamped, log time of a Twist
    command: Command


@dataclass(frozen=True)
class RecordedCritique:
    """A critique as the critic published it once the learner had applied it."""

    episode_id: int
    steps: tuple[int, ...]
    g: tuple[float, ...]
    memory_revision: int
    datapoints_updated: int
    published_ns: int
    advice: tuple[Advice | None, ...] = ()  # per step; empty: none
    datapoints_advised: int = 0


@dataclass(frozen=True)
class RecordedApproval:
    """An execution the learner approved into its memory."""

    episode_id: int
    datapoints: int
    memory_revision: int
    published_ns: int


@dataclass(frozen=True)
class RecordedStatus:
    """The learner's memory after a change."""

    datapoints: int
    revision: int
    published_ns: int


@dataclass
class Recording:
    """Everything of one bag the offline tools use; inputs and commands in recorded order."""

    path: Path
    topics: dict[str, str]  # name -> type, of the whole bag
    inputs: list[tuple[int, Odometry | BallPose]] = field(default_factory=list)  # (log time, input)
    commands: list[RecordedCommand] = field(default_factory=list)
    events: list[RecordedEpisode | RecordedDemonstration | RecordedCritique | RecordedApproval] = field(
        default_factory=list)  # as published
    decisions: dict[int, list[Step]] = field(default_factory=dict)  # by episode id
    statuses: list[RecordedStatus] = field(default_factory=list)  # as published
    frame_errors: int = 0

    @property
    def episodes(self) -> list[RecordedEpisode]:
        """The episodes that ended, in the order they ended."""
        return [event for event in self.events if isinstance(event, RecordedEpisode)]

    def has(self, name: str, remap: Mapping[str, str]) -> bool:
        return topic_name(name, remap) in self.topics

    def require(self, names: Sequence[str], remap: Mapping[str, str], why: str) -> None:
        """Raises OfflineError unless the bag has every topic of names."""
        missing = [topic_name(name, remap) for name in names if not self.has(name, remap)]
        if missing:
            raise OfflineError(
                f"{self.path} has no topic {', '.join(missing)}, which {why} needs (its topics: "
                f"{', '.join(sorted(self.topics)) or 'none'}); --remap NAME:=TOPIC if it has "
                "them under other names")

    def steps(self, sync: Sync, dt: float) -> list[Inputs]:
        """The control steps the bag's inputs give, in the order a node takes them."""
        if sync is Sync.AUTO:
            sync = Sync.EXACT if self._stamps_coincide() else Sync.LATEST
        input_sync = InputSync(exact=sync is Sync.EXACT)
        steps: list[Inputs] = []
        self.frame_errors = 0
        if sync is Sync.EXACT:
            for _, item in sorted(self.inputs, key=lambda entry: entry[1].stamp_ns):
                self._take(steps, _adder(input_sync, item), item)
            return steps
        dt_ns = round(dt * 1e9)
        tick_ns = self.inputs[0][0] if self.inputs else 0
        for log_ns, item in self.inputs:
            if log_ns > tick_ns:  # the tick before this input, then the first one after it
                self._take(steps, input_sync.latest)
                tick_ns += math.ceil((log_ns - tick_ns) / dt_ns) * dt_ns
            _adder(input_sync, item)(item)
        self._take(steps, input_sync.latest)
        return steps

    def _take(self, steps: list[Inputs], pairing: Callable[..., Inputs | None], *args: object) -> None:
        """Append the step pairing(*args) completes, if any (controller_node.ControllerNode._paired)."""
        try:
            inputs = pairing(*args)
        except FrameError:
            self.frame_errors += 1
            return
        if inputs is not None:
            steps.append(inputs)

    def _stamps_coincide(self) -> bool:
        odometry = {item.stamp_ns for _, item in self.inputs if isinstance(item, Odometry)}
        balls = {item.stamp_ns for _, item in self.inputs if isinstance(item, BallPose)}
        return len(odometry & balls) * 2 > len(odometry)


def _adder(sync: InputSync, item: Odometry | BallPose) -> Callable[[Any], Inputs | None]:
    return sync.add_odometry if isinstance(item, Odometry) else sync.add_ball


def topic_name(name: str, remap: Mapping[str, str]) -> str:
    return remap.get(name, TOPICS[name])


def parse_remaps(remaps: Sequence[str]) -> dict[str, str]:
    """`name:=topic` pairs, as `ros2 run ... -r` takes them, for the names in TOPICS.

    Raises:
        OfflineError: a pair is malformed or names no topic of the graph.
    """
    parsed = {}
    for remap in remaps:
        name, separator, topic = remap.partition(":=")
        if not separator or not topic:
            raise OfflineError(f"--remap {remap!r}: expected NAME:=TOPIC, e.g. odom:=/robot/odom")
        if name.lstrip("/") not in TOPICS:
            raise OfflineError(f"--remap {remap!r}: {name!r} is none of {', '.join(TOPICS)}")
        parsed[name.lstrip("/")] = topic if topic.startswith("/") else f"/{topic}"
    return parsed


def read_recording(path: Path, remap: Mapping[str, str] | None = None) -> Recording:
    """Read what the offline tools use of a bag.

    Raises:
        OfflineError: the bag cannot be read (missing, not rosbag2 MCAP, corrupt).
    """
    remap = remap or {}
    by_topic = {topic_name(name, remap): name for name in TOPICS}
    try:
        recording = Recording(Path(path), {t.name: t.type_name for t in read_topics(path)})
        wanted = [topic for topic in by_topic if topic in recording.topics]
        for message in read_messages(path, wanted):
            _add(recording, by_topic[message.topic], message.message, message.log_time_ns,
                 message.publish_time_ns)
    except BagReadError as error:
        raise OfflineError(f"cannot read the bag {path}: {error}") from None
    recording.events.sort(key=lambda event: event.published_ns)  # stable: ties as recorded
    recording.statuses.sort(key=lambda status: status.published_ns)
    return recording


def _add(recording: Recording, name: str, msg: Any, log_time_ns: int, published_ns: int) -> None:
    if name == "odom":
        recording.inputs.append((log_time_ns, odometry_from_msg(msg)))
    elif name == "ball":
        recording.inputs.append((log_time_ns, ball_from_msg(msg)))
    elif name == "cmd_vel":
        stamp_ns = to_ns(msg.header.stamp) if isinstance(msg, TwistStamped) else log_time_ns
        recording.commands.append(RecordedCommand(stamp_ns, command_from_twist(msg)))
    elif name == "lfd/episode":
        if msg.event == EpisodeEvent.END:
            recording.events.append(RecordedEpisode(
                msg.episode_id, msg.phase, to_ns(msg.start_stamp), to_ns(msg.end_stamp), msg.steps,
                msg.outcome, published_ns))
    elif name == "lfd/demonstration":
        if msg.event == DemonstrationEvent.STOP:
            recording.events.append(RecordedDemonstration(
                msg.demonstration_id, to_ns(msg.start_stamp), to_ns(msg.end_stamp), msg.datapoints,
                published_ns))
    elif name == "lfd/decision":
        recording.decisions.setdefault(msg.episode_id, []).append(step_from_decision(msg))
    elif name == "lfd/critique":
        advice = () if not msg.operator_name else tuple(
            Advice.of(name, strength) if name else None
            for name, strength in zip(msg.operator_name, msg.strength, strict=True))
        recording.events.append(RecordedCritique(
            msg.episode_id, tuple(int(step) for step in msg.steps), tuple(float(g) for g in msg.g),
            msg.memory_revision, msg.datapoints_updated, published_ns, advice, msg.datapoints_advised))
    elif name == "lfd/approval":
        recording.events.append(RecordedApproval(msg.episode_id, msg.datapoints, msg.memory_revision,
                                                 published_ns))
    elif name == "lfd/memory":
        recording.statuses.append(RecordedStatus(msg.datapoints, msg.revision, published_ns))
