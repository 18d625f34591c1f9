"""How fast the paper's protocol runs end to end: prints figures, asserts nothing.

1. Headless (`experiment run --mode headless`, the full condition sets): wall seconds of the
   episode loop (report.json run.wall_time_s) and of the whole command, and the CPU seconds of
   the command; median and range over repeats. Goal: one seed in at most 10 s.
2. Through the graph (`experiment run --mode ros --conditions N`, everything recorded), as the
   experiment runs it (two processes: the simulator with the learner, and the teacher, the
   critic and the recorder) and with `--separate` (each node in a process of its own), the two
   alternating: the real-time factor of the episode loop = simulated s of all episodes
   (episodes.jsonl durations) / run.wall_time_s, and the CPU each process of the graph (named
   for its nodes, and the experiment's own process) spends per simulated step,
   read from /proc while the run goes on. The CPU figures count from the end of the first
   episode to the end of the last: start-up (imports, discovery) and shutdown are left out;
   per-episode work (service calls, the critic's answers, memory saves) is in. Median and range
   over repeats. Goal: RTF at least 50.

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_experiment.py [--repeats 3] [--conditions 20] [--skip-headless] [--skip-ros]
                                     [--graphs composed separate]

It uses ROS_DOMAIN_ID (default 113) and localhost-only discovery; the runs go to a temporary
directory.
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
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
POLL = 0.05  # s between looks at the graph's processes
NODES = ("simulator", "teacher", "learner", "critic", "recorder")
GRAPHS = {"composed": [], "separate": ["--separate"]}  # the run's options
PROCESSES = {"composed": ("simulator+learner", "teacher+critic+recorder", "experiment"),
             "separate": (*NODES, "experiment")}


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time a process has used (Linux /proc); None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children(pid: int) -> dict[str, int]:
    """The graph's node processes (children of pid), by the name of their executable, or of
    their nodes joined by + for `composed`."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        if ppid != pid:
            continue
        # `python3 <prefix>/lib/<package>/<executable> [nodes] --ros-args ...`
        words = [Path(arg.decode()).name for arg in argv]
        if "composed" in words[:2]:
            start = words.index("composed") + 1
            end = words.index("--ros-args") if "--ros-args" in words else len(words)
            found["+".join(words[start:end])] = int(entry.name)
        elif name := next((n for n in words[:2] if n in NODES), None):
            found[name] = int(entry.name)
    return found


def lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def experiment(arguments: list[str], runs: Path, name: str, env: dict[str, str]) -> list[str]:
    return [sys.executable, "-m", "lfd_experiment.cli", "run", *arguments, "--runs", str(runs),
            "--name", name]


@dataclass
class Sample:
    episodes: int
    cpu: dict[str, float] = field(default_factory=dict)


def episodes_of(directory: Path) -> list[dict]:
    return [json.loads(line) for line in (directory / "episodes.jsonl").read_text().splitlines()]


def bench_headless(runs: Path, repeats: int, env: dict[str, str]) -> None:
    loop, total, cpu = [], [], []
    episodes = 0
    for k in range(repeats):
        name = f"headless-{k}"
        start = time.perf_counter()
        process = subprocess.Popen(experiment(["--mode", "headless"], runs, name, env), env=env,
                                   cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(process.pid, 0)
        total.append(time.perf_counter() - start)
        process.returncode = os.waitstatus_to_exitcode(status)
        if process.returncode != 0:
            raise SystemExit(f"bench: headless run failed:\n{process.stderr.read().decode()}")
        process.stderr.close()
        report = json.loads((runs / name / "report.json").read_text())["run"]
        loop.append(report["wall_time_s"])
        cpu.append(usage.ru_utime + usage.ru_stime)
        episodes = report["episodes"]
    print(f"headless, full sets ({episodes} episodes), median of {repeats}: episode loop "
          f"{statistics.median(loop):.1f} s [{min(loop):.1f} .. {max(loop):.1f}], whole command "
          f"{statistics.median(total):.1f} s wall, {statistics.median(cpu):.1f} s CPU (goal: at most 10 s)")


def ros_run(runs: Path, name: str, graph: str, conditions: int,
            env: dict[str, str]) -> tuple[float, int, float, dict[str, float]]:
    """One run through the graph: (simulated s, steps, loop wall s, CPU s per step by process)."""
    directory = runs / name
    arguments = ["--mode", "ros", "--conditions", str(conditions), *GRAPHS[graph]]
    expected = len(PROCESSES[graph])  # the experiment's own among them
    process = subprocess.Popen(experiment(arguments, runs, name, env), env=env, cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    samples: list[Sample] = []
    pids: dict[str, int] = {}
    while process.poll() is None:
        pids["experiment"] = process.pid
        if len(pids) < expected:  # until every node's process has started
            pids.update(children(process.pid))
        sample = Sample(lines(directory / "episodes.jsonl"))
        for node, pid in pids.items():
            seconds = cpu_seconds(pid)
            if seconds is not None:
                sample.cpu[node] = seconds
        samples.append(sample)
        time.sleep(POLL)
    stderr = process.stderr.read().decode()
    process.stderr.close()
    if process.returncode != 0:
        raise SystemExit(f"bench: ros run failed ({process.returncode}):\n{stderr}")
    report = json.loads((directory / "report.json").read_text())["run"]
    episodes = episodes_of(directory)
    dt = 1.0 / 25.0
    # From the first sample after the first episode to the first with all of them.
    first = next(s for s in samples if s.episodes >= 1)
    last = next(s for s in samples if s.episodes == len(episodes))
    steps = sum(round(e["duration"] / dt) for e in episodes[first.episodes : last.episodes])
    cpu = {node: (last.cpu[node] - first.cpu[node]) / steps for node in last.cpu if node in first.cpu}
    simulated = sum(e["duration"] for e in episodes)
    return simulated, sum(round(e["duration"] / dt) for e in episodes), report["wall_time_s"], cpu


def bench_ros(runs: Path, repeats: int, conditions: int, graphs: list[str], env: dict[str, str]) -> None:
    rtfs: dict[str, list[float]] = {graph: [] for graph in graphs}
    walls: dict[str, list[float]] = {graph: [] for graph in graphs}
    cpus: dict[str, list[dict[str, float]]] = {graph: [] for graph in graphs}
    simulated = steps = 0
    for k in range(repeats):
        for graph in graphs:  # alternating, so that a machine's drift falls on both
            simulated, steps, wall, cpu = ros_run(runs, f"ros-{graph}-{k}", graph, conditions, env)
            rtfs[graph].append(simulated / wall)
            walls[graph].append(wall)
            cpus[graph].append(cpu)
    print(f"graph (--mode ros --conditions {conditions}, recorded), {simulated:.1f} simulated s = "
          f"{steps} steps per run, median of {repeats}:")
    for graph in graphs:
        wall = statistics.median(walls[graph])
        print(f"  {graph}: RTF {statistics.median(rtfs[graph]):.1f}x [{min(rtfs[graph]):.1f} .. "
              f"{max(rtfs[graph]):.1f}] (goal: at least 50), episode loop {wall:.1f} s = "
              f"{wall / steps * 1e3:.2f} ms wall/step")
        per_node = {node: statistics.median(c[node] * 1e3 for c in cpus[graph])
                    for node in PROCESSES[graph] if all(node in c for c in cpus[graph])}
        print("    CPU ms per simulated step: "
              + ", ".join(f"{node} {ms:.2f}" for node, ms in per_node.items())
              + f"; all {sum(per_node.values()):.2f}")
    if len(graphs) == 2:
        first, second = graphs
        print(f"  RTF ratio {first}/{second}: "
              f"{statistics.median(rtfs[first]) / statistics.median(rtfs[second]):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--conditions", type=int, default=20, help="conditions per set of the ros runs")
    parser.add_argument("--skip-headless", action="store_true")
    parser.add_argument("--skip-ros", action="store_true")
    parser.add_argument("--graphs", nargs="+", choices=GRAPHS, default=list(GRAPHS),
                        help="how the ros runs place the nodes (default: both, alternating)")
    options = parser.parse_args()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "113")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="lfd-bench-experiment-") as directory:
        runs = Path(directory)
        env.setdefault("ROS_LOG_DIR", str(runs / "ros-log"))
        if not options.skip_headless:
            bench_headless(runs, options.repeats, env)
        if not options.skip_ros:
            bench_ros(runs, options.repeats, options.conditions, options.graphs, env)


if __name__ == "__main__":
    main()
