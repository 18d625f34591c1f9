"""A run's directory, runs/<name>/: what the run used and what it produced.

    parameters.yaml          the parameter file every node (and the headless run) used
    initial_conditions.csv   the condition sets
    episodes.jsonl           one line per episode, appended as they finish (kept on Ctrl-C)
    memory.npz               the learner's memory (ros: the learner node's file)
    report.md, report.json, *.png   the figures
    bag/                     the recording (ros mode)
    logs/                    the nodes' logs (ros mode)

runs/latest points at the newest run that produced results (a report), not at one that failed.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml
from lfd_learner.parameter_file import PATH_PARAMETERS, resolve_path

from lfd_experiment.metrics import EpisodeSummary


def new_run_directory(runs: Path, name: str | None, mode: str) -> Path:
    """runs/<name>/ (refusing to reuse one)."""
    name = name or f"{datetime.now():%Y%m%d-%H%M%S}-{mode}"
    directory = runs / name
    directory.mkdir(parents=True, exist_ok=False)
    return directory


def point_latest(directory: Path) -> None:
    """<runs>/latest pointing at this run's directory, replaced atomically."""
    latest = directory.parent / "latest"
    temporary = directory.parent / f".latest.{os.getpid()}"
    temporary.unlink(missing_ok=True)
    temporary.symlink_to(directory.name)
    os.replace(temporary, latest)


def write_parameters(source: Path, target: Path, overrides: dict[str, dict[str, Any]],
                     what: str = "") -> None:
    """The parameter file of a run: source with the run's values of some parameters (what: the
    configuration they come from, for the file's header). Relative paths of source are made
    absolute: they are relative to source's directory, not the run's."""
    document = yaml.safe_load(source.read_text())
    for node, names in PATH_PARAMETERS.items():
        parameters = (document.get(node) or {}).get("ros__parameters") or {}
        for name in names:
            if isinstance(parameters.get(name), str) and parameters[name]:
                parameters[name] = str(resolve_path(parameters[name], source))
    for node, parameters in overrides.items():
        document.setdefault(node, {}).setdefault("ros__parameters", {}).update(parameters)
    text = (f"# Generated from {source} for this run{f' ({what})' if what else ''}; the nodes and "
            "the headless run read it.\n")
    target.write_text(text + yaml.safe_dump(document, sort_keys=False))


class EpisodeLog:
    """episodes.jsonl: every finished episode, flushed as it is written."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = open(path, "a")  # noqa: SIM115 (closed by close())

    def append(self, summary: EpisodeSummary) -> None:
        self._file.write(json.dumps(asdict(summary)) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_episode_log(path: Path) -> list[EpisodeSummary]:
    return [EpisodeSummary(**json.loads(line)) for line in path.read_text().splitlines() if line]
