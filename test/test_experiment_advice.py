"""Advice operators and approved executions end to end (issue 11): `experiment run` of a method
with operators and approval through the ROS graph in lockstep and headless on a short protocol
gives the same memory byte for byte and the same episodes; the memory holds datapoints of every
origin the method makes; `offline rebuild` gives that memory from the bag. One method for each
way an operator is taken (credit: the learner's datapoints advised; execute: the repeat executes
it and its steps become datapoints), with fewer neighbours than the study's methods so that a
short run already advises and approves. The graph of one method runs each node in a process of
its own (`experiment run --separate`), the other's as the experiment runs it by default, in two
(the simulator with the learner, and the teacher, the critic and the recorder): both give the
headless memory."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO
from lfd_experiment.graph import executable_path
from lfd_experiment.run_directory import read_episode_log
from lfd_learner.memory import APPROVED, DEMONSTRATION, OPERATOR
from lfd_learner.memory_file import load_memory

CONDITIONS = 8
OPERATORS = ["lead_more:1", "lead_more:2", "lead_more:3"]
LEARNER = {"actions": "command", "omega_model": "local_linear", "omega_neighbours": 8,
           "v_inputs": ["phi", "d"]}
METHODS = {
    "credit": {"about": "advice credited to the datapoints used, successes advised, approval",
               "overrides": {"learner": LEARNER | {"operator_update": "credit"},
                             "auto_critic": {"operators": OPERATORS, "operator_over": "execution",
                                             "advise_successes": 0.15, "approve": True}}},
    "execute": {"about": "advice executed on the repeat and synthesised, approval",
                "overrides": {"learner": LEARNER | {"operator_update": "execute"},
                              "auto_critic": {"operators": OPERATORS, "operator_over": "flagged",
                                              "approve": True}}},
}


SEPARATE = {"execute"}  # the methods whose graph runs each node in a process of its own


def run(runs: Path, methods_file: Path, method: str, mode: str) -> Path:
    name = f"{method}-{mode}"
    separate = ["--separate"] if mode == "ros" and method in SEPARATE else []
    result = subprocess.run(
        [sys.executable, "-m", "lfd_experiment.cli", "run", "--runs", str(runs), "--mode", mode,
         "--name", name, "--conditions", str(CONDITIONS), "--methods-file", str(methods_file),
         "--method", method, *separate],
        cwd=REPO, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    return runs / name


@pytest.fixture(scope="module", params=sorted(METHODS))
def runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, Path]:
    runs = tmp_path_factory.mktemp("runs")
    methods_file = runs / "methods.yaml"
    methods_file.write_text(yaml.safe_dump(METHODS))
    method = request.param
    return method, run(runs, methods_file, method, "ros"), run(runs, methods_file, method, "headless")


def test_the_graph_and_headless_give_the_same_memory_and_episodes(runs: tuple[str, Path, Path]) -> None:
    _, ros, headless = runs
    assert (ros / "memory.npz").read_bytes() == (headless / "memory.npz").read_bytes()
    assert read_episode_log(ros / "episodes.jsonl") == read_episode_log(headless / "episodes.jsonl")
    assert json.loads((ros / "report.json").read_text())["results"] == \
        json.loads((headless / "report.json").read_text())["results"]


def test_the_graph_placed_its_nodes_as_asked(runs: tuple[str, Path, Path]) -> None:
    method, ros, _ = runs
    processes = ["simulator", "teacher", "learner", "critic", "recorder"] if method in SEPARATE \
        else ["simulator+learner", "teacher+critic+recorder"]
    assert sorted(p.stem for p in (ros / "logs").glob("*.log")) == sorted(processes)


def test_the_memory_holds_what_the_method_makes(runs: tuple[str, Path, Path]) -> None:
    method, ros, _ = runs
    memory = load_memory(ros / "memory.npz")
    origins = set(np.unique(memory.origin).tolist())
    if method == "credit":
        assert origins == {DEMONSTRATION, APPROVED}
        assert np.count_nonzero(memory.advice) > 0  # datapoints advised
    else:
        assert origins == {DEMONSTRATION, APPROVED, OPERATOR}
        assert np.count_nonzero(memory.advice) == 0  # executed, not credited
    critiques = [json.loads(line) for line in (ros / "critiques.jsonl").read_text().splitlines()]
    assert any(r.get("operator") for c in critiques for r in c["ranges"]), critiques[:3]


def test_the_rebuild_from_the_bag_is_the_memory_byte_for_byte(runs: tuple[str, Path, Path]) -> None:
    _, ros, _ = runs
    output = ros / "rebuilt.npz"
    result = subprocess.run([str(executable_path("lfd_bag", "offline")), "rebuild", str(ros / "bag"),
                             "-o", str(output), "--params", str(ros / "parameters.yaml")],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    assert output.read_bytes() == (ros / "memory.npz").read_bytes()
