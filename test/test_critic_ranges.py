"""Time ranges onto decision steps (lfd_critic/ranges.py): the edge rule and every refusal."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from critic_records import DT_NS, START_NS, straight_record
from lfd_critic.ranges import CritiqueRange, RangeError, steps_in_ranges, undecided_in_ranges

DT = 0.04
RECORD = straight_record(steps=50)  # 2 s, decisions at 0, 0.04, ..., 1.96 s


def test_a_step_at_the_start_is_in_and_one_at_the_end_is_out() -> None:
    steps, labels = steps_in_ranges(RECORD, [CritiqueRange(0.2, 0.4, 0.0)])
    assert steps == [5, 6, 7, 8, 9]  # 0.2 s is step 5's stamp; 0.4 s (step 10) is out
    assert labels == [0.0] * 5


def test_times_are_rounded_to_nanoseconds_before_comparing() -> None:
    start, end = 35 * DT, 41 * DT  # 1.4000000000000001 and 1.6400000000000001 s
    assert start * 1e9 > 35 * DT_NS and end * 1e9 > 41 * DT_NS  # past the stamps in float
    steps, _ = steps_in_ranges(RECORD, [CritiqueRange(start, end, 0.0)])
    assert steps == list(range(35, 41))
    rounded = CritiqueRange(1.4 - 4e-10, 1.64 - 4e-10, 0.0)  # rounds to the stamps
    assert steps_in_ranges(RECORD, [rounded])[0] == list(range(35, 41))
    later = CritiqueRange(1.4 + 1e-9, 1.64 + 1e-9, 0.0)  # a nanosecond later
    assert steps_in_ranges(RECORD, [later])[0] == list(range(36, 42))


def test_the_last_state_has_no_decision() -> None:
    duration = RECORD.duration
    assert duration == pytest.approx(2.0)
    steps, _ = steps_in_ranges(RECORD, [CritiqueRange(duration - DT, duration, 0.0)])
    assert steps == [49]  # the decision at 1.96 s; the state at 2.0 s has none
    with pytest.raises(RangeError, match="covers no step"):
        steps_in_ranges(RECORD, [CritiqueRange(duration - 0.02, duration, 0.0)])
    steps, _ = steps_in_ranges(RECORD, [CritiqueRange(0.0, duration, 1.0)])
    assert steps == list(range(50))


def test_adjacent_ranges_share_no_step() -> None:
    steps, labels = steps_in_ranges(RECORD, [CritiqueRange(0.0, 0.8, 1.0), CritiqueRange(0.8, 1.9, 0.0)])
    assert steps == list(range(48))
    assert labels == [1.0] * 20 + [0.0] * 28


def test_overlapping_ranges_with_the_same_label_are_merged() -> None:
    steps, labels = steps_in_ranges(RECORD, [CritiqueRange(0.4, 1.0, 0.0), CritiqueRange(0.2, 0.6, 0.0)])
    assert steps == list(range(5, 25))
    assert labels == [0.0] * 20


def test_a_graded_label_is_kept() -> None:
    assert steps_in_ranges(RECORD, [CritiqueRange(0.0, 0.1, 0.25)]) == ([0, 1, 2], [0.25] * 3)


def test_steps_are_found_by_stamp_not_by_index() -> None:
    """Uneven stamps (a real-time run): the step at 0.3 s is in [0.3, 0.5), whatever its index."""
    stamps = START_NS + np.array([0, 100, 300, 450, 600, 900]) * 1_000_000
    decisions = tuple(replace(step, stamp_ns=int(stamp), index=10 + k)
                      for k, (step, stamp) in enumerate(zip(RECORD.decisions, stamps[:-1], strict=False)))
    record = replace(straight_record(steps=5), stamps_ns=stamps, end_ns=int(stamps[-1]), decisions=decisions)
    assert steps_in_ranges(record, [CritiqueRange(0.3, 0.5, 0.0)]) == ([12, 13], [0.0, 0.0])


@pytest.mark.parametrize(("ranges", "message"), [
    ([], "no ranges"),
    ([CritiqueRange(math.nan, 1.0, 0.0)], "finite"),
    ([CritiqueRange(0.0, math.inf, 0.0)], "finite"),
    ([CritiqueRange(0.0, 1.0, math.nan)], "finite"),
    ([CritiqueRange(0.0, 1.0, -math.inf)], "finite"),
    ([CritiqueRange(0.0, 1.0, -0.1)], r"in \[0, 1\]"),
    ([CritiqueRange(0.0, 1.0, 1.5)], r"in \[0, 1\]"),
    ([CritiqueRange(1.0, 1.0, 0.0)], "start must be before end"),
    ([CritiqueRange(1.2, 0.8, 0.0)], "start must be before end"),
    ([CritiqueRange(-0.04, 0.8, 0.0)], "outside the episode, which lasts 2 s"),
    ([CritiqueRange(1.0, 2.04, 0.0)], "outside the episode"),
    ([CritiqueRange(0.0, 1.8e299, 0.0)], "outside the episode"),  # issue 13: an OverflowError
    ([CritiqueRange(1.7e308, 1.6e308, 0.0)], "outside the episode"),
    ([CritiqueRange(-1e300, 0.5, 1.0)], "outside the episode"),
    ([CritiqueRange(0.0, 1.0, 0.0), CritiqueRange(0.96, 1.5, 1.0)], "overlap with different labels"),
    ([CritiqueRange(0.5, 0.7, 0.0), CritiqueRange(0.0, 2.0, 0.5)], "overlap with different labels"),
    ([CritiqueRange(0.0, 0.5, 0.0), CritiqueRange(0.01, 0.03, 0.0)], "covers no step"),
])
def test_bad_critiques_are_refused(ranges: list[CritiqueRange], message: str) -> None:
    with pytest.raises(RangeError, match=message):
        steps_in_ranges(RECORD, ranges)


def test_an_episode_the_learner_did_not_drive_has_nothing_to_critique() -> None:
    record = straight_record(with_decisions=False)
    with pytest.raises(RangeError, match="no decisions of the learner"):
        steps_in_ranges(record, [CritiqueRange(0.0, 1.0, 0.0)])


def test_the_stamps_helper_is_what_the_edges_assume() -> None:
    """The record the tests above use: decision k at k * 40 ms, the last state at 2 s."""
    assert [s.stamp_ns - START_NS for s in RECORD.decisions[:3]] == [0, DT_NS, 2 * DT_NS]
    assert RECORD.end_ns - START_NS == 50 * DT_NS


def test_steps_without_a_decision_are_not_labelled_and_are_named() -> None:
    record = replace(RECORD, decisions=tuple(d for d in RECORD.decisions if d.index not in (5, 6, 30)))
    ranges = [CritiqueRange(0.0, 0.4, 0.0), CritiqueRange(1.0, 2.0, 1.0)]
    steps, labels = steps_in_ranges(record, ranges)
    assert steps == [0, 1, 2, 3, 4, 7, 8, 9, *range(25, 30), *range(31, 50)]
    assert labels == [0.0] * 8 + [1.0] * 24
    assert undecided_in_ranges(record, ranges) == pytest.approx([0.2, 0.24, 1.2])
    assert undecided_in_ranges(RECORD, ranges) == []
    assert undecided_in_ranges(record, [CritiqueRange(0.3, 0.9, 0.0)]) == []
