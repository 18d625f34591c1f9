"""Records built from the topics' messages (lfd_critic/episode.py), whatever order they come in."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace

import numpy as np
import pytest
from critic_records import DT_NS, decisions_at, straight_record
from lfd_critic.episode import EpisodeError, EpisodeRecord, EpisodeStore
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D
from lfd_learner.inputs import BallPose, Odometry
from lfd_sim.world import EpisodeInfo, InitialCondition, Outcome

INITIAL = InitialCondition(3.0, 2.0, -1.0, -0.5, set="critiq", index=7)


@dataclass
class Messages:
    """Everything the topics carry about one episode."""

    start: EpisodeInfo
    end: EpisodeInfo
    odometry: list[Odometry]
    balls: list[BallPose]
    decisions: list[Step]  # including the learner's step on the last state, which does not count

    def all(self) -> list[object]:
        return [self.start, self.end, *self.odometry, *self.balls, *self.decisions]


def episode(episode_id: int = 5, steps: int = 20, start_ns: int = 10_000_000_000,
            phase: str = "critique") -> Messages:
    stamps = [start_ns + k * DT_NS for k in range(steps + 1)]
    start = EpisodeInfo(episode_id, phase, INITIAL, start_ns)
    end = replace(start, end_ns=stamps[-1], outcome=Outcome.SUCCESS, steps=steps)
    odometry = [Odometry(s, "odom", "base_link", Pose2D(0.1 * k, 0.05 * k, 0.01 * k))
                for k, s in enumerate(stamps)]
    balls = [BallPose(s, "odom", 3.0 - 0.04 * k, 2.0 - 0.02 * k) for k, s in enumerate(stamps)]
    return Messages(start, end, odometry, balls, list(decisions_at(stamps)))


def feed(store: EpisodeStore, messages: list[object], episode_id: int = 5) -> None:
    """Hand the messages to the store, as the critic node does; decisions of episode_id."""
    for message in messages:
        if isinstance(message, EpisodeInfo):
            (store.start if message.end_ns is None else store.end)(message)
        elif isinstance(message, Odometry):
            store.add_odometry(message)
        elif isinstance(message, BallPose):
            store.add_ball(message)
        else:
            store.add_decision(episode_id, message, 3)


def check_record(record: EpisodeRecord, messages: Messages) -> None:
    steps = messages.end.steps
    assert (record.episode_id, record.phase, record.initial, record.outcome, record.steps) == (
        messages.start.episode_id, messages.start.phase, INITIAL, Outcome.SUCCESS, steps)
    assert (record.start_ns, record.end_ns) == (messages.start.start_ns, messages.end.end_ns)
    assert record.stamps_ns.tolist() == [o.stamp_ns for o in messages.odometry]
    assert record.robot.tolist() == [[o.pose.x, o.pose.y, o.pose.theta] for o in messages.odometry]
    assert record.ball.tolist() == [[b.x, b.y] for b in messages.balls]
    assert list(record.decisions) == messages.decisions[:steps]
    assert record.duration == pytest.approx(steps * 0.04)


@pytest.mark.parametrize("seed", range(5))
def test_a_record_is_built_from_messages_in_any_order(seed: int) -> None:
    messages = episode()
    order = messages.all()
    random.Random(seed).shuffle(order)
    store = EpisodeStore()
    feed(store, order)
    assert store.is_complete(5)
    check_record(store.record(5), messages)
    assert store.memory_revisions(5) == (3,) * 20


def test_a_record_is_complete_with_the_end_all_states_and_all_decisions() -> None:
    messages = episode(steps=4)
    store = EpisodeStore()
    store.start(messages.start)
    for odometry, ball in zip(messages.odometry, messages.balls, strict=True):
        store.add_odometry(odometry)
        store.add_ball(ball)
    with pytest.raises(EpisodeError, match="episode 5 is still running"):
        store.record(5)
    store.end(messages.end)
    with pytest.raises(EpisodeError, match="0 of 4 decisions of the learner"):
        store.record(5)
    for step in messages.decisions[:3]:
        store.add_decision(5, step, 0)
    assert not store.is_complete(5)
    store.add_decision(5, messages.decisions[3], 0)
    assert store.is_complete(5)
    store.add_decision(5, messages.decisions[4], 0)  # the learner's step on the last state
    assert len(store.record(5).decisions) == 4


def test_a_missing_state_leaves_the_record_incomplete() -> None:
    messages = episode(steps=4)
    store = EpisodeStore()
    feed(store, [m for m in messages.all() if m is not messages.balls[2]])
    with pytest.raises(EpisodeError, match="4 of 5 states"):
        store.record(5)


def test_an_episode_the_learner_does_not_drive_needs_no_decisions() -> None:
    store = EpisodeStore()
    train = episode(steps=4, phase="train")
    feed(store, [train.start, *train.odometry, *train.balls, train.end])
    assert store.record(5).decisions == ()
    assert store.labels(5).shape == (0,)
    custom = EpisodeStore(decision_phases=["train"])
    feed(custom, [train.start, *train.odometry, *train.balls, train.end])
    with pytest.raises(EpisodeError, match="decisions"):
        custom.record(5)


def test_states_stamped_after_an_end_go_to_the_next_episode() -> None:
    """The next episode's first state arrives before the END of this one, its others before
    its own START: each episode gets exactly its own."""
    first = episode(episode_id=1, steps=6)
    second = episode(episode_id=2, steps=6, start_ns=first.end.end_ns + 1_000_000_000)
    store = EpisodeStore()
    early = [second.odometry[0], second.balls[0]]
    feed(store, [first.start, *first.odometry, *first.balls, *first.decisions, *early, first.end], 1)
    feed(store, [*second.odometry[1:3], *second.balls[1:3], second.start, *second.odometry[3:],
                 *second.balls[3:], *second.decisions, second.end], 2)
    check_record(store.record(1), first)
    check_record(store.record(2), second)


def test_an_end_without_its_start_makes_the_episode() -> None:
    messages = episode(steps=3)
    store = EpisodeStore()
    feed(store, [m for m in messages.all() if m is not messages.start])
    check_record(store.record(5), messages)


def test_a_start_with_a_known_id_and_a_new_stamp_is_a_new_episode() -> None:
    """A simulator restarted under a running critic counts its episodes from 1 again."""
    old, new = episode(episode_id=1, steps=3, start_ns=50_000_000_000), episode(episode_id=1, steps=5)
    store = EpisodeStore()
    feed(store, old.all(), 1)
    feed(store, [*new.odometry[:2], *new.decisions[:2], *new.all()], 1)
    check_record(store.record(1), new)


def test_a_ball_in_the_robot_frame_is_moved_into_the_odometry_frame() -> None:
    messages = episode(steps=2)
    messages.odometry = [replace(o, pose=Pose2D(1.0, 2.0, math.pi / 2)) for o in messages.odometry]
    messages.balls = [BallPose(b.stamp_ns, "base_link", 1.0, 0.0) for b in messages.balls]
    store = EpisodeStore()
    feed(store, messages.all())
    assert store.record(5).ball == pytest.approx(np.array([[1.0, 3.0]] * 3))


def test_a_ball_in_a_foreign_frame_is_refused() -> None:
    messages = episode(steps=2)
    messages.balls = [replace(b, frame_id="map") for b in messages.balls]
    store = EpisodeStore()
    feed(store, messages.all())
    with pytest.raises(EpisodeError, match="frame 'map'"):
        store.record(5)


def test_the_most_recent_episodes_are_kept() -> None:
    store = EpisodeStore(max_episodes=3)
    for episode_id in range(1, 6):
        messages = episode(episode_id=episode_id, steps=2, start_ns=episode_id * 1_000_000_000)
        feed(store, messages.all(), episode_id)
    assert [info.episode_id for info in store.episodes()] == [3, 4, 5]
    assert [info.episode_id for info in store.episodes(max_count=2)] == [4, 5]
    with pytest.raises(EpisodeError, match="episode 1 is not known to the critic .it keeps episodes 3-5"):
        store.record(1)
    with pytest.raises(EpisodeError, match="has seen no episode yet"):
        EpisodeStore().record(1)


def test_decisions_outside_an_episode_are_ignored() -> None:
    messages = episode(steps=2)
    store = EpisodeStore()
    store.add_decision(0, messages.decisions[0], 0)
    feed(store, messages.all())
    assert store.record(5).decisions == tuple(messages.decisions[:2])


def test_labels_are_the_latest_critique_of_each_step() -> None:
    messages = episode(steps=5)
    store = EpisodeStore()
    feed(store, messages.all())
    assert np.isnan(store.labels(5)).all()
    store.set_labels(5, [1, 2, 3], [0.0, 0.0, 0.0])
    store.set_labels(5, [3, 4], [1.0, 1.0])
    assert store.labels(5).tolist()[1:] == [0.0, 0.0, 1.0, 1.0]
    assert math.isnan(store.labels(5)[0])


def test_a_record_checks_its_shape() -> None:
    record = straight_record(steps=4)
    with pytest.raises(ValueError, match=r"robot has shape \(4, 3\), expected \(5, 3\)"):
        replace(record, robot=record.robot[:4])
    with pytest.raises(ValueError, match=r"stamped in \[start, end\)"):
        replace(record, decisions=decisions_at([record.end_ns]))
    with pytest.raises(ValueError, match="increasing order from start"):
        replace(record, end_ns=record.end_ns + 1)
    assert not record.robot.flags.writeable
    assert record.times.tolist() == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])


def test_missing_decisions_are_waited_for_then_the_record_has_gaps() -> None:
    """Steps the learner did not take (stale inputs) never get a decision: the record waits
    decision_wait s after the END and the last decision, then holds the decisions there are
    (and completed() reports it, with no message coming then)."""
    now = [100.0]
    store = EpisodeStore(decision_wait=2.0, clock=lambda: now[0])
    messages = episode(steps=10)
    feed(store, [m for m in messages.all() if not (isinstance(m, Step) and m.index in (3, 4, 7))])
    with pytest.raises(EpisodeError, match=r"7 of 10 decisions of the learner \(the rest is waited for 2.0"):
        store.record(5)
    now[0] = 101.5
    store.add_decision(5, messages.decisions[4], 3)  # a late one: the wait starts again
    now[0] = 103.0
    assert not store.is_complete(5) and store.completed() == []
    now[0] = 103.6  # no message since: complete all the same, and reported for the archive once
    assert store.completed() == [5] and store.completed() == []
    record = store.record(5)
    assert [step.index for step in record.decisions] == [0, 1, 2, 4, 5, 6, 8, 9]
    assert store.labels(5).shape == (8,)
