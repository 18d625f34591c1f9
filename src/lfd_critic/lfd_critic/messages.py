"""Conversions between the critic's plain types and ROS messages (no node): the node answers
with them and the command-line tools read them back."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped
from lfd_learner.geometry import quaternion_from_yaw, yaw_from_quaternion
from lfd_learner.messages import decision_msg, step_from_decision, to_ns, to_time
from lfd_learner.operators import Advice, OperatorError
from lfd_sim.messages import episode_event_msg, episode_info_from_msg
from lfd_sim.world import EpisodeInfo
from nav_msgs.msg import Path

from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange, RangeError
from lfd_msgs.msg import CritiqueRange as CritiqueRangeMsg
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


def _path(stamps: np.ndarray, xs: np.ndarray, ys: np.ndarray, yaws: np.ndarray | None, frame_id: str) -> Path:
    path = Path()
    path.header.frame_id = frame_id
    if len(stamps):
        path.header.stamp = to_time(int(stamps[-1]))
    for k, stamp in enumerate(stamps):
        pose = PoseStamped()
        pose.header.stamp = to_time(int(stamp))
        pose.header.frame_id = frame_id
        pose.pose.position.x = float(xs[k])
        pose.pose.position.y = float(ys[k])
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = quaternion_from_yaw(float(yaws[k])) if yaws is not None else (0.0, 0.0, 0.0, 1.0)
        path.poses.append(pose)
    return path


def fill_get_episode(response: GetEpisode.Response, info: EpisodeInfo, record: EpisodeRecord,
                     memory_revisions: tuple[int, ...], labels: np.ndarray, frame_id: str) -> None:
    """The GetEpisode answer for a complete record."""
    response.episode = episode_event_msg(info)
    robot, ball = record.robot, record.ball
    response.robot_path = _path(record.stamps_ns, robot[:, 0], robot[:, 1], robot[:, 2], frame_id)
    response.ball_path = _path(record.stamps_ns, ball[:, 0], ball[:, 1], None, frame_id)
    response.decisions = [decision_msg(step, record.episode_id, revision)
                          for step, revision in zip(record.decisions, memory_revisions, strict=True)]
    response.g = [float(g) for g in labels]


def record_from_response(response: GetEpisode.Response) -> EpisodeRecord:
    """The record in a GetEpisode answer (its labels: response.g, NaN where never critiqued)."""
    info = episode_info_from_msg(response.episode)
    if info.end_ns is None:
        raise ValueError(f"episode {info.episode_id}: a GetEpisode answer of a running episode")
    robot_poses, ball_poses = response.robot_path.poses, response.ball_path.poses
    robot = [(p.pose.position.x, p.pose.position.y,
              yaw_from_quaternion(p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                                  p.pose.orientation.w)) for p in robot_poses]
    return EpisodeRecord(
        episode_id=info.episode_id, phase=info.phase, initial=info.initial, outcome=info.outcome,
        start_ns=info.start_ns, end_ns=info.end_ns,
        steps=info.steps, stamps_ns=np.array([to_ns(p.header.stamp) for p in robot_poses], dtype=np.int64),
        robot=np.array(robot, dtype=np.float64).reshape(-1, 3),
        ball=np.array([(p.pose.position.x, p.pose.position.y) for p in ball_poses]).reshape(-1, 2),
        decisions=tuple(step_from_decision(msg) for msg in response.decisions),
    )
