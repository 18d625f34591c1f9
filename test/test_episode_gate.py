"""Episode following without DDS: lfd_learner/episode_gate.py, which ControllerNode adapts."""

from __future__ import annotations

from lfd_learner.episode_gate import EpisodeGate, Role
from lfd_learner.geometry import Pose2D
from lfd_learner.inputs import Inputs

DT = 40_000_000
TIMEOUT = 2 * DT


def at(stamp_ns: int) -> Inputs:
    return Inputs(stamp_ns, Pose2D(0.0, 0.0, 0.0), 1.0, 0.0, stamp_ns)


def gate(**options: object) -> EpisodeGate:
    return EpisodeGate(["critique", "test"], ["train"], TIMEOUT, **options)  # type: ignore[arg-type]


def test_roles_by_phase() -> None:
    g = gate()
    assert [g.role_of(p) for p in ("test", "train", "teacher")] == [Role.DRIVE, Role.RECORD, Role.IDLE]


def test_inputs_in_the_episode_are_acted_on_from_its_start_to_its_end() -> None:
    g = gate()
    episode, pending = g.on_start(1, "test", 1000 * DT)
    assert pending == [] and g.active_role() is Role.DRIVE
    assert g.admit(at(1000 * DT)) == (Role.DRIVE, episode) and episode.begun
    assert g.admit(at(1001 * DT)) == (Role.DRIVE, episode)
    assert g.on_end(1, 1010 * DT, 1, 10) is episode and g.active_role() is None
    assert g.admit(at(1010 * DT)) == (Role.DRIVE, episode)  # its last state
    assert g.admit(at(1011 * DT)) == (Role.IDLE, None)  # a later episode's: waits


def test_inputs_before_their_start_wait_for_it_and_older_ones_are_dropped() -> None:
    g = gate()
    g.on_start(1, "train", 0)
    g.on_end(1, 50 * DT, 1, 50)
    for k in (60, 100, 101):  # the next episode's inputs come before its START
        assert g.admit(at(k * DT)) == (Role.IDLE, None)
    episode, pending = g.on_start(2, "critique", 100 * DT)
    assert [i.stamp_ns for i in pending] == [100 * DT, 101 * DT]
    assert [g.admit(i) for i in pending] == [(Role.DRIVE, episode)] * 2
    assert g.on_end(1, 50 * DT, 1, 50) is None  # not the current episode


def test_a_node_joining_a_running_episode_waits_for_the_next() -> None:
    """Before its first step, inputs stamped more than input_timeout after the start belong to
    a later episode: the history's START of one under way does not make the node act in it."""
    g = gate()
    g.on_start(7, "test", 0)
    assert g.admit(at(3 * DT)) == (Role.IDLE, None)
    assert not g.episode.begun
    _, pending = g.on_start(8, "test", 2 * DT)  # stamps from its start are admitted
    assert [i.stamp_ns for i in pending] == [3 * DT]


def test_an_idle_phase_takes_its_inputs_without_acting() -> None:
    g = gate()
    episode, _ = g.on_start(1, "teacher", 0)
    assert g.admit(at(0)) == (Role.IDLE, episode) and episode.begun
    assert g.active_role() is None


def test_demonstrating_records_in_any_phase() -> None:
    g = gate()
    episode, _ = g.on_start(1, "teacher", 0)
    assert g.admit(at(0), demonstrating=True) == (Role.RECORD, episode)
    assert g.active_role(demonstrating=True) is Role.RECORD


def test_not_following_episodes_it_always_acts() -> None:
    g = gate(follow=False)
    assert g.admit(at(5)) == (Role.DRIVE, None)
    assert g.admit(at(5), demonstrating=True) == (Role.RECORD, None)
    assert g.active_role() is Role.DRIVE


def test_waiting_inputs_are_bounded() -> None:
    g = gate(pending=3)
    for k in range(10):
        g.admit(at(k * DT))
    _, pending = g.on_start(1, "test", 0)
    assert [i.stamp_ns for i in pending] == [7 * DT, 8 * DT, 9 * DT]
