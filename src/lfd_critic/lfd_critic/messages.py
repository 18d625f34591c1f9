"""Conversions between the critic's plain types and ROS messages (no node): the node answers
with them and the command-line tools read them back."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from lfd_learner.geometry import quaternion_from_yaw, yaw_from_quaternion
from lfd_learner.messages import (
    CdrWriter,
    cdr_array,
    cdr_byte_order,
    cdr_text,
    decision_at,
    header_at,
    write_decision,
)
from lfd_learner.operators import Advice, OperatorError
from lfd_sim.messages import episode_info_at, write_episode_event
from lfd_sim.world import EpisodeInfo
from rclpy.serialization import deserialize_message, serialize_message

from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange, RangeError
from lfd_msgs.msg import CritiqueRange as CritiqueRangeMsg
from lfd_msgs.msg import EpisodeRecord as EpisodeRecordMsg
from lfd_msgs.srv import GetEpisode


def range_from_msg(msg: CritiqueRangeMsg) -> CritiqueRange:
    """Raises RangeError for an unknown operator or a strength out of its range."""
    try:
        advice = Advice.of(msg.operator_name, msg.strength) if msg.operator_name else None
    except OperatorError as error:
        raise RangeError(f"range [{msg.start:g}, {msg.end:g}): {error}") from None
    return CritiqueRange(msg.start, msg.end, msg.g, advice)


def range_msg(critique_range: CritiqueRange) -> CritiqueRangeMsg:
    advice = critique_range.advice
    return CritiqueRangeMsg(start=float(critique_range.start), end=float(critique_range.end),
                            g=float(critique_range.g),
                            operator_name="" if advice is None else advice.operator.name,
                            strength=0.0 if advice is None else advice.strength)


def operator_fields(advice: Sequence[Advice | None]) -> dict[str, list]:
    """The per-step operator_name and strength of ApplyCritique and Critique (both empty when no
    step has an operator)."""
    if all(a is None for a in advice):
        return {"operator_name": [], "strength": []}
    return {"operator_name": ["" if a is None else a.operator.name for a in advice],
            "strength": [0.0 if a is None else a.strength for a in advice]}


def episode_record_cdr(info: EpisodeInfo, record: EpisodeRecord, memory_revisions: tuple[int, ...],
                       frame_id: str) -> bytes:
    """The lfd_msgs/EpisodeRecord of a complete record, serialized (plain little-endian CDR):
    a tenth of the time rclpy's message classes take to be built and serialized."""
    writer = CdrWriter()
    write_episode_event(writer, info)
    stamps = record.stamps_ns.tolist()
    robot = [(x, y, *quaternion_from_yaw(theta)) for x, y, theta in record.robot.tolist()]
    ball = [(x, y, 0.0, 0.0, 0.0, 1.0) for x, y in record.ball.tolist()]
    frame = cdr_text(frame_id)
    pose = (("i", 1), ("I", 1), ("s", frame[0]), ("d", 7))  # a PoseStamped
    for poses in (robot, ball):
        writer.header(stamps[-1] if stamps else 0, frame_id)
        writer.write((("I", 1),), len(stamps))
        for stamp, (x, y, *orientation) in zip(stamps, poses, strict=True):
            writer.write(pose, *divmod(stamp, 1_000_000_000), *frame, x, y, 0.0, *orientation)
    writer.write((("I", 1),), len(record.decisions))
    for step, revision in zip(record.decisions, memory_revisions, strict=True):
        write_decision(writer, step, record.episode_id, revision)
    return writer.bytes()


def fill_get_episode(response: GetEpisode.Response, info: EpisodeInfo, record: EpisodeRecord,
                     memory_revisions: tuple[int, ...], labels: np.ndarray, frame_id: str) -> None:
    """The GetEpisode answer for a complete record: episode_record_cdr's, read by rclpy."""
    msg = deserialize_message(episode_record_cdr(info, record, memory_revisions, frame_id), EpisodeRecordMsg)
    response.episode, response.robot_path, response.ball_path, response.decisions = \
        msg.episode, msg.robot_path, msg.ball_path, msg.decisions
    response.g = [float(g) for g in labels]


def record_from_response(response: GetEpisode.Response) -> EpisodeRecord:
    """The record in a GetEpisode answer (its labels: response.g, NaN where never critiqued),
    read as record_from_data reads an EpisodeRecord.

    Raises:
        ValueError: the answer is of a running episode.
    """
    msg = EpisodeRecordMsg(episode=response.episode, robot_path=response.robot_path,
                           ball_path=response.ball_path, decisions=response.decisions)
    return record_from_data(serialize_message(msg))


def record_episode_id(data: bytes) -> int:
    """The episode id of a serialized lfd_msgs/EpisodeRecord."""
    order = cdr_byte_order(data)
    if order is None:
        return deserialize_message(data, EpisodeRecordMsg).episode.episode_id
    return episode_info_at(data, order, 0)[0].episode_id


def record_from_data(data: bytes) -> EpisodeRecord:
    """The record in a serialized lfd_msgs/EpisodeRecord (ValueError: of a running episode)."""
    record = record_from_cdr(data)
    if record is None:  # another encoding: rclpy reads it, its bytes in plain CDR are read here
        record = record_from_cdr(serialize_message(deserialize_message(data, EpisodeRecordMsg)))
    assert record is not None, "rclpy serializes to plain CDR"
    return record


def record_from_cdr(data: bytes) -> EpisodeRecord | None:
    """The record in a serialized lfd_msgs/EpisodeRecord, read from its bytes: a sixth of the
    time rclpy takes to build its message classes (None: not plain CDR)."""
    order = cdr_byte_order(data)
    if order is None:
        return None
    info, offset = episode_info_at(data, order, 0)
    if info.end_ns is None:
        raise ValueError(f"episode {info.episode_id}: an EpisodeRecord of a running episode")
    paths = []
    for _ in range(2):  # robot_path, ball_path: header, then PoseStamped[]
        _, _, offset = header_at(data, order, offset)
        (count,), offset = cdr_array(data, order, offset, "I", 1)
        stamps, poses = [], []
        for _ in range(count):
            stamp_ns, _, offset = header_at(data, order, offset)
            pose, offset = cdr_array(data, order, offset, "d", 7)  # position, orientation
            stamps.append(stamp_ns)
            poses.append(pose)
        paths.append((stamps, np.array(poses, dtype=np.float64).reshape(-1, 7)))
    (count,), offset = cdr_array(data, order, offset, "I", 1)
    decisions = []
    for _ in range(count):
        _, step, _, offset = decision_at(data, order, offset)
        decisions.append(step)
    (stamps, robot), (_, ball) = paths
    return EpisodeRecord(
        episode_id=info.episode_id, phase=info.phase, initial=info.initial, outcome=info.outcome,
        start_ns=info.start_ns, end_ns=info.end_ns, steps=info.steps,
        stamps_ns=np.array(stamps, dtype=np.int64),
        robot=np.column_stack([robot[:, 0], robot[:, 1], [yaw_from_quaternion(*q) for q in robot[:, 3:]]]),
        ball=ball[:, :2], decisions=tuple(decisions))
