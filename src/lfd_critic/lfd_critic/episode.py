"""Episodes as the critic saw them: what the teacher watches and flags (paper sections 4.2, 6.2).

An EpisodeRecord is one finished execution: its K + 1 states (the robot's pose from odometry and
the ball's position, each stamped), the outcome, and, when the learner drove, its K decisions
(the Decision trace: which datapoints it used at each step, what credit assignment needs).
State k is stamped start + k dt in lockstep; the last state, at end_ns, has no decision: the
episode ended on it.

EpisodeStore builds records from the topics' messages in whatever order they arrive:
    events     START opens an episode, END closes it (END alone, from a late start, also does)
    states     odometry and ball poses with the same stamp make a state (the simulator stamps
               both from one clock; the ball is moved into the odometry frame, as the
               controllers do, lfd_learner/inputs.py) and belong to the episode whose
               [start, end] holds their stamp; those that arrive before their episode's START,
               or after an END that was earlier than them, wait in a bounded pool
    decisions  belong to their episode id, and count when stamped in [start, end)
A record is complete when the END has arrived, all K + 1 states are in and, for an episode in
one of decision_phases (those the learner drives), all K decisions, or when decision_wait s (of
the store's clock, monotonic) have passed since the END and the episode's last decision with
some still missing: steps the learner did not take (stale inputs on a loaded machine) or whose
decisions were lost have none, and waiting for them would never end. Such a record holds the
decisions there are, and the states without one are its gaps. The store keeps the most
recent max_episodes episodes, and per episode the latest critique label g of each decision
step (NaN: never critiqued).

A START with a known id but another start stamp (a restarted simulator counts from 1 again)
replaces that episode.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from lfd_learner.controller import Step
from lfd_learner.geometry import Pose2D
from lfd_learner.inputs import BallPose, FrameError, Odometry, pair
from lfd_sim.world import EpisodeInfo, InitialCondition, Outcome

from lfd_critic.errors import LfdCriticError

DECISION_PHASES = ("critique", "test")
_PENDING = 4096  # states (per input) and decisions kept while their episode is not known yet


class EpisodeError(LfdCriticError, LookupError):
    """An episode that is not known, still running, or not completely received."""


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode. Arrays are read-only.

    stamps_ns (K+1,) int64, robot (K+1, 3) x, y, theta from odometry, ball (K+1, 2) x, y in the
    odometry frame; decisions: the learner's steps 0..K-1 (stamped before end_ns), empty if the
    learner did not drive.
    """

    episode_id: int
    phase: str
    initial: InitialCondition
    outcome: Outcome
    start_ns: int
    end_ns: int
    steps: int  # control steps executed: the END event's steps
    stamps_ns: np.ndarray
    robot: np.ndarray
    ball: np.ndarray
    decisions: tuple[Step, ...]

    def __post_init__(self) -> None:
        states = self.steps + 1
        for name, dtype, shape in (("stamps_ns", np.int64, (states,)), ("robot", np.float64, (states, 3)),
                                   ("ball", np.float64, (states, 2))):
            array = np.array(getattr(self, name), dtype=dtype)
            if array.shape != shape:
                raise ValueError(f"episode {self.episode_id}: {name} has shape {array.shape}, "
                                 f"expected {shape} for {self.steps} steps")
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        stamps = self.stamps_ns
        if stamps[0] != self.start_ns or stamps[-1] != self.end_ns or (np.diff(stamps) <= 0).any():
            raise ValueError(f"episode {self.episode_id}: states must be stamped in increasing order "
                             f"from start ({self.start_ns} ns) to end ({self.end_ns} ns)")
        decided = [step.stamp_ns for step in self.decisions]
        if decided != sorted(set(decided)) or any(not self.start_ns <= s < self.end_ns for s in decided):
            raise ValueError(f"episode {self.episode_id}: decisions must be in stamp order, "
                             "stamped in [start, end)")
        object.__setattr__(self, "outcome", Outcome(self.outcome))
        object.__setattr__(self, "decisions", tuple(self.decisions))

    @property
    def duration(self) -> float:
        """Seconds from the first state to the last."""
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def times(self) -> np.ndarray:
        """Each state's time in s from the episode's start (the times critique ranges use)."""
        return (self.stamps_ns - self.start_ns) / 1e9


@dataclass
class _Episode:
    info: EpisodeInfo
    odometry: dict[int, Odometry] = field(default_factory=dict)
    balls: dict[int, BallPose] = field(default_factory=dict)
    decisions: dict[int, tuple[Step, int]] = field(default_factory=dict)  # by stamp: step, memory revision
    labels: dict[int, float] = field(default_factory=dict)  # by step index
    completed: bool = False  # reported by EpisodeStore.completed() (or restored complete)
    heard_s: float = 0.0  # the store's clock at its END or its last decision, the later

    def holds(self, stamp_ns: int) -> bool:
        end = self.info.end_ns
        return self.info.start_ns <= stamp_ns and (end is None or stamp_ns <= end)

    def add_input(self, item: Odometry | BallPose) -> None:
        if isinstance(item, Odometry):
            self.odometry[item.stamp_ns] = item
        else:
            self.balls[item.stamp_ns] = item

    def state_stamps(self) -> list[int]:
        """Stamps with both odometry and a ball pose: the states."""
        return sorted(self.odometry.keys() & self.balls.keys())

    def decision_steps(self) -> list[tuple[Step, int]]:
        end = self.info.end_ns
        return [self.decisions[s] for s in sorted(self.decisions) if end is None or s < end]

    def missing(self, decision_phases: Sequence[str], wait_left_s: float) -> str | None:
        """Why the record is not complete, or None when it is; missing decisions are waited for
        wait_left_s s more (module docstring)."""
        info = self.info
        if info.end_ns is None:
            return f"episode {info.episode_id} is still running"
        expected, states = info.steps + 1, len(self.state_stamps())
        if not states:
            return (f"episode {info.episode_id} ended, but the critic received none of its {expected} "
                    "states (it started, or restarted, after the episode ran)")
        if states != expected:
            return f"episode {info.episode_id} is not completely received: {states} of {expected} states"
        decisions = len(self.decision_steps())
        if info.phase in decision_phases and decisions < info.steps and wait_left_s > 0.0:
            return (f"episode {info.episode_id} is not completely received: {decisions} of "
                    f"{info.steps} decisions of the learner (the rest is waited for "
                    f"{wait_left_s:.1f} s more)")
        return None

    def waits_for_decisions(self, decision_phases: Sequence[str]) -> bool:
        """Complete but for decisions that are still waited for."""
        return self.missing(decision_phases, 0.0) is None


class EpisodeStore:
    """Records of the most recent episodes, built from the topics' messages (module docstring)."""

    def __init__(self, max_episodes: int = 500, decision_phases: Sequence[str] = DECISION_PHASES,
                 decision_wait: float = 2.0, clock: Callable[[], float] = time.monotonic) -> None:
        if max_episodes < 1:
            raise ValueError(f"max_episodes must be >= 1, got {max_episodes}")
        self.max_episodes = max_episodes
        self.decision_phases = tuple(decision_phases)
        self.decision_wait = decision_wait
        self._clock = clock
        self._episodes: OrderedDict[int, _Episode] = OrderedDict()  # oldest first
        self._pending_inputs: dict[tuple[bool, int], Odometry | BallPose] = {}  # (is odometry, stamp)
        self._pending_decisions: list[tuple[int, Step, int]] = []
        self._touched: set[int] = set()  # episodes changed since completed() was last asked

    # Events -------------------------------------------------------------------------------

    def start(self, info: EpisodeInfo) -> None:
        """An episode's START event; one that comes after its END changes nothing."""
        known = self._episodes.get(info.episode_id)
        if known is not None and known.info.start_ns == info.start_ns:
            return
        self._episodes.pop(info.episode_id, None)
        episode = _Episode(info)
        self._episodes[info.episode_id] = episode
        while len(self._episodes) > self.max_episodes:
            self._episodes.popitem(last=False)
        pending, self._pending_inputs = self._pending_inputs, {}
        for item in pending.values():  # the rest, stamped before this start, is in no episode
            if episode.holds(item.stamp_ns):
                episode.add_input(item)
        self._touched.add(info.episode_id)
        decisions, self._pending_decisions = self._pending_decisions, []
        for episode_id, step, revision in decisions:
            self.add_decision(episode_id, step, revision)

    def end(self, info: EpisodeInfo) -> None:
        """An episode's END event (end_ns set). States stamped after the end go back to the pool:
        they belong to a later episode whose START has not arrived yet."""
        if info.end_ns is None:
            raise ValueError(f"END of episode {info.episode_id} without an end stamp")
        self.start(EpisodeInfo(info.episode_id, info.phase, info.initial, info.start_ns))
        episode = self._episodes[info.episode_id]
        episode.info = info
        episode.heard_s = self._clock()
        for items in (episode.odometry, episode.balls):
            for stamp in [s for s in items if s > info.end_ns]:
                self._pend(items.pop(stamp))
        self._touched.add(info.episode_id)

    def restore(self, record: EpisodeRecord, frame_id: str, memory_revisions: Sequence[int],
                labels: np.ndarray) -> None:
        """An episode the critic had before it restarted (episode_archive.py), complete, with
        its labels; the newest of those kept if more than max_episodes are restored."""
        info = EpisodeInfo(record.episode_id, record.phase, record.initial, record.start_ns,
                           record.end_ns, record.outcome, record.steps)
        self.start(EpisodeInfo(info.episode_id, info.phase, info.initial, info.start_ns))
        episode = self._episodes[info.episode_id]
        episode.info = info
        for stamp, (x, y, theta), (ball_x, ball_y) in zip(record.stamps_ns.tolist(), record.robot.tolist(),
                                                          record.ball.tolist(), strict=True):
            episode.odometry[stamp] = Odometry(stamp, frame_id, "", Pose2D(x, y, theta))
            episode.balls[stamp] = BallPose(stamp, frame_id, ball_x, ball_y)
        episode.decisions = {step.stamp_ns: (step, revision)
                             for step, revision in zip(record.decisions, memory_revisions, strict=True)}
        episode.labels = {step.index: float(g) for step, g in zip(record.decisions, labels, strict=True)
                          if not math.isnan(g)}
        episode.completed = True

    def completed(self) -> list[int]:
        """The episodes that became complete since this was last asked (each reported once)."""
        done, waiting = [], set()
        for episode_id in self._touched:
            episode = self._episodes.get(episode_id)
            if episode is None or episode.completed:
                continue
            if self._missing(episode) is None:
                episode.completed = True
                done.append(episode_id)
            elif episode.waits_for_decisions(self.decision_phases):
                waiting.add(episode_id)  # complete once decision_wait has passed, message or not
        self._touched = waiting
        return done

    # Messages -----------------------------------------------------------------------------

    def add_odometry(self, odometry: Odometry) -> None:
        self._add_input(odometry)

    def add_ball(self, ball: BallPose) -> None:
        self._add_input(ball)

    def _add_input(self, item: Odometry | BallPose) -> None:
        for episode in reversed(self._episodes.values()):
            if episode.holds(item.stamp_ns):
                episode.add_input(item)
                if episode.info.end_ns is not None:
                    self._touched.add(episode.info.episode_id)
                return
        self._pend(item)

    def _pend(self, item: Odometry | BallPose) -> None:
        self._pending_inputs[(isinstance(item, Odometry), item.stamp_ns)] = item
        while len(self._pending_inputs) > 2 * _PENDING:
            del self._pending_inputs[next(iter(self._pending_inputs))]

    def add_decision(self, episode_id: int, step: Step, memory_revision: int) -> None:
        """A Decision of the learner; episode id 0 (outside any episode) is ignored."""
        if episode_id == 0:
            return
        episode = self._episodes.get(episode_id)
        if episode is not None and step.stamp_ns >= episode.info.start_ns:
            episode.decisions[step.stamp_ns] = (step, memory_revision)
            episode.heard_s = self._clock()
            if episode.info.end_ns is not None:
                self._touched.add(episode_id)
            return
        self._pending_decisions.append((episode_id, step, memory_revision))
        del self._pending_decisions[:-_PENDING]

    # Queries ------------------------------------------------------------------------------

    def episodes(self, max_count: int = 0) -> list[EpisodeInfo]:
        """The episodes kept, newest last; the last max_count of them (0: all)."""
        infos = [episode.info for episode in self._episodes.values()]
        return infos[-max_count:] if max_count > 0 else infos

    def info(self, episode_id: int) -> EpisodeInfo:
        return self._episode(episode_id).info

    def is_complete(self, episode_id: int) -> bool:
        episode = self._episodes.get(episode_id)
        return episode is not None and self._missing(episode) is None

    def record(self, episode_id: int) -> EpisodeRecord:
        """The complete record of an episode.

        Raises:
            EpisodeError: unknown, still running, not completely received (says what is
                missing), or its ball poses are in a frame the odometry does not give.
        """
        episode = self._episode(episode_id)
        missing = self._missing(episode)
        if missing is not None:
            raise EpisodeError(missing)
        info = episode.info
        assert info.end_ns is not None  # complete: its END arrived
        stamps = episode.state_stamps()
        try:
            states = [pair(episode.odometry[s], episode.balls[s]) for s in stamps]
        except FrameError as error:
            raise EpisodeError(f"episode {episode_id}: {error}") from None
        return EpisodeRecord(
            episode_id=info.episode_id, phase=info.phase, initial=info.initial, outcome=info.outcome,
            start_ns=info.start_ns, end_ns=info.end_ns, steps=info.steps,
            stamps_ns=np.array(stamps, dtype=np.int64),
            robot=np.array([(s.robot.x, s.robot.y, s.robot.theta) for s in states]).reshape(-1, 3),
            ball=np.array([(s.ball_x, s.ball_y) for s in states]).reshape(-1, 2),
            decisions=tuple(step for step, _ in episode.decision_steps()),
        )

    def _missing(self, episode: _Episode) -> str | None:
        if episode.completed:
            return None  # reported complete (or restored): an END of the history changes nothing
        return episode.missing(self.decision_phases, episode.heard_s + self.decision_wait - self._clock())

    def frame_id(self, episode_id: int) -> str:
        """The frame of an episode's odometry (of its first state): that of its record's poses.

        Raises:
            EpisodeError: unknown, or no odometry of it received yet.
        """
        odometry = self._episode(episode_id).odometry
        if not odometry:
            raise EpisodeError(f"episode {episode_id}: no odometry received yet")
        return odometry[min(odometry)].frame_id

    def memory_revisions(self, episode_id: int) -> tuple[int, ...]:
        """The memory revision each of the record's decisions was taken with."""
        return tuple(revision for _, revision in self._episode(episode_id).decision_steps())

    def labels(self, episode_id: int) -> np.ndarray:
        """The latest critique label g of each of the record's decisions; NaN where never critiqued."""
        episode = self._episode(episode_id)
        return np.array([episode.labels.get(step.index, math.nan) for step, _ in episode.decision_steps()],
                        dtype=np.float64)

    def set_labels(self, episode_id: int, steps: Sequence[int], labels: Sequence[float]) -> None:
        """Labels of an accepted critique, by step index (later critiques overwrite earlier ones)."""
        self._episode(episode_id).labels.update(zip(steps, (float(g) for g in labels), strict=True))

    def _episode(self, episode_id: int) -> _Episode:
        episode = self._episodes.get(episode_id)
        if episode is None:
            known = list(self._episodes)
            span = f"it keeps episodes {known[0]}-{known[-1]}" if known else "it has seen no episode yet"
            raise EpisodeError(f"episode {episode_id} is not known to the critic ({span})")
        return episode
