"""The critique log: every critique the learner accepted, on disk, in the order applied.

JSON Lines (UTF-8), one critique per line, keys:
    time                wall-clock time it was applied, ISO 8601 with the UTC offset
    episode_id          the critiqued episode
    source              who critiqued ("human", "auto", ...)
    ranges              [{"start": s, "end": s, "g": label}, ...] as requested, with
                        "operator": "lead_more:2" on a range that carried one
    steps, labels       the decision steps the ranges covered and the label of each
    memory_revision     the learner's memory revision after the update
    datapoints_updated  (datapoint, group) pairs whose scaling factor m was raised

Append-only: each append writes one whole line, then flushes and fsyncs the file (and, when it
creates it, its directory), so an acknowledged critique is on disk. A line cut off by a crash
during an append (no newline at the end of the file) was never acknowledged: the reader skips
it, and the next append cuts it off before writing.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from lfd_learner.operators import Advice

from lfd_critic.errors import LfdCriticError
from lfd_critic.ranges import CritiqueRange


class CritiqueLogError(LfdCriticError, ValueError):
    """A log line that is not a critique; says which file and line."""


@dataclass(frozen=True)
class CritiqueEntry:
    time: str
    episode_id: int
    source: str
    ranges: tuple[CritiqueRange, ...]
    steps: tuple[int, ...]
    labels: tuple[float, ...]
    memory_revision: int
    datapoints_updated: int

    def to_json(self) -> str:
        document = {
            "time": self.time,
            "episode_id": self.episode_id,
            "source": self.source,
            "ranges": [{"start": r.start, "end": r.end, "g": r.g,
                        **({} if r.advice is None else {"operator": str(r.advice)})} for r in self.ranges],
            "steps": list(self.steps),
            "labels": list(self.labels),
            "memory_revision": self.memory_revision,
            "datapoints_updated": self.datapoints_updated,
        }
        return json.dumps(document, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_json(cls, line: str) -> CritiqueEntry:
        """Raises ValueError, KeyError or TypeError for a line that is not a critique."""
        document = json.loads(line)
        entry = cls(
            time=str(document["time"]),
            episode_id=int(document["episode_id"]),
            source=str(document["source"]),
            ranges=tuple(CritiqueRange(float(r["start"]), float(r["end"]), float(r["g"]),
                                       Advice.parse(r["operator"]) if "operator" in r else None)
                         for r in document["ranges"]),
            steps=tuple(int(step) for step in document["steps"]),
            labels=tuple(float(g) for g in document["labels"]),
            memory_revision=int(document["memory_revision"]),
            datapoints_updated=int(document["datapoints_updated"]),
        )
        if len(entry.steps) != len(entry.labels):
            raise ValueError(f"{len(entry.steps)} steps but {len(entry.labels)} labels")
        return entry


class CritiqueLog:
    """Appends critiques to one log file."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def append(self, entry: CritiqueEntry) -> None:
        """Write the entry as one line, on disk before this returns.

        Raises:
            OSError: the file could not be written.
        """
        line = (entry.to_json() + "\n").encode()
        created = not self.path.exists()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a+b") as file:
            size = file.seek(0, os.SEEK_END)
            if size:
                file.seek(size - 1)
                if file.read(1) != b"\n":  # a torn line from a crashed append
                    file.seek(0)
                    kept = file.read().rfind(b"\n") + 1
                    file.truncate(kept)
            file.write(line)
            file.flush()
            os.fsync(file.fileno())
        if created:
            directory = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(directory)
            finally:
                os.close(directory)


def read_log(path: Path) -> list[CritiqueEntry]:
    """Every critique in the log, in order; [] if there is no log yet.

    Raises:
        CritiqueLogError: a complete line is not a critique.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    lines = text.split("\n")
    entries = []
    for number, line in enumerate(lines[:-1], start=1):  # the last piece: "" or a torn line
        try:
            entries.append(CritiqueEntry.from_json(line))
        except (ValueError, KeyError, TypeError) as error:
            raise CritiqueLogError(f"{path}: line {number} is not a critique: {error}") from None
    return entries
