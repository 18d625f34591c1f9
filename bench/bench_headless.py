"""How fast the protocol runs headless, and where a step's time goes: prints figures, asserts nothing.

1. One seed (the stored condition sets, the whole protocol): wall and CPU seconds of the episode
   loop, in this process; median and range over repeats. Goal: at most 10 s. On a machine other
   work shares, the CPU seconds are what the loop takes on an idle one.
2. Where the time goes: the same run with a CPU timer (this thread's) around each part of the
   loop (the world's step, the measured inputs, the controllers' steps with their observations
   and the learner's nearest-neighbour lookups, recording demonstrations, the critic's
   assessment, critique updates), in microseconds per control step and as a share of the loop.
   The timers add a microsecond or two per part and step; the loop's own figure is 1's.
3. Five seeds (`experiment sweep --seeds 1 2 3 4 5`, the whole command as a user runs it, in a
   process) with --jobs 1 and with --jobs 2: wall seconds and the speed-up. Goal: under 60 s
   on 2 cores.
4. `experiment compare --seeds 1 2 3 4 5 --methods paper` (both teachers and the oracle): wall
   seconds against the runs' own times added up (compare.json), the speed-up of the pool.

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_headless.py [--repeats 3] [--skip-seeds] [--skip-compare]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from lfd_critic.auto_critic import AutoCritic
from lfd_experiment.headless import HeadlessGraph
from lfd_experiment.methods import Configuration
from lfd_experiment.run import RunSpec, run_once
from lfd_learner.controller import Controller
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.policy import NearestNeighbourPolicy
from lfd_sim.world import World

REPO = Path(__file__).resolve().parents[1]
PAPER = Configuration("paper", "default", {})


def spec() -> RunSpec:
    return RunSpec(REPO / "config/lfd.yaml", PAPER, REPO / "config/initial_conditions.csv")


def one_seed(runs: Path, name: str) -> tuple[float, float, int]:
    """(wall s, CPU s, steps) of one run's episode loop, in this process."""
    directory = runs / name
    directory.mkdir()
    result = run_once(spec(), directory)
    assert result is not None
    episodes = [json.loads(line) for line in (directory / "episodes.jsonl").read_text().splitlines()]
    return result.wall_time_s, result.cpu_time_s, sum(round(e["duration"] * 25) for e in episodes)


class Timers:
    """Wraps methods with timers: total ns per part."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = defaultdict(int)
        self._undo: list[Callable[[], None]] = []

    def wrap(self, owner: object, attribute: str, part: str) -> None:
        original = getattr(owner, attribute)
        ns = self.ns

        def timed(*args, **kwargs):
            start = time.thread_time_ns()
            try:
                return original(*args, **kwargs)
            finally:
                ns[part] += time.thread_time_ns() - start

        setattr(owner, attribute, timed)
        self._undo.append(lambda: setattr(owner, attribute, original))

    def undo(self) -> None:
        for undo in reversed(self._undo):
            undo()


PARTS = (  # (depth, part, owner, attribute): a part's time includes the parts under it
    (0, "episodes (HeadlessGraph.run_episode)", HeadlessGraph, "run_episode"),
    (1, "world: step (dynamics, outcome)", World, "step"),
    (1, "world: measured inputs", None, "measured_inputs"),
    (1, "controllers: step, teacher's and learner's", Controller, "step"),
    (2, "controllers: observation", Controller, "observe"),
    (2, "learner: nearest-neighbour policy (two lookups)", NearestNeighbourPolicy, "act"),
    (1, "recording demonstrations", DemonstrationRecorder, "add_command"),
    (0, "critic: assessment", AutoCritic, "assess"),
    (0, "learner: critique update", HeadlessGraph, "critique"),
)


def where_the_time_goes(runs: Path) -> None:
    import lfd_experiment.headless as headless_module

    timers = Timers()
    for _, part, owner, attribute in PARTS:
        timers.wrap(headless_module if owner is None else owner, attribute, part)
    try:
        _, _, steps = one_seed(runs, "instrumented")
    finally:
        timers.undo()
    total = sum(timers.ns[part] for depth, part, _, _ in PARTS if depth == 0)
    print(f"where the time goes (instrumented: {steps} control steps, {total / 1e9:.1f} s):")
    for depth, part, _, _ in PARTS:
        ns = timers.ns[part]
        name = "  " * depth + part
        print(f"  {name:<58} {ns / steps / 1e3:6.1f} us/step {100 * ns / total:5.1f} %")


def command(arguments: list[str], runs: Path) -> tuple[float, float]:
    """The whole command's wall seconds, and its runs' CPU seconds added up (sweep.json)."""
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "lfd_experiment.cli", *arguments, "--runs", str(runs),
                             "--name", "s"], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    if result.returncode != 0:
        raise SystemExit(f"bench: {' '.join(arguments)} failed:\n{result.stderr}")
    wall = time.perf_counter() - started
    return wall, json.loads((runs / "s" / "sweep.json").read_text())["runs_cpu_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-seeds", action="store_true")
    parser.add_argument("--skip-compare", action="store_true")
    options = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="lfd-bench-headless-") as directory:
        runs = Path(directory)
        walls, cpus = [], []
        for k in range(options.repeats):
            wall, cpu, steps = one_seed(runs, f"seed-{k}")
            walls.append(wall)
            cpus.append(cpu)
        print(f"one seed headless (stored sets, {steps} steps), median of {options.repeats}: episode loop "
              f"{statistics.median(walls):.1f} s wall [{min(walls):.1f} .. {max(walls):.1f}] = "
              f"{statistics.median(walls) / steps * 1e6:.0f} us/step, {statistics.median(cpus):.1f} s CPU "
              f"[{min(cpus):.1f} .. {max(cpus):.1f}] = {statistics.median(cpus) / steps * 1e6:.0f} us/step "
              "(goal: at most 10 s)")
        where_the_time_goes(runs)
        if not options.skip_seeds:
            seeds = ["--seeds", "1", "2", "3", "4", "5"]
            serial = [command(["sweep", *seeds, "--jobs", "1"], runs / f"s1-{k}")[0]
                      for k in range(options.repeats)]
            pooled = [command(["sweep", *seeds, "--jobs", "2"], runs / f"s2-{k}")
                      for k in range(options.repeats)]
            walls = [wall for wall, _ in pooled]
            cpu = statistics.median(cpu for _, cpu in pooled)
            print(f"5 seeds (experiment sweep, the whole command), median of {options.repeats}: --jobs 1 "
                  f"{statistics.median(serial):.1f} s, --jobs 2 {statistics.median(walls):.1f} s "
                  f"[{min(walls):.1f} .. {max(walls):.1f}], speed-up "
                  f"{statistics.median(serial) / statistics.median(walls):.2f}x (goal: under 60 s); the runs "
                  f"took {cpu:.1f} s CPU, {cpu / 2:.1f} s per core")
        if not options.skip_compare:
            subprocess.run([sys.executable, "-m", "lfd_experiment.cli", "compare", "--seeds", "1", "2", "3",
                            "4", "5", "--methods", "paper", "--runs", str(runs / "compare"), "--name", "c"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            document = json.loads((runs / "compare" / "c" / "compare.json").read_text())
            print(f"experiment compare, 5 seeds x 2 teachers + the oracle on {document['where']}: "
                  f"{document['wall_time_s']:.1f} s wall, the runs' own times add up to "
                  f"{document['runs_time_s']:.1f} s ({document['runs_cpu_s']:.1f} s CPU): speed-up "
                  f"{document['speedup']:.2f}x")


if __name__ == "__main__":
    main()
