"""The main job end to end, as a user runs it: `experiment run` through the ROS graph in
lockstep on a short version of the protocol, the same run headless, and the report again from
the recording. Also Ctrl-C in the middle of a run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO
from lfd_bag.bag_reader import read_messages
from lfd_experiment.run_directory import read_episode_log

CONDITIONS = 3


def experiment(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "lfd_experiment.cli", *arguments]


def run(tmp_path: Path, mode: str, name: str) -> Path:
    """A run into tmp_path, given relative to the working directory as a user gives `runs`."""
    result = subprocess.run(experiment("run", "--runs", os.path.relpath(tmp_path, REPO), "--mode", mode,
                                       "--name", name,
                                       "--conditions", str(CONDITIONS)),
                            cwd=REPO, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return tmp_path / name


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp_path = tmp_path_factory.mktemp("runs")
    return run(tmp_path, "ros", "ros"), run(tmp_path, "headless", "headless")


def test_the_ros_run_writes_its_report_plots_memory_and_bag(runs: tuple[Path, Path]) -> None:
    ros, _ = runs
    for name in ("report.md", "report.json", "learning_curve.png", "effective_critiques.png",
                 "memory.npz", "parameters.yaml", "initial_conditions.csv", "episodes.jsonl",
                 "bag/metadata.yaml"):
        assert (ros / name).is_file(), name
    assert (ros.parent / "latest").resolve() in (ros.resolve(), (ros.parent / "headless").resolve())
    report = json.loads((ros / "report.json").read_text())
    assert report["run"]["mode"] == "ros" and not report["run"]["interrupted"]
    assert set(report["results"]["sets"]) == {"critiq", "test"}
    assert "Table 2" in (ros / "report.md").read_text()


def test_the_ros_run_and_the_headless_run_give_the_same_memory_and_outcomes(runs: tuple[Path, Path]) -> None:
    ros, headless = runs
    assert (ros / "memory.npz").read_bytes() == (headless / "memory.npz").read_bytes()
    assert read_episode_log(ros / "episodes.jsonl") == read_episode_log(headless / "episodes.jsonl")
    assert json.loads((ros / "report.json").read_text())["results"] == \
        json.loads((headless / "report.json").read_text())["results"]


def test_the_report_is_recomputed_from_the_bag(runs: tuple[Path, Path]) -> None:
    ros, _ = runs
    again = subprocess.run(experiment("report", str(ros), "--bag", str(ros / "bag")), cwd=REPO,
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout) == json.loads((ros / "report.json").read_text())["results"]
    # and the bag holds every episode the run logged, and the critiques the critic applied
    ends = [m for m in read_messages(ros / "bag", topics=["/lfd/episode"]) if m.message.event == 1]
    assert len(ends) == len(read_episode_log(ros / "episodes.jsonl"))
    critiques = list(read_messages(ros / "bag", topics=["/lfd/critique"]))
    logged = (ros / "critiques.jsonl").read_text().splitlines() if (ros / "critiques.jsonl").exists() else []
    assert len(critiques) == len(logged)


def started_run(tmp_path: Path, episodes: int) -> subprocess.Popen:
    """A ros run, started as a shell starts a background job (SIGINT ignored), once it has done
    this many episodes."""
    process = subprocess.Popen(experiment("run", "--runs", str(tmp_path), "--mode", "ros", "--name", "cut"),
                               cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    log = tmp_path / "cut" / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < episodes):
        time.sleep(0.2)
    return process


def nodes_of(tmp_path: Path) -> str:
    """The processes whose command line names the run's directory: its nodes."""
    return subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_stops_the_run_cleanly_and_keeps_what_was_done(tmp_path: Path, sig: signal.Signals) -> None:
    """SIGINT, though the run was started with it ignored; and SIGTERM, what `timeout`, a CI
    limit or a service manager sends (issue 13: it left the five nodes running)."""
    log = tmp_path / "cut" / "episodes.jsonl"
    process = started_run(tmp_path, 10)
    try:
        process.send_signal(sig)
        output, _ = process.communicate(timeout=60)
        leftover = nodes_of(tmp_path)
    finally:  # whatever failed, no node of this run goes on to disturb the other tests
        process.kill()
        subprocess.run(["pkill", "-KILL", "-f", str(tmp_path)])
    assert process.returncode == 1, output  # no report, but a clean end
    assert "interrupted" in output
    done = read_episode_log(log)
    assert len(done) >= 10
    assert "incomplete" in (tmp_path / "cut" / "report.md").read_text()
    bag = read_messages(tmp_path / "cut" / "bag", topics=["/lfd/episode"])
    assert len([m for m in bag if m.message.event == 1]) >= len(done)
    assert leftover == "", f"nodes of the run still running: {leftover}"
    assert os.path.exists(tmp_path / "cut" / "memory.npz")


def test_the_nodes_of_a_killed_run_stop_with_it(tmp_path: Path) -> None:
    """Issue 13: after a kill -9 of `experiment run` its five nodes ran on, on the DDS domain of
    the next run. They stop with it (a parent-death signal), the recorder closing its bag. The
    five are in two processes: the simulator with the learner, and the teacher, the critic and
    the recorder."""
    process = started_run(tmp_path, 3)
    try:
        nodes = set(nodes_of(tmp_path).split()) - {str(process.pid)}
        assert len(nodes) == 2, "the run's two processes are not running"
        process.kill()
        process.wait(timeout=10)
        deadline = time.monotonic() + 30
        while nodes_of(tmp_path) and time.monotonic() < deadline:
            time.sleep(0.2)
        leftover = nodes_of(tmp_path)
    finally:
        subprocess.run(["pkill", "-KILL", "-f", str(tmp_path)])
    assert leftover == "", f"nodes of the killed run still running: {leftover}"
    # The recorder closed its bag (a loaded machine may have kept it some episodes behind).
    assert "wrote " in (tmp_path / "cut" / "logs" / "teacher+critic+recorder.log").read_text()
    bag = read_messages(tmp_path / "cut" / "bag", topics=["/lfd/episode"])
    assert [m for m in bag if m.message.event == 1]


def test_a_failed_run_leaves_latest_where_it_was(tmp_path: Path, runs: tuple[Path, Path]) -> None:
    """Issue 13: a failed `experiment run` repointed runs/latest at its empty directory."""
    ros, _ = runs
    (tmp_path / "latest").symlink_to(ros)
    broken = tmp_path / "conditions.csv"
    broken.write_text("set,index\ntest,zero\n")
    result = subprocess.run(experiment("run", "--runs", str(tmp_path), "--mode", "headless", "--name", "bad",
                                       "--initial-conditions", str(broken)),
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    (error,) = [line for line in result.stderr.splitlines() if "error" in line]  # one line
    assert error.startswith("experiment run: error: ") and "initial_conditions.csv: col" in error
    assert (tmp_path / "bad").is_dir()
    assert (tmp_path / "latest").resolve() == ros.resolve()


def test_side_by_side_puts_runs_in_columns_beside_the_papers(runs: tuple[Path, Path], tmp_path: Path) -> None:
    ros, headless = runs
    output = tmp_path / "side_by_side.md"
    result = subprocess.run(experiment("side-by-side", str(ros), str(headless), "-o", str(output)), cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert output.read_text() == result.stdout
    cells = [[cell.strip() for cell in line.strip().strip("|").split("|")]
             for line in result.stdout.splitlines()[2:]]
    rows = {row[0]: row[1:] for row in cells}
    assert rows["method"] == ["paper", "paper", "paper"] and rows["mode"] == ["ros", "headless", ""]
    final = json.loads((ros / "report.json").read_text())["results"]["sets"]["test"]["success"]["final"]
    assert rows["I_test: success final"] == [f"{final:.2f} %"] * 2 + ["70.00 %"]
