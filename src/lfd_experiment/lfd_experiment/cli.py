"""`experiment`: the paper's experiment end to end.

    experiment run [--mode ros|headless] [--name NAME] [--seed N] [--conditions N]
        The protocol (protocol.py) through the ROS graph in lockstep, everything recorded to
        MCAP (ros, the default), or with the same modules and no transport (headless).
        Results in runs/<name>/ (run_directory.py); runs/latest points at the newest.
    experiment sweep --seeds 1 2 3 [--conditions N]
        Headless runs over several seeds (each seed draws its own condition sets and round
        order); mean and standard deviation of the figures.
    experiment report RUN [--bag BAG]
        The figures again, from the run's episodes.jsonl or from the episode events in a bag.

Ctrl-C stops a run between episodes and keeps what was done (episodes.jsonl, the bag).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from lfd_critic.auto_critic import AutoCritic, AutoCriticConfig
from lfd_critic.episode import EpisodeRecord
from lfd_learner.atomic_file import write_atomically
from lfd_learner.memory_file import save_memory
from lfd_learner.messages import to_ns
from lfd_sim.parameter_file import node_parameters
from lfd_sim.world import InitialCondition, WorldConfig

from lfd_experiment.examples import draw_examples
from lfd_experiment.headless import HeadlessGraph
from lfd_experiment.metrics import EpisodeSummary, IncompleteRun, Results, summarize
from lfd_experiment.protocol import ProtocolConfig, run_protocol, summary
from lfd_experiment.report import write_report
from lfd_experiment.run_directory import EpisodeLog, new_run_directory, read_episode_log, write_parameters
from lfd_msgs.msg import EpisodeEvent
from lfd_sim import initial_conditions


class ProgressBar:
    """One line on a terminal, a line every 10 % elsewhere (CI logs)."""

    def __init__(self, stream=sys.stderr) -> None:
        self.stream = stream
        self.start = time.monotonic()
        self.tty = stream.isatty()
        self._printed = -1

    def __call__(self, done: int, total: int, what: str) -> None:
        elapsed = time.monotonic() - self.start
        fraction = done / total
        eta = elapsed / fraction - elapsed if fraction else math.nan
        bar = "#" * int(30 * fraction)
        line = f"[{bar:<30}] {done}/{total} episodes, {elapsed:.0f} s, {eta:.0f} s left: {what}"
        if self.tty:
            self.stream.write("\r" + line[:120].ljust(120))
            if done == total:
                self.stream.write("\n")
        elif int(10 * fraction) > self._printed:
            self._printed = int(10 * fraction)
            self.stream.write(line + "\n")
        self.stream.flush()


def condition_sets(args: argparse.Namespace, world: WorldConfig,
                   directory: Path) -> dict[str, list[InitialCondition]]:
    """The sets the run uses, written into its directory (the simulator node reads them there)."""
    target = directory / "initial_conditions.csv"
    if args.seed is None:
        text = args.initial_conditions.read_text()
    else:
        sets = initial_conditions.generate(world, args.seed)
        text = initial_conditions.to_csv(sets, f"Generated for this run with seed {args.seed}")
    target.write_text(text)
    sets = initial_conditions.load(target)
    if args.conditions:
        sets = {name: conditions[: args.conditions] for name, conditions in sets.items()}
    return sets


def run_parameters(args: argparse.Namespace, directory: Path) -> Path:
    """The run's parameter file: config/lfd.yaml with the run's files, lockstep and sim time."""
    path = directory / "parameters.yaml"
    sim_time = {"use_sim_time": True}
    write_parameters(args.parameters, path, {
        "/**": {"stamped_cmd": True},
        "simulator": {"clock_mode": "lockstep",
                      "initial_conditions": str(directory / "initial_conditions.csv")},
        "teacher": sim_time,
        "learner": {**sim_time, "memory_file": str(directory / "memory.npz")},
        "critic": {**sim_time, "critique_log": str(directory / "critiques.jsonl")},
        "recorder": sim_time,
    })
    return path


def run_once(args: argparse.Namespace, directory: Path, progress: ProgressBar | None) -> Results | None:
    parameters = run_parameters(args, directory)
    world = WorldConfig.from_parameters(node_parameters(parameters, "simulator"))
    sets = condition_sets(args, world, directory)
    critic = AutoCritic(AutoCriticConfig.from_parameters(node_parameters(parameters, "auto_critic")), world)
    config = ProtocolConfig(seed=args.seed if args.seed is not None else ProtocolConfig.seed)
    log = EpisodeLog(directory / "episodes.jsonl")
    episodes: list[EpisodeSummary] = []
    records: dict[int, EpisodeRecord] = {}  # the critique executions, for the Fig. 6 examples

    def on_episode(record: EpisodeRecord) -> None:
        episodes.append(summary(record))
        log.append(episodes[-1])
        if record.phase == "critique":
            records[record.episode_id] = record

    if args.mode == "ros":
        from lfd_experiment.ros_graph import RosGraph

        graph = RosGraph(directory, parameters, record=not args.no_bag)
    else:
        graph = HeadlessGraph(parameters)
    started = time.monotonic()
    interrupted = False
    try:
        run_protocol(graph, sets, critic, config, progress, on_episode)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: keeping what was done", file=sys.stderr)
    finally:
        log.close()
        if args.mode == "ros":
            graph.close()
        else:
            save_memory(graph.memory, directory / "memory.npz")
    wall = time.monotonic() - started
    run_info = {"name": directory.name, "mode": args.mode, "seed": config.seed,
                "conditions": {name: len(sets[name]) for name in sets}, "episodes": len(episodes),
                "wall_time_s": round(wall, 1), "interrupted": interrupted}
    try:
        results = summarize(episodes, config.test_every)
    except IncompleteRun as error:
        write_atomically(directory / "report.md", f"# Run {directory.name}: incomplete\n\n{error}\n\n"
                         f"{len(episodes)} episodes ran; they are in episodes.jsonl.\n")
        return None
    draw_examples(episodes, records, critic, directory / "examples")
    write_report(directory, results, run_info)
    return results


def command_run(args: argparse.Namespace) -> int:
    directory = new_run_directory(args.runs, args.name, args.mode)
    results = run_once(args, directory, ProgressBar())
    print(f"{directory}/report.md")
    if results is None:
        return 1
    for name, figures in results.sets.items():
        print(f"{name}: success initial {figures.success['initial']:.1f} %, final "
              f"{figures.success['final']:.1f} %, teacher {figures.success['teacher']:.1f} %")
    return 0


def command_sweep(args: argparse.Namespace) -> int:
    directory = new_run_directory(args.runs, args.name, "sweep")
    per_seed = {}
    for seed in args.seeds:
        run_args = argparse.Namespace(**{**vars(args), "seed": seed, "mode": "headless"})
        seed_directory = directory / f"seed-{seed}"
        seed_directory.mkdir()
        results = run_once(run_args, seed_directory, None)
        if results is None:
            print(f"{seed_directory}: the run did not finish; no sweep figures", file=sys.stderr)
            return 1
        per_seed[seed] = results
        print(f"seed {seed}: done", file=sys.stderr)
    figures = {}
    columns = {"success": ("initial", "final", "teacher"), "improvement": ("over_self", "over_teacher"),
               "length": ("initial", "final", "teacher"), "length_reduction": ("over_self", "over_teacher")}
    for name in ("critiq", "test"):
        for table, names in columns.items():
            for column in names:
                values = [getattr(r.sets[name], table)[column] for r in per_seed.values()]
                figures[f"{table}.{name}.{column}"] = (statistics.fmean(values), statistics.pstdev(values))
    met = {target: sum(r.targets()[target] for r in per_seed.values())
           for target in next(iter(per_seed.values())).targets()}
    lines = [f"# Sweep over seeds {', '.join(map(str, args.seeds))} (headless)", "",
             "| figure | mean | std |", "|---|---|---|"]
    lines += [f"| {key} | {mean:.2f} | {std:.2f} |" for key, (mean, std) in figures.items()]
    lines += ["", "Targets on I_test, met in how many seeds:", ""]
    lines += [f"- {target}: {count} of {len(per_seed)}" for target, count in met.items()]
    write_atomically(directory / "sweep.md", "\n".join(lines) + "\n")
    write_atomically(directory / "sweep.json", json.dumps(
        {"seeds": args.seeds, "figures": {k: {"mean": m, "std": s} for k, (m, s) in figures.items()},
         "targets_met": met}, indent=2))
    print(f"{directory}/sweep.md")
    print("\n".join(lines))
    return 0


def episodes_from_bag(bag: Path) -> list[EpisodeSummary]:
    """The episodes a recording holds, from their END events in the order they were published."""
    from lfd_bag.bag_reader import read_messages

    ends = [m for m in read_messages(bag, topics=["/lfd/episode"]) if m.message.event == EpisodeEvent.END]
    return [EpisodeSummary(m.episode_id, m.phase, m.initial_condition.set, m.initial_condition.index,
                           m.outcome, (to_ns(m.end_stamp) - to_ns(m.start_stamp)) / 1e9)
            for m in (e.message for e in sorted(ends, key=lambda e: e.publish_time_ns))]


def command_report(args: argparse.Namespace) -> int:
    episodes = episodes_from_bag(args.bag) if args.bag else read_episode_log(args.run / "episodes.jsonl")
    results = summarize(episodes, ProtocolConfig.test_every)
    print(json.dumps(results.to_dict(), indent=2))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    # A shell starts background jobs with SIGINT ignored, and Python leaves it so: Ctrl-C, or
    # `kill -INT`, must stop a run wherever it was started.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--runs", type=Path, default=Path("runs"), help="where runs are kept")
    common.add_argument("--parameters", type=Path, default=Path("config/lfd.yaml"))
    common.add_argument("--initial-conditions", type=Path, default=Path("config/initial_conditions.csv"))
    common.add_argument("--conditions", type=int, default=0,
                        help="use only the first N conditions of each set (a short run)")
    common.add_argument("--name", help="run name (default: date, time and mode)")
    parser = argparse.ArgumentParser(prog="experiment", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", parents=[common], help="one run of the protocol")
    run.add_argument("--mode", choices=("ros", "headless"), default="ros")
    run.add_argument("--seed", type=int, help="draw new condition sets and round order with this seed")
    run.add_argument("--no-bag", action="store_true", help="ros mode: do not record")
    run.set_defaults(handler=command_run)
    sweep = commands.add_parser("sweep", parents=[common], help="headless runs over seeds")
    sweep.add_argument("--seeds", type=int, nargs="+", required=True)
    sweep.set_defaults(handler=command_sweep, no_bag=True)
    report = commands.add_parser("report", help="the figures of a run, again")
    report.add_argument("run", type=Path, help="the run's directory")
    report.add_argument("--bag", type=Path, help="read the episodes from this bag instead")
    report.set_defaults(handler=command_report)
    args = parser.parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
