"""Fig. 6: example executions before and after critique.

A critiqued round (metrics.Round) is the first execution of an I_critiq condition and its
repeats after each critique. The examples are the rounds whose last execution improved most on
the first: a failure turned into an interception first, then the largest reduction in length
among rounds that intercepted throughout. Each is drawn twice (examples/round_<n>_before.png and
..._after.png), each execution coloured by what the automated critic flags in it (the critique
that followed the first execution; for the last, what it would still flag).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from lfd_critic.auto_critic import AutoCritic
from lfd_critic.episode import EpisodeRecord
from lfd_critic.plot import draw_episode
from lfd_critic.ranges import steps_in_ranges

from lfd_experiment.metrics import EpisodeSummary, Round, rounds_of


def improvement(round_: Round) -> tuple[bool, float]:
    """(a failure turned into an interception, seconds saved by a round that intercepted
    throughout): what the examples are chosen by."""
    first, last = round_.executions[0], round_.executions[-1]
    saved = first.duration - last.duration if first.success and last.success else -math.inf
    return last.success and not first.success, saved


def best_rounds(episodes: Sequence[EpisodeSummary], count: int) -> list[tuple[int, Round]]:
    """Up to count critiqued rounds (numbered from 1 in the order they ran) that improved, the
    most improved first."""
    improved = [(n, r) for n, r in enumerate(rounds_of(episodes), 1)
                if r.critiqued and improvement(r) > (False, 0.0)]  # turned, or shorter
    return sorted(improved, key=lambda item: improvement(item[1]), reverse=True)[:count]


def critic_labels(record: EpisodeRecord, critic: AutoCritic) -> np.ndarray:
    """One label per decision: the automated critic's (0 bad), NaN where it flags nothing."""
    labels = np.full(len(record.decisions), math.nan)
    ranges = critic.assess(record).ranges
    if ranges:
        position = {step.index: i for i, step in enumerate(record.decisions)}
        for step, g in zip(*steps_in_ranges(record, ranges), strict=True):
            labels[position[step]] = g
    return labels


def draw_examples(episodes: Sequence[EpisodeSummary], records: Mapping[int, EpisodeRecord],
                  critic: AutoCritic, directory: Path, count: int = 3) -> list[Path]:
    """Draws the best count rounds of a run (its episodes, and the records of its critique
    executions by episode id) into directory; returns the PNGs."""
    drawn = []
    world = critic.world
    for number, round_ in best_rounds(episodes, count):
        directory.mkdir(parents=True, exist_ok=True)
        for when, execution in (("before", round_.executions[0]), ("after", round_.executions[-1])):
            record = records[execution.episode_id]
            path = directory / f"round_{number}_{when}.png"
            draw_episode(record, critic_labels(record, critic), world.bounds, world.success_distance, path)
            drawn.append(path)
    return drawn
