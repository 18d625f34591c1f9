"""The critique log (lfd_critic/critique_log.py): appended lines, read back after reopening,
and a line torn by a crash neither read nor left in the way."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from lfd_critic.critique_log import CritiqueEntry, CritiqueLog, CritiqueLogError, read_log
from lfd_critic.ranges import CritiqueRange


def entry(episode_id: int, revision: int) -> CritiqueEntry:
    return CritiqueEntry(
        time="2026-03-08T12:00:00.000001+00:00", episode_id=episode_id, source="human",
        ranges=(CritiqueRange(0.0, 0.8, 1.0), CritiqueRange(0.8, 1.9, 0.0)),
        steps=tuple(range(48)), labels=(1.0,) * 20 + (0.0,) * 28, memory_revision=revision,
        datapoints_updated=31)


def test_appends_are_lines_read_back_in_order(tmp_path: Path) -> None:
    path = tmp_path / "logs" / "critiques.jsonl"  # the directory does not exist yet
    log = CritiqueLog(path)
    log.append(entry(12, 1))
    log.append(entry(13, 2))
    lines = path.read_text().splitlines()
    assert len(lines) == 2
    assert json.loads(lines[0]) == {
        "time": "2026-03-08T12:00:00.000001+00:00", "episode_id": 12, "source": "human",
        "ranges": [{"start": 0.0, "end": 0.8, "g": 1.0}, {"start": 0.8, "end": 1.9, "g": 0.0}],
        "steps": list(range(48)), "labels": [1.0] * 20 + [0.0] * 28, "memory_revision": 1,
        "datapoints_updated": 31}
    assert read_log(path) == [entry(12, 1), entry(13, 2)]


def test_the_log_survives_reopening(tmp_path: Path) -> None:
    path = tmp_path / "critiques.jsonl"
    CritiqueLog(path).append(entry(1, 1))
    CritiqueLog(path).append(entry(2, 2))  # as a restarted critic would
    assert [e.episode_id for e in read_log(path)] == [1, 2]


def test_a_torn_last_line_is_skipped_and_cut_off_by_the_next_append(tmp_path: Path) -> None:
    path = tmp_path / "critiques.jsonl"
    CritiqueLog(path).append(entry(1, 1))
    with path.open("ab") as file:
        file.write(entry(2, 2).to_json().encode()[:40])  # a crash in the middle of an append
    assert read_log(path) == [entry(1, 1)]
    CritiqueLog(path).append(entry(3, 2))
    assert read_log(path) == [entry(1, 1), entry(3, 2)]
    assert len(path.read_text().splitlines()) == 2


def test_a_line_that_is_not_a_critique_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "critiques.jsonl"
    CritiqueLog(path).append(entry(1, 1))
    with path.open("a") as file:
        file.write('{"episode_id": 2}\n')
    with pytest.raises(CritiqueLogError, match="line 2 is not a critique"):
        read_log(path)


def test_no_log_is_no_critiques(tmp_path: Path) -> None:
    assert read_log(tmp_path / "none.jsonl") == []


def test_an_entry_that_is_not_finite_is_not_written(tmp_path: Path) -> None:
    path = tmp_path / "critiques.jsonl"
    bad = CritiqueEntry("t", 1, "human", (CritiqueRange(0.0, math.nan, 0.0),), (0,), (0.0,), 1, 1)
    with pytest.raises(ValueError, match="not JSON compliant"):
        CritiqueLog(path).append(bad)
    assert not path.exists()
