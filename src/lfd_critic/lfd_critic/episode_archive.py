"""The critic's episodes on disk: what a restarted critic reads back, so that it still serves and
takes critiques of the episodes it held (the learner, where it kept running, still holds their
traces; a crash of the critic alone no longer loses them).

A directory with one file per complete episode, `<sequence>.npz` (numbered in the order the
episodes completed), numpy's .npz layout with these members:

    header       0-d unicode array: JSON {"format": "lfd-episode", "version": 1, "episode_id",
                 "phase", "initial" (the InitialCondition's fields), "outcome", "start_ns",
                 "end_ns", "steps", "frame_id" (of the odometry)}
    stamps_ns    int64 (K+1,)    robot float64 (K+1, 3)    ball float64 (K+1, 2)
    decision_stamps_ns, decision_index   int64 (D,)
    observations float64 (D, 6)  commands float64 (D, 2) v, omega
    datapoints   int64 (D, G)    distances float64 (D, G)   (G lookup groups)
    revisions    int64 (D,)      memory revision of each decision
    labels       float64 (D,)    latest critique label, NaN where never critiqued

A file is written when its episode is complete and again after each critique of it,
atomically but not durably: an fsync per episode would cost the critic more than recording the
episode did, and a crash of the process keeps what it wrote (a power cut may lose the last
ones). The most recent `keep` files are kept.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from lfd_learner.atomic_file import remove_orphans, write_atomically
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_sim.world import InitialCondition

from lfd_critic.episode import EpisodeRecord
from lfd_critic.errors import LfdCriticError

FORMAT = "lfd-episode"
VERSION = 1
_NAME = re.compile(r"(\d{8})\.npz")
_TEMPORARY = re.compile(r"\.(\d{8}\.npz)\.[0-9a-f]{8}")  # atomic_file's, of a file of ours


class EpisodeFileError(LfdCriticError, ValueError):
    """A file of the archive that cannot be read back; says which and why."""


@dataclass(frozen=True)
class ArchivedEpisode:
    record: EpisodeRecord
    frame_id: str
    memory_revisions: tuple[int, ...]
    labels: np.ndarray  # one per decision, NaN where never critiqued

    @property
    def key(self) -> tuple[int, int]:
        """What tells one episode from another: its id and start (a restarted simulator counts
        ids from 1 again)."""
        return self.record.episode_id, self.record.start_ns


def episode_bytes(episode: ArchivedEpisode) -> bytes:
    record = episode.record
    header = {"format": FORMAT, "version": VERSION, "episode_id": record.episode_id,
              "phase": record.phase, "initial": asdict(record.initial),
              "outcome": int(record.outcome), "start_ns": record.start_ns, "end_ns": record.end_ns,
              "steps": record.steps, "frame_id": episode.frame_id}
    decisions = record.decisions
    groups = len(decisions[0].datapoints) if decisions else 0
    members = {
        "header": np.array(json.dumps(header, sort_keys=True)),
        "stamps_ns": record.stamps_ns, "robot": record.robot, "ball": record.ball,
        "decision_stamps_ns": np.array([s.stamp_ns for s in decisions], dtype=np.int64),
        "decision_index": np.array([s.index for s in decisions], dtype=np.int64),
        "observations": np.array([s.observation for s in decisions], dtype=np.float64).reshape(-1, 6),
        "commands": np.array([(s.command.v, s.command.omega) for s in decisions],
                             dtype=np.float64).reshape(-1, 2),
        "datapoints": np.array([s.datapoints for s in decisions],
                               dtype=np.int64).reshape(len(decisions), groups),
        "distances": np.array([s.distances for s in decisions],
                              dtype=np.float64).reshape(len(decisions), groups),
        "revisions": np.array(episode.memory_revisions, dtype=np.int64),
        "labels": np.asarray(episode.labels, dtype=np.float64),
    }
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **members)
    return buffer.getvalue()


def load_episode(path: Path) -> ArchivedEpisode:
    """Raises:
        EpisodeFileError: the file is not a readable episode of this format.
    """
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        header = json.loads(str(arrays["header"][()]))
        if header.get("format") != FORMAT or header.get("version") != VERSION:
            raise ValueError(f"not an {FORMAT} file of version {VERSION}")
        decisions = tuple(
            Step(stamp_ns=int(stamp), index=int(index), observation=observation,
                 command=Command(float(v), float(omega)),
                 datapoints=tuple(int(j) for j in datapoints),
                 distances=tuple(float(d) for d in distances))
            for stamp, index, observation, (v, omega), datapoints, distances in zip(
                arrays["decision_stamps_ns"], arrays["decision_index"], arrays["observations"],
                arrays["commands"], arrays["datapoints"], arrays["distances"], strict=True))
        record = EpisodeRecord(
            episode_id=header["episode_id"], phase=header["phase"],
            initial=InitialCondition(**header["initial"]), outcome=header["outcome"],
            start_ns=header["start_ns"], end_ns=header["end_ns"], steps=header["steps"],
            stamps_ns=arrays["stamps_ns"], robot=arrays["robot"], ball=arrays["ball"],
            decisions=decisions)
        revisions = tuple(int(r) for r in arrays["revisions"])
        labels = arrays["labels"]
        if len(revisions) != len(decisions) or labels.shape != (len(decisions),):
            raise ValueError("revisions or labels do not match the decisions")
        return ArchivedEpisode(record, str(header["frame_id"]), revisions, labels)
    except (OSError, zipfile.BadZipFile, EOFError, KeyError, TypeError, ValueError) as error:
        raise EpisodeFileError(f"{path}: not a readable {FORMAT} file: {error}") from None


class EpisodeArchive:
    """The directory of episode files (module docstring)."""

    def __init__(self, directory: Path, keep: int) -> None:
        self.directory = Path(directory)
        self.keep = keep
        self._files: dict[tuple[int, int], Path] = {}  # oldest first
        self._next = 0

    def load(self) -> tuple[list[ArchivedEpisode], list[str]]:
        """The episodes kept, oldest first, and why each file that could not be read was not
        (its file is left as it is). Removes temporaries that interrupted writes left."""
        if not self.directory.is_dir():
            return [], []
        episodes, problems = [], []
        names = [p.name for p in self.directory.iterdir()]
        for name in {m.group(1) for name in names if (m := _TEMPORARY.fullmatch(name))}:
            remove_orphans(self.directory / name)
        numbered = sorted((int(m.group(1)), self.directory / name) for name in names
                          if (m := _NAME.fullmatch(name)))
        for number, path in numbered:
            self._next = number + 1
            try:
                episode = load_episode(path)
            except EpisodeFileError as error:
                problems.append(str(error))
                continue
            self._files.pop(episode.key, None)
            self._files[episode.key] = path
            episodes.append(episode)
        return episodes[-self.keep:], problems

    def save(self, episode: ArchivedEpisode) -> None:
        """Write the episode (again, if it has a file), then remove the oldest beyond keep.

        Raises:
            OSError: the file could not be written.
        """
        path = self._files.get(episode.key)
        if path is None:
            self.directory.mkdir(parents=True, exist_ok=True)
            path = self.directory / f"{self._next:08d}.npz"
            self._next += 1
        write_atomically(path, episode_bytes(episode), durable=False)
        self._files[episode.key] = path
        while len(self._files) > self.keep:
            oldest = next(iter(self._files))
            self._files.pop(oldest).unlink(missing_ok=True)
