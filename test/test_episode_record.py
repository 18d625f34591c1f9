"""The critic's lfd_msgs/EpisodeRecord as bytes: written (episode_record_cdr) as the message that
rclpy's classes build, read (record_from_data) back to the record in either byte order (other
encodings are left to rclpy); and GetEpisode answers the same message."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from critic_records import decisions_at, simulate
from geometry_msgs.msg import PoseStamped
from lfd_critic.episode import EpisodeRecord
from lfd_critic.messages import (
    episode_record_cdr,
    fill_get_episode,
    record_episode_id,
    record_from_cdr,
    record_from_data,
    record_from_response,
)
from lfd_learner.command import Command
from lfd_learner.geometry import quaternion_from_yaw
from lfd_learner.messages import decision_msg, to_time
from lfd_sim.messages import episode_event_msg
from lfd_sim.world import EpisodeInfo, InitialCondition
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lfd_msgs.msg import EpisodeRecord as EpisodeRecordMsg
from lfd_msgs.srv import GetEpisode

MSG = Path(__file__).resolve().parents[1] / "src" / "lfd_msgs" / "msg"
INITIAL = InitialCondition(2.5, 0.5, -0.5, 0.1, 0.2, -0.3, 0.4, "critiq", 7)


def record(steps: int, driven: bool = True, episode_id: int = 3) -> EpisodeRecord:
    """A simulated episode whose decisions have one to three datapoints and distances a step,
    some with a desired command of their own."""
    commands = [Command(1.5, 0.3 * np.sin(k)) for k in range(steps)]
    simulated = simulate(INITIAL, commands, episode_id=episode_id)
    decisions = tuple(dataclasses.replace(step, datapoints=tuple(range(k % 3 + 1)),
                                          distances=tuple(0.5 * j for j in range(k % 3 + 1)),
                                          neighbours=(1,) * (k % 2),
                                          desired=Command(2.0, 0.0) if k % 4 == 0 else None)
                      for k, step in enumerate(decisions_at(simulated.stamps_ns[:-1], commands)))
    return dataclasses.replace(simulated, decisions=decisions if driven else ())


def info_of(record: EpisodeRecord) -> EpisodeInfo:
    return EpisodeInfo(record.episode_id, record.phase, record.initial, record.start_ns, record.end_ns,
                       record.outcome, record.steps)


def revisions(record: EpisodeRecord) -> tuple[int, ...]:
    return tuple(k // 10 for k in range(len(record.decisions)))


def path_msg(record: EpisodeRecord, frame_id: str, robot: bool) -> PathMsg:
    """The path as a person's tool would build it from rclpy's classes."""
    path = PathMsg()
    path.header.stamp, path.header.frame_id = to_time(int(record.stamps_ns[-1])), frame_id
    for k, stamp in enumerate(record.stamps_ns):
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = to_time(int(stamp)), frame_id
        if robot:
            x, y, theta = record.robot[k]
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = quaternion_from_yaw(float(theta))
        else:
            x, y = record.ball[k]
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        path.poses.append(pose)
    return path


def record_msg(record: EpisodeRecord, frame_id: str) -> EpisodeRecordMsg:
    return EpisodeRecordMsg(
        episode=episode_event_msg(info_of(record)), robot_path=path_msg(record, frame_id, robot=True),
        ball_path=path_msg(record, frame_id, robot=False),
        decisions=[decision_msg(step, record.episode_id, revision)
                   for step, revision in zip(record.decisions, revisions(record), strict=True)])


def same_record(read: EpisodeRecord, expected: EpisodeRecord) -> None:
    """Equal but for the headings, which go through a quaternion."""
    for field in dataclasses.fields(EpisodeRecord):
        a, b = getattr(read, field.name), getattr(expected, field.name)
        if field.name == "robot":
            assert np.array_equal(a[:, :2], b[:, :2]) and np.allclose(a[:, 2], b[:, 2], atol=1e-12)
        elif field.name == "decisions":
            assert [dataclasses.replace(s, observation=tuple(s.observation)) for s in a] == \
                [dataclasses.replace(s, observation=tuple(s.observation)) for s in b]
        elif isinstance(a, np.ndarray):
            assert np.array_equal(a, b), field.name
        else:
            assert a == b, field.name


def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("InitialCondition", "EpisodeEvent", "Decision", "EpisodeRecord"):
        store.register(get_types_from_msg((MSG / f"{name}.msg").read_text(), f"lfd_msgs/msg/{name}"))
    return store


def test_the_record_written_as_bytes_is_the_message_rclpy_and_rosbags_read() -> None:
    """Frame names of every length up to 9 put the poses' fields at every alignment; rosbags, a
    reader nobody here wrote, reads the bytes as it reads rclpy's."""
    store, typename = typestore(), "lfd_msgs/msg/EpisodeRecord"
    for steps, driven in ((0, True), (1, False), (17, True), (40, True)):
        episode = record(steps, driven)
        for frame_id in ("f" * n for n in range(10)):
            data = episode_record_cdr(info_of(episode), episode, revisions(episode), frame_id)
            expected = record_msg(episode, frame_id)
            assert deserialize_message(data, EpisodeRecordMsg) == expected
            ours, theirs = (bytes(store.serialize_cdr(store.deserialize_cdr(bytes(raw), typename), typename))
                            for raw in (data, serialize_message(expected)))
            assert ours == theirs


def test_the_record_is_read_back_from_its_bytes_and_from_rclpys() -> None:
    for steps, driven in ((0, True), (1, False), (17, True), (40, True)):
        episode = record(steps, driven, episode_id=steps + 1)
        for data in (episode_record_cdr(info_of(episode), episode, revisions(episode), "odom"),
                     serialize_message(record_msg(episode, "odom"))):
            assert record_episode_id(data) == steps + 1
            same_record(record_from_data(data), episode)


def test_big_endian_is_read_too_and_other_encodings_left_to_rclpy() -> None:
    """Big-endian bytes from rosbags' serializer (rclpy only writes little-endian)."""
    store, typename = typestore(), "lfd_msgs/msg/EpisodeRecord"
    episode = record(12)
    data = episode_record_cdr(info_of(episode), episode, revisions(episode), "odom")
    big = bytes(store.serialize_cdr(store.deserialize_cdr(data, typename), typename, little_endian=False))
    assert big[:2] == b"\x00\x00"
    assert record_episode_id(big) == episode.episode_id
    same_record(record_from_cdr(big), episode)
    other = bytearray(data)
    other[1] = 0x07  # XCDR2 little-endian: alignment rules differ
    assert record_from_cdr(bytes(other)) is None


def test_get_episode_answers_the_record_with_its_labels() -> None:
    episode = record(9)
    labels = np.array([np.nan, 1.0, 0.0] * 3)
    response = GetEpisode.Response()
    fill_get_episode(response, info_of(episode), episode, revisions(episode), labels, "odom")
    expected = record_msg(episode, "odom")
    assert (response.episode, response.robot_path, response.ball_path, response.decisions) == \
        (expected.episode, expected.robot_path, expected.ball_path, expected.decisions)
    assert np.array_equal(response.g, labels, equal_nan=True)
    same_record(record_from_response(response), episode)
