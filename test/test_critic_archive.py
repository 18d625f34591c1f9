"""The critic's episodes on disk (lfd_critic/episode_archive.py) and what a restarted critic's
store makes of them: the same records, revisions and labels, the most recent kept."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from critic_records import straight_record
from lfd_critic.episode import EpisodeStore
from lfd_critic.episode_archive import ArchivedEpisode, EpisodeArchive, load_episode
from lfd_learner.geometry import Pose2D
from lfd_learner.inputs import BallPose, Odometry
from lfd_sim.world import Outcome


def archived(episode_id: int, steps: int = 20, with_decisions: bool = True) -> ArchivedEpisode:
    record = dataclasses.replace(straight_record(steps, with_decisions=with_decisions),
                                 episode_id=episode_id, outcome=Outcome.TIMEOUT)
    labels = np.full(len(record.decisions), math.nan)
    labels[3:6] = 0.0
    return ArchivedEpisode(record, "odom", tuple(range(len(record.decisions))), labels)


def assert_same(a: ArchivedEpisode, b: ArchivedEpisode) -> None:
    for name in ("episode_id", "phase", "initial", "outcome", "start_ns", "end_ns", "steps"):
        assert getattr(a.record, name) == getattr(b.record, name), name
    assert [(s.stamp_ns, s.index, s.observation.tolist(), s.command, s.datapoints, s.distances)
            for s in a.record.decisions] == [
        (s.stamp_ns, s.index, s.observation.tolist(), s.command, s.datapoints, s.distances)
        for s in b.record.decisions]
    for name in ("stamps_ns", "robot", "ball"):
        assert np.array_equal(getattr(a.record, name), getattr(b.record, name)), name
    assert (a.frame_id, a.memory_revisions) == (b.frame_id, b.memory_revisions)
    assert np.array_equal(a.labels, b.labels, equal_nan=True)


def test_episodes_read_back_as_they_were_saved_the_most_recent_kept(tmp_path: Path) -> None:
    archive = EpisodeArchive(tmp_path / "episodes", keep=3)
    episodes = [archived(i) for i in range(1, 5)] + [archived(5, with_decisions=False)]
    for episode in episodes:
        archive.save(episode)
    relabelled = dataclasses.replace(episodes[2], labels=np.zeros(20))
    archive.save(relabelled)  # a critique: the same file, rewritten
    assert sorted(p.name for p in (tmp_path / "episodes").iterdir()) == [
        "00000002.npz", "00000003.npz", "00000004.npz"]
    loaded, problems = EpisodeArchive(tmp_path / "episodes", keep=3).load()
    assert problems == []
    for a, b in zip(loaded, [relabelled, episodes[3], episodes[4]], strict=True):
        assert_same(a, b)


def test_unreadable_files_are_reported_and_interrupted_writes_removed(tmp_path: Path) -> None:
    directory = tmp_path / "episodes"
    archive = EpisodeArchive(directory, keep=10)
    archive.save(archived(1))
    (directory / "00000001.npz").write_bytes(b"not an episode")
    (directory / ".00000002.npz.0badf00d").write_bytes(b"half")  # a kill during a write
    (directory / "notes.txt").write_text("kept")
    reread = EpisodeArchive(directory, keep=10)
    loaded, problems = reread.load()
    assert [e.record.episode_id for e in loaded] == [1]
    assert len(problems) == 1 and "00000001.npz: not a readable lfd-episode file" in problems[0]
    assert sorted(p.name for p in directory.iterdir()) == ["00000000.npz", "00000001.npz", "notes.txt"]
    reread.save(archived(2))
    assert (directory / "00000002.npz").is_file()  # numbered after the files there
    assert load_episode(directory / "00000002.npz").record.episode_id == 2


def test_a_store_restores_records_that_answer_as_before(tmp_path: Path) -> None:
    """The critic's store given an archived episode: the same record, revisions, labels and
    frame; the transient-local history of its events that a restarted critic reads changes
    nothing; only episodes completed from messages are reported for archiving."""
    episode = archived(7)
    store = EpisodeStore(max_episodes=5)
    store.restore(episode.record, episode.frame_id, episode.memory_revisions, episode.labels)
    record = episode.record
    restored = ArchivedEpisode(store.record(7), store.frame_id(7), store.memory_revisions(7), store.labels(7))
    assert_same(restored, episode)
    info = store.info(7)
    store.start(dataclasses.replace(info, end_ns=None, outcome=Outcome.NONE, steps=0))
    store.end(info)
    assert store.completed() == []
    assert_same(ArchivedEpisode(store.record(7), "odom", store.memory_revisions(7), store.labels(7)),
                episode)
    # A new episode from messages is reported once, when it is complete.
    fresh = dataclasses.replace(info, episode_id=8, phase="train", start_ns=record.end_ns + 10**9,
                                end_ns=None, outcome=Outcome.NONE, steps=0)
    store.start(fresh)
    stamps = [fresh.start_ns + k * 40_000_000 for k in range(3)]
    store.end(dataclasses.replace(fresh, end_ns=stamps[-1], steps=2, outcome=Outcome.SUCCESS))
    for stamp in stamps:
        assert store.completed() == []
        store.add_odometry(Odometry(stamp, "odom", "base_link", Pose2D(0.0, 0.0, 0.0)))
        store.add_ball(BallPose(stamp, "odom", 1.0, 2.0))
    assert store.completed() == [8]
    assert store.completed() == []
