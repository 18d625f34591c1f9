"""Critique by time ranges: the teacher flags chunks of an execution good or bad (paper section
4.2), as time ranges read off a drawing of the episode, and they are mapped onto the learner's
decision steps, whose labels g the memory update (Eq. 3) takes.

The edge rule. A range [start, end) is half-open, in seconds from the episode's start. Times
are turned into integer nanoseconds by rounding, and compared as integers with the steps'
stamps relative to the start: the step stamped t (the decision taken on the state at t) belongs
to the range if start_ns <= t < end_ns. So a step exactly at a range's start is in it, a step
exactly at its end is not, and adjacent ranges such as [0, 0.8) and [0.8, 1.9) share no step.
The episode's last state (t = duration) has no decision: a range ending at the duration covers
the last step, the one at duration - dt.

A critique is refused (RangeError, nothing mapped) for: an empty list; a time or label that
is NaN or infinite; a label outside [0, 1]; start >= end; a range outside [0, duration];
overlapping ranges with different labels (with the same label they may overlap); a range that
covers no step (this includes every range of an episode the learner did not drive).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from lfd_learner.operators import Advice

from lfd_critic.episode import EpisodeRecord
from lfd_critic.errors import LfdCriticError


class RangeError(LfdCriticError, ValueError):
    """A critique that cannot be applied; the message says why."""


@dataclass(frozen=True)
class CritiqueRange:
    """A chunk [start, end) of an execution (s from the episode's start) with its label g:
    0 bad, 1 good (the paper's binary critique), values in between grade it."""

    start: float
    end: float
    g: float
    advice: Advice | None = None  # an advice operator on a bad range (lfd_learner/operators.py)

    def __str__(self) -> str:
        text = f"[{self.start:g}, {self.end:g}) g={self.g:g}"
        return text if self.advice is None else f"{text} {self.advice}"


def seconds_to_ns(seconds: float) -> int:
    return round(seconds * 1e9)


def check_ranges(ranges: Sequence[CritiqueRange], duration_ns: int) -> None:
    """Raises RangeError unless the ranges are a valid critique of an episode this long."""
    if not ranges:
        raise RangeError("no ranges to critique")
    for r in ranges:
        if not all(math.isfinite(value) for value in (r.start, r.end, r.g)):
            raise RangeError(f"range {r}: times and label must be finite numbers")
        if not 0.0 <= r.g <= 1.0:
            raise RangeError(f"range {r}: label g must be in [0, 1] (0 bad, 1 good)")
        # Bounded by the episode before they are turned into nanoseconds: a time of 1.8e299 s
        # or more does not fit a float once in ns (OverflowError).
        if not all(-1.0 <= t <= duration_ns / 1e9 + 1.0 for t in (r.start, r.end)):
            raise RangeError(f"range {r} is outside the episode, which lasts {duration_ns / 1e9:g} s")
        if r.advice is not None and r.g == 1.0:
            raise RangeError(f"range {r}: an operator corrects a bad range, not a good one")
        if seconds_to_ns(r.start) >= seconds_to_ns(r.end):
            raise RangeError(f"range {r}: start must be before end")
        if seconds_to_ns(r.start) < 0 or seconds_to_ns(r.end) > duration_ns:
            raise RangeError(f"range {r} is outside the episode, which lasts {duration_ns / 1e9:g} s")
    for i, a in enumerate(ranges):
        for b in ranges[i + 1:]:
            overlap = (seconds_to_ns(a.start) < seconds_to_ns(b.end)
                       and seconds_to_ns(b.start) < seconds_to_ns(a.end))
            if overlap and (a.g != b.g or a.advice != b.advice):
                raise RangeError(f"ranges {a} and {b} overlap with different labels or operators")


def undecided_in_ranges(record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> list[float]:
    """The times (s from the episode's start) of the states in the ranges that have no decision of
    the learner, which steps_in_ranges therefore cannot label: the gaps of a record completed
    without some of its decisions (episode.py). The last state, which no decision answers, is in
    none."""
    decided = {step.stamp_ns for step in record.decisions}
    relative = [int(s) - record.start_ns for s in record.stamps_ns[:-1] if int(s) not in decided]
    return [t / 1e9 for t in relative
            if any(seconds_to_ns(r.start) <= t < seconds_to_ns(r.end) for r in ranges)]


def steps_in_ranges(record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> tuple[list[int], list[float]]:
    """The decision steps the ranges cover (by step index, in order) and the label of each.

    Raises:
        RangeError: the critique is invalid (module docstring).
    """
    steps, labels, _ = critiqued_steps(record, ranges)
    return steps, labels


def critiqued_steps(record: EpisodeRecord, ranges: Sequence[CritiqueRange],
                    ) -> tuple[list[int], list[float], list[Advice | None]]:
    """steps_in_ranges, with the operator of each step (None: none).

    Raises:
        RangeError: the critique is invalid (module docstring).
    """
    check_ranges(ranges, record.end_ns - record.start_ns)
    relative = [(step.stamp_ns - record.start_ns, step.index) for step in record.decisions]
    labels: dict[int, tuple[float, Advice | None]] = {}
    for r in ranges:
        start, end = seconds_to_ns(r.start), seconds_to_ns(r.end)
        covered = [index for t, index in relative if start <= t < end]
        if not covered:
            if not relative:
                raise RangeError(f"episode {record.episode_id} ({record.phase}) has no decisions of "
                                    "the learner: there is nothing to critique")
            times = ", ".join(f"{t / 1e9:g}" for t, _ in relative[:3])
            raise RangeError(f"range {r} covers no step of the learner (its steps are at {times}, ... s)")
        labels.update(dict.fromkeys(covered, (float(r.g), r.advice)))
    steps = sorted(labels)
    return steps, [labels[i][0] for i in steps], [labels[i][1] for i in steps]
