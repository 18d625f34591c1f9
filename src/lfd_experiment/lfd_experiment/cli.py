"""`experiment`: the paper's experiment end to end, and the critique study around it.

    experiment run [--mode ros|headless] [--method NAME] [--teacher NAME] [--seed N] [--conditions N]
        The protocol (protocol.py) through the ROS graph in lockstep, everything recorded to
        MCAP (ros, the default), or with the same modules and no transport (headless), for one
        method and teacher profile (methods.py; default: the paper's method, the default teacher).
        Results in runs/<name>/ (run_directory.py); runs/latest points at the newest with results.
    experiment compare --seeds 1 2 3 [--methods NAME ...] [--teachers NAME ...] [--jobs N]
                       [--scheduler tcp://host:port]
        Every (method, teacher, seed) headless, in parallel (pool.py), and the oracle on every
        seed's sets: compare.json, compare.md and plots (comparison.py); each run in
        runs/<name>/<method>/<teacher>/seed-<n>/.
    experiment sweep --seeds 1 2 3 [--method NAME] [--teacher NAME] [--jobs N] [--scheduler ...]
        One configuration headless over several seeds (each seed draws its own condition sets
        and round order), on the same pool: sweep.json and sweep.md.
    experiment report RUN [--bag BAG]
        The figures again, from the run's episodes.jsonl or from the episode events in a bag.
    experiment side-by-side RUN RUN ... [-o FILE]
        Runs' headline figures in columns (Tables 2, 3 and 5), with the paper's, as Markdown.

A bad method, teacher, --jobs or scheduler is refused with one line before any run starts
(exit status 2); bad files, parameters or a graph that fails with one line too (exit status 1).
Ctrl-C, or SIGTERM (what `timeout`, a CI limit or a service manager sends), stops a run between
episodes and keeps what was done (episodes.jsonl, the bag); the nodes of a ros run stop with it,
and with its process if that is killed (graph.py).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory
from lfd_critic.auto_critic import AutoCriticConfig
from lfd_learner.atomic_file import write_atomically
from lfd_learner.messages import to_ns
from lfd_learner.parameter_file import installed_config, node_parameters
from lfd_sim.oracle import OracleConfig
from tqdm import tqdm

from lfd_experiment.comparison import ConfigurationFigures, sweep_markdown, write_comparison
from lfd_experiment.graph import GraphError
from lfd_experiment.headless import HeadlessGraph
from lfd_experiment.methods import Configuration, ConfigurationError, configuration, load_named, pick
from lfd_experiment.metrics import EpisodeSummary, summarize
from lfd_experiment.pool import Pool, PoolError
from lfd_experiment.protocol import ProtocolConfig
from lfd_experiment.report import side_by_side
from lfd_experiment.run import RunResult, RunSpec, oracle_task, run_once, run_parameters, run_task
from lfd_experiment.run_directory import new_run_directory, point_latest, read_episode_log
from lfd_msgs.msg import EpisodeEvent


def progress_bar(total: int, unit: str) -> tqdm:
    """The one progress bar of a command: redrawn on a terminal, a line now and then elsewhere."""
    tty = sys.stderr.isatty()
    return tqdm(total=total, unit=unit, file=sys.stderr, mininterval=0.2 if tty else 30.0,
                dynamic_ncols=tty, ascii=not tty)


class EpisodeBar:
    """protocol.Progress on the bar: the total grows with the repeats critique asks for."""

    def __init__(self) -> None:
        self.bar = progress_bar(0, "episode")

    def __call__(self, done: int, total: int, what: str) -> None:
        self.bar.total = total
        self.bar.set_postfix_str(what, refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def configurations(args: argparse.Namespace, methods: list[str], teachers: list[str]) -> list[Configuration]:
    """The configurations asked for, each checked against the parameter file and built once
    headless (so that a bad value shows before any run).

    Raises:
        ConfigurationError: an unknown name, a parameter that does not exist, a bad value.
    """
    named_methods = load_named(args.methods_file, "method")
    named_teachers = load_named(args.teachers_file, "teacher")
    chosen = [configuration(args.parameters, method, teacher)
              for method in pick(named_methods, methods, "method", args.methods_file)
              for teacher in pick(named_teachers, teachers, "teacher", args.teachers_file)]
    with tempfile.TemporaryDirectory(prefix="lfd-check-") as directory:
        for c in chosen:
            try:
                parameters = run_parameters(spec(args, c), Path(directory))
                HeadlessGraph(parameters)
                AutoCriticConfig.from_parameters(node_parameters(parameters, "auto_critic"))
                OracleConfig.from_parameters(node_parameters(parameters, "oracle"))
            except (ValueError, KeyError, TypeError) as error:
                raise ConfigurationError(f"configuration {c.key}: {error}") from None
    return chosen


def spec(args: argparse.Namespace, c: Configuration, seed: int | None = None) -> RunSpec:
    return RunSpec(args.parameters, c, args.initial_conditions, seed if seed is not None else args.seed,
                   args.conditions, args.mode, not args.no_bag, args.separate)


def command_run(args: argparse.Namespace) -> int:
    (chosen,) = configurations(args, [args.method], [args.teacher])
    directory = new_run_directory(args.runs, args.name, args.mode)
    bar = EpisodeBar()
    try:
        outcome = run_once(spec(args, chosen), directory, bar)
    finally:
        bar.close()
    print(f"{directory}/report.md")
    if outcome is None:
        return 1
    point_latest(directory)
    for name, figures in outcome.results.sets.items():
        print(f"{name}: success initial {figures.success['initial']:.1f} %, final "
              f"{figures.success['final']:.1f} %, teacher {figures.success['teacher']:.1f} %")
    return 0


def check_seeds(seeds: list[int]) -> None:
    repeated = sorted({seed for seed in seeds if seeds.count(seed) > 1})
    if repeated:
        raise ConfigurationError(f"seed {repeated[0]} is given twice")


def run_study(args: argparse.Namespace, chosen: list[Configuration], pool: Pool, directory: Path,
              oracle: bool) -> tuple[dict[str, dict[int, RunResult]], dict[str, dict[int, float]],
                                     dict[str, str], dict[str, float]]:
    """Every configuration on every seed (and the oracle on every seed's sets) over the pool:
    the results by configuration and seed, the oracle's success by set and seed, the failures
    (run key: reason), and the runs' own wall and CPU times added up."""
    calls: dict[str, tuple[Callable[..., Any], tuple[Any, ...]]] = {
        f"{c.key}/seed-{seed}": (run_task, (spec(args, c, seed), directory / c.key / f"seed-{seed}"))
        for c in chosen for seed in args.seeds}
    if oracle:
        calls |= {f"oracle/seed-{seed}": (oracle_task, (spec(args, chosen[0], seed),
                                                        directory / "oracle" / f"seed-{seed}"))
                  for seed in args.seeds}
    results: dict[str, dict[int, RunResult]] = {c.key: {} for c in chosen}
    oracle_results: dict[str, dict[int, float]] = {"critiq": {}, "test": {}}
    failures: dict[str, str] = {}
    runs_time = runs_cpu = 0.0
    bar = progress_bar(len(calls), "run")
    outcomes = pool.run(calls)  # a generator: closed at the end
    try:
        for key, outcome, seconds, cpu in outcomes:
            bar.update()
            runs_time += seconds
            runs_cpu += cpu
            group, seed = key.rsplit("/seed-", 1)
            if isinstance(outcome, BaseException):
                failures[key] = f"{type(outcome).__name__}: {outcome}"
                bar.write(f"{key} failed: {failures[key]}")
            elif group == "oracle":
                for name, rate in outcome.items():
                    oracle_results[name][int(seed)] = rate
            else:
                results[group][int(seed)] = outcome
            bar.set_postfix_str(f"{len(failures)} failed" if failures else key, refresh=False)
    except KeyboardInterrupt:  # the runs not yet started are cancelled, the running ones end
        bar.write("interrupted: the report has the runs that finished")
    finally:
        outcomes.close()
        bar.close()
    for key in calls:
        group, seed = key.rsplit("/seed-", 1)
        finished = int(seed) in (oracle_results["test"] if group == "oracle" else results[group])
        if not finished and key not in failures:
            failures[key] = "not run: interrupted"
    return results, oracle_results, dict(sorted(failures.items())), {
        "runs_time_s": round(runs_time, 1), "runs_cpu_s": round(runs_cpu, 1)}


def open_pool(args: argparse.Namespace) -> Pool:
    return Pool(args.jobs, args.scheduler, preload=("lfd_experiment.run",))


def command_compare(args: argparse.Namespace) -> int:
    check_seeds(args.seeds)
    chosen = configurations(args, args.methods or list(load_named(args.methods_file, "method")),
                            args.teachers or list(load_named(args.teachers_file, "teacher")))
    with open_pool(args) as pool:
        directory = new_run_directory(args.runs, args.name, "compare")
        started = time.monotonic()
        results, oracle, failures, times = run_study(args, chosen, pool, directory, oracle=True)
        wall = time.monotonic() - started
        where = pool.where
    figures = [ConfigurationFigures.of(c.key, results[c.key]) for c in chosen if results[c.key]]
    methods = load_named(args.methods_file, "method")
    teachers = load_named(args.teachers_file, "teacher")
    about = {"method": {c.method: methods[c.method].about for c in chosen},
             "teacher profile": {c.teacher: teachers[c.teacher].about for c in chosen}}
    info = {"name": directory.name, "command": "experiment " + shlex.join(args.argv), "seeds": args.seeds,
            "conditions": args.conditions or "all", "where": where, "runs": len(chosen) * len(args.seeds),
            "wall_time_s": round(wall, 1), **times,
            "speedup": round(times["runs_time_s"] / wall, 2) if wall > 0 else None}
    write_comparison(directory, figures, oracle, info, about, failures)
    point_latest(directory)
    print(f"{directory}/compare.md")
    print(f"{info['runs']} runs in {wall:.0f} s on {where}; their own times add up to "
          f"{times['runs_time_s']:.0f} s ({times['runs_cpu_s']:.0f} s CPU)"
          + (f"; {len(failures)} failed" if failures else ""))
    return 1 if failures else 0


def command_sweep(args: argparse.Namespace) -> int:
    check_seeds(args.seeds)
    chosen = configurations(args, [args.method], [args.teacher])
    with open_pool(args) as pool:
        directory = new_run_directory(args.runs, args.name, "sweep")
        started = time.monotonic()
        results, _, failures, times = run_study(args, chosen, pool, directory, oracle=False)
        wall = time.monotonic() - started
    for key, reason in failures.items():
        print(f"{directory / key}: {reason}", file=sys.stderr)
    if failures:
        print("the sweep did not finish: no sweep figures", file=sys.stderr)
        return 1
    per_seed = results[chosen[0].key]
    figures = ConfigurationFigures.of(chosen[0].key, per_seed)
    targets = next(iter(per_seed.values())).results.targets()
    document = {"seeds": args.seeds, "method": args.method, "teacher": args.teacher,
                "figures": {name: {"mean": figures.spread(name).mean, "sd": figures.spread(name).sd,
                                   "n": figures.spread(name).n,
                                   "values": {str(s): v for s, v in figures.values[name].items()}}
                            for name in figures.values},
                "targets_met": {target: sum(r.results.targets()[target] for r in per_seed.values())
                                for target in targets},
                "wall_time_s": round(wall, 1), **times}
    write_atomically(directory / "sweep.json", json.dumps(document, indent=2))
    text = sweep_markdown(document, args.seeds)
    write_atomically(directory / "sweep.md", text)
    point_latest(directory)
    print(f"{directory}/sweep.md")
    print(text)
    return 0


def episodes_from_bag(bag: Path) -> list[EpisodeSummary]:
    """The episodes a recording holds, from their END events in the order they were published.

    Raises:
        ValueError: the bag cannot be read.
    """
    from lfd_bag.bag_reader import BagReadError, read_messages

    try:
        ends = [m for m in read_messages(bag, topics=["/lfd/episode"])
                if m.message.event == EpisodeEvent.END]
    except BagReadError as error:
        raise ValueError(str(error)) from None
    return [EpisodeSummary(m.episode_id, m.phase, m.initial_condition.set, m.initial_condition.index,
                           m.outcome, (to_ns(m.end_stamp) - to_ns(m.start_stamp)) / 1e9)
            for m in (e.message for e in sorted(ends, key=lambda e: e.publish_time_ns))]


def command_report(args: argparse.Namespace) -> int:
    episodes = episodes_from_bag(args.bag) if args.bag else read_episode_log(args.run / "episodes.jsonl")
    results = summarize(episodes, ProtocolConfig.test_every)
    print(json.dumps(results.to_dict(), indent=2))
    return 0


def _count(text: str) -> int:
    """--conditions: 0 (all) or more."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number, 0 (all) or more, not {text!r}")
    return value


def command_side_by_side(args: argparse.Namespace) -> int:
    reports = []
    for run in args.runs_shown:
        try:
            reports.append(json.loads((run / "report.json").read_text()))
        except (OSError, ValueError) as error:
            raise ConfigurationError(f"{run}: no readable report.json ({error})") from None
    text = side_by_side(reports)
    if args.output:
        write_atomically(args.output, text)
    print(text, end="")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    # A shell starts background jobs with SIGINT ignored, and Python leaves it so: Ctrl-C, or
    # `kill -INT`, must stop a run wherever it was started. SIGTERM stops it the same way.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    argv = list(sys.argv[1:] if argv is None else argv)
    # The defaults are the installed files (the same from any working directory).
    experiment_config = Path(get_package_share_directory("lfd_experiment")) / "config"
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--runs", type=Path, default=Path("runs"), help="where runs are kept")
    common.add_argument("--parameters", type=Path, default=installed_config("lfd.yaml"))
    common.add_argument("--initial-conditions", type=Path, default=installed_config("initial_conditions.csv"))
    common.add_argument("--conditions", type=_count, default=0,
                        help="use only the first N conditions of each set (a short run)")
    common.add_argument("--name", help="run name (default: date, time and mode)")
    common.add_argument("--methods-file", type=Path, default=experiment_config / "methods.yaml")
    common.add_argument("--teachers-file", type=Path, default=experiment_config / "teachers.yaml")
    one = argparse.ArgumentParser(add_help=False)
    one.add_argument("--method", default="paper", help="the method (config/methods.yaml)")
    one.add_argument("--teacher", default="default", help="the teacher profile (config/teachers.yaml)")
    many = argparse.ArgumentParser(add_help=False)
    many.add_argument("--seeds", type=int, nargs="+", required=True)
    many.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                      help="runs at once on this machine (default: its cores)")
    many.add_argument("--scheduler", help="run on this Dask scheduler (tcp://host:port) instead")
    parser = argparse.ArgumentParser(prog="experiment", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", parents=[common, one], help="one run of the protocol")
    run.add_argument("--mode", choices=("ros", "headless"), default="ros")
    run.add_argument("--seed", type=int, help="draw new condition sets and round order with this seed")
    run.add_argument("--no-bag", action="store_true", help="ros mode: do not record")
    run.add_argument("--separate", action="store_true",
                     help="ros mode: each node in a process of its own (default: two processes of "
                          "several nodes, `composed`)")
    run.set_defaults(handler=command_run)
    sweep = commands.add_parser("sweep", parents=[common, one, many], help="headless runs over seeds")
    sweep.set_defaults(handler=command_sweep, no_bag=True, mode="headless", seed=None, separate=False)
    compare = commands.add_parser("compare", parents=[common, many],
                                  help="methods and teachers side by side over seeds, headless")
    compare.add_argument("--methods", nargs="+", help="default: every method of the methods file")
    compare.add_argument("--teachers", nargs="+", help="default: every teacher profile")
    compare.set_defaults(handler=command_compare, no_bag=True, mode="headless", seed=None,
                         separate=False)
    report = commands.add_parser("report", help="the figures of a run, again")
    report.add_argument("run", type=Path, help="the run's directory")
    report.add_argument("--bag", type=Path, help="read the episodes from this bag instead")
    report.set_defaults(handler=command_report)
    shown = commands.add_parser("side-by-side", help="runs' figures in columns, as Markdown")
    shown.add_argument("runs_shown", type=Path, nargs="+", metavar="RUN", help="run directories")
    shown.add_argument("-o", "--output", type=Path, help="also write the table to this file")
    shown.set_defaults(handler=command_side_by_side)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return args.handler(args)
    except (ConfigurationError, PoolError) as error:
        print(f"experiment: {error}", file=sys.stderr)
        return 2
    except (OSError, ValueError, GraphError) as error:  # files, parameters, bags, nodes
        print(f"experiment {args.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # before a run began (a run keeps what it did and returns)
        print("experiment: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
