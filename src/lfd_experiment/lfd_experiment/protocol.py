"""The paper's protocol (sections 5.3, 5.4 and 6, Fig. 2), over any Graph that can run episodes
and apply critiques: the ROS graph in lockstep (ros_graph.py) or the same modules headless
(headless.py). The order of the episodes is the one metrics.py reads the figures from.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from lfd_critic.auto_critic import AutoCritic
from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange
from lfd_sim.world import EpisodeInfo, InitialCondition

from lfd_experiment.metrics import EpisodeSummary


class Graph(Protocol):
    """What the protocol needs of the learner's world."""

    def run_episode(self, phase: str, initial: InitialCondition) -> EpisodeInfo:
        """Run one episode to its outcome; what its END event says (the figures need no more)."""
        ...

    def record(self, info: EpisodeInfo) -> EpisodeRecord:
        """The episode that ran last, as recorded: its states and the learner's decisions, which
        the automated critic assesses. Only critique executions are asked for: assembling a
        record through the graph costs more than running the episode (bench/bench_experiment.py)."""
        ...

    def critique(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> int:
        """Apply a critique of an episode the learner drove; the number of scaling factors
        raised and datapoints advised."""
        ...

    def approve(self, record: EpisodeRecord) -> int:
        """Approve an execution the learner drove into its memory; the datapoints added."""
        ...


@dataclass(frozen=True)
class ProtocolConfig:
    test_every: int = 20  # n of section 5.3: test on I_test after every n critique rounds
    seed: int = 2007  # order of the critique rounds


def summary(info: EpisodeInfo) -> EpisodeSummary:
    assert info.end_ns is not None  # an episode that ended
    return EpisodeSummary(info.episode_id, info.phase, info.initial.set, info.initial.index,
                          int(info.outcome), (info.end_ns - info.start_ns) / 1e9)


class Progress(Protocol):
    def __call__(self, done: int, total: int, what: str) -> None: ...


def planned_episodes(sets: dict[str, list[InitialCondition]], config: ProtocolConfig) -> int:
    """Episodes the protocol runs when no round is critiqued (repeats come on top)."""
    train, critiq, test = (len(sets[name]) for name in ("train", "critiq", "test"))
    checkpoints = 1 + -(-critiq // config.test_every)
    # teacher, initial, rounds, final on I_critiq; teacher and checkpoints on I_test
    return train + 4 * critiq + test + checkpoints * test


def run_protocol(graph: Graph, sets: dict[str, list[InitialCondition]], critic: AutoCritic,
                 config: ProtocolConfig, progress: Progress | None = None,
                 on_episode: Callable[[EpisodeSummary, EpisodeRecord | None], None] | None = None,
                 ) -> list[EpisodeSummary]:
    """Run the protocol; the episodes in the order they ran.

    A KeyboardInterrupt stops it between episodes; every episode that ran has been passed to
    on_episode (the caller's record of the run), with its record for a critique execution.
    """
    episodes: list[EpisodeSummary] = []
    total = planned_episodes(sets, config)

    def ran(info: EpisodeInfo, record: EpisodeRecord | None) -> None:
        episodes.append(summary(info))
        if on_episode is not None:
            on_episode(episodes[-1], record)
        if progress is not None:
            initial = info.initial
            progress(len(episodes), max(total, len(episodes)), f"{info.phase} {initial.set}[{initial.index}]")

    def run_set(phase: str, name: str) -> None:
        for initial in sets[name]:
            ran(graph.run_episode(phase, initial), None)

    def execute(initial: InitialCondition) -> EpisodeRecord:
        """A critique execution, with its record for the automated critic."""
        info = graph.run_episode("critique", initial)
        record = graph.record(info)
        ran(info, record)
        return record

    run_set("train", "train")
    run_set("teacher", "critiq")
    run_set("teacher", "test")
    run_set("test", "critiq")
    order = np.random.default_rng(config.seed).permutation(len(sets["critiq"]))
    for done, i in enumerate(order):
        if done % config.test_every == 0:
            run_set("test", "test")
        initial = sets["critiq"][i]
        record = execute(initial)
        assessment = critic.assess(record)
        repeats = 0
        while not (assessment.satisfied or assessment.give_up) and assessment.ranges \
                and repeats < critic.config.max_repeats:
            graph.critique(record, assessment.ranges)
            advised = any(r.advice is not None for r in assessment.ranges)
            repeats += 1
            record = execute(initial)
            assessment = critic.assess(record, advised)
        if repeats and assessment.satisfied and critic.config.approve:
            graph.approve(record)
        total += repeats
    run_set("test", "test")
    run_set("test", "critiq")
    return episodes
