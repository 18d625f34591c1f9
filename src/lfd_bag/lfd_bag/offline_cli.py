"""`ros2 run lfd_bag offline {memory,rebuild,evaluate,reindex} ...`: the offline tools of
offline.py on the command line. No ROS graph is needed; bags are read with lfd_bag.bag_reader.

Exit status: 0 done, 1 the bags, files or parameters cannot give what was asked (the reason on
stderr, and no output file written), 2 a usage error.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lfd_learner.atomic_file import write_atomically
from lfd_learner.memory import LOOKUPS, ORIGINS, Memory
from lfd_learner.memory_file import MemoryFileError, load_memory, save_memory
from lfd_learner.parameter_file import installed_config

from lfd_bag.bag_contents import TOPICS, OfflineError, Sync, parse_remaps
from lfd_bag.bag_reader import BagReadError
from lfd_bag.bag_writer import BagError, reindex
from lfd_bag.offline import EvaluatedStep, build_memory, evaluate, read_settings, rebuild_memory

CSV_COLUMNS = ("episode", "phase", "step", "stamp_ns", "recorded_v", "recorded_omega", "policy_v",
               "policy_omega", "datapoints", "distances")

_DESCRIPTION = """\
Offline use of recorded bags (lfd_bag recorder or `ros2 bag record`), with no graph running.

  memory    build a memory M = G(TR) from the demonstrations in bags
  rebuild   rebuild the learner's memory exactly from its demonstrations and critiques
  evaluate  compare, step by step, what a memory's policy would have chosen with what was sent
  reindex   rebuild a bag's metadata.yaml from its MCAP files (after a recorder was killed)
  drop      a memory file without the datapoints of some origins (approved, operator, ...)

Run `offline <command> --help` for the options of each."""


def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                        help="bag directories (or .mcap files), read in the order given")
    common.add_argument("--params", type=Path, default=installed_config("lfd.yaml"), metavar="FILE",
                        help="ROS 2 parameter file with the learner's settings: control_rate, "
                             "v_max, omega_max, v_dot_max, omega_dot_max, lookup, kappa, cap, "
                             "record_phases (default: %(default)s)")
    common.add_argument("--node", default="learner",
                        help="the node whose section (with /**) of --params applies "
                             "(default: %(default)s)")
    common.add_argument("--lookup", choices=sorted(LOOKUPS),
                        help="grouped (the paper's two lookups) or joint; default: the file's")
    common.add_argument("--remap", action="append", default=[], metavar="NAME:=TOPIC",
                        help=f"the bag's topic for one of {', '.join(TOPICS)} (defaults: "
                             "/odom, /ball, ...); repeatable")
    common.add_argument("--input-sync", type=Sync, choices=list(Sync), default=Sync.AUTO,
                        help="how odometry and ball poses make steps: exact (equal stamps), "
                             "latest (newest of each at every control period of log time), "
                             "auto (exact if most odometry has a ball pose of equal stamp; "
                             "default)")

    parser = argparse.ArgumentParser(prog="offline", description=_DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    memory = commands.add_parser(
        "memory", parents=[common], help="build a memory from demonstrations",
        description="Build a memory M = G(TR) from the demonstrations in bags: the episodes of "
                    "the learner's record_phases (train) as the learner records them, or, in a "
                    "bag without lfd/episode (a teleop), the whole bag or each run of it "
                    "(--gap). Commands on cmd_vel belong to steps by their stamp (TwistStamped) "
                    "or their log time (Twist).")
    rebuild = commands.add_parser(
        "rebuild", parents=[common], help="rebuild the learner's memory exactly",
        description="Rebuild the learner's memory byte for byte from bags of its session: its "
                    "demonstrations and, in the order published, every critique on lfd/critique "
                    "applied to the trace of its episode from lfd/decision. Each critique's "
                    "memory revision, and the last lfd/memory status, must come out as the "
                    "learner reported them.")
    for command in (memory, rebuild):
        command.add_argument("-o", "--output", type=Path, required=True, metavar="FILE",
                             help="the memory file to write (atomically)")
        command.add_argument("--start-from", type=Path, metavar="FILE",
                             help="a memory file to add to (the one the learner started from); "
                                  "default: an empty memory")
    evaluation = commands.add_parser(
        "evaluate", parents=[common], help="evaluate a memory on recorded steps",
        description="For every recorded step (of each episode, or each run of a bag without "
                    "episodes), what the memory's policy would have chosen there, given the "
                    "recorded inputs and the driver's previous command (one step at a time), "
                    "next to the command recorded. Writes a CSV and prints the mean absolute "
                    "differences per episode and overall.")
    evaluation.add_argument("--memory", type=Path, required=True, metavar="FILE",
                            help="the memory file to evaluate")
    evaluation.add_argument("-o", "--output", type=Path, required=True, metavar="FILE",
                            help=f"the CSV to write, columns {', '.join(CSV_COLUMNS)}")
    evaluation.add_argument("--phases", nargs="+", default=[], metavar="PHASE",
                            help="evaluate only episodes of these phases (default: all)")
    drop = commands.add_parser(
        "drop", help="drop the datapoints of some origins from a memory file",
        description="Write a memory file without the datapoints of the origins given (each "
                    "datapoint's origin is in the file: demonstration, approved execution, or "
                    "synthesised by an operator); the others keep their m and advice.")
    drop.add_argument("memory", type=Path, metavar="MEMORY", help="the memory file to read")
    drop.add_argument("--origin", nargs="+", choices=ORIGINS, required=True,
                      help="the origins to drop")
    drop.add_argument("-o", "--output", type=Path, required=True, metavar="FILE",
                      help="the memory file to write (atomically)")
    reindex = commands.add_parser(
        "reindex", help="rebuild a bag's metadata.yaml from its MCAP files",
        description="Rebuild each bag directory's metadata.yaml from the MCAP files in it, as "
                    "`ros2 bag reindex` does. A recorder killed mid-run leaves a metadata.yaml "
                    "that can list fewer messages or topics than its MCAP file holds (up to "
                    "one flush_period); readers that go by it, such as rosbags, then miss them.")
    reindex.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bag directories")
    for command in (memory, evaluation):  # a rebuild reads only bags with lfd/episode
        command.add_argument("--gap", type=_seconds, metavar="SECONDS",
                             help="for bags without lfd/episode: split the steps into runs "
                                  "wherever their stamps are more than this apart (default: the "
                                  "whole bag is one run)")
    return parser


def _seconds(text: str) -> float:
    """--gap: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a number of seconds above 0, not {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "reindex":
        return _reindex(args.bags)
    try:
        if args.command == "drop":
            kept = load_memory(args.memory).without([ORIGINS.index(o) for o in args.origin])
            save_memory(kept, args.output)
            print(f"wrote {args.output}: {len(kept)} datapoints; by origin {by_origin(kept)}")
            return 0
        settings = read_settings(args.params, args.node, args.lookup)
        options = {"remap": parse_remaps(args.remap), "sync": args.input_sync, "warn": _warn}
        if args.command == "evaluate":
            steps = evaluate(args.bags, load_memory(args.memory), settings, phases=args.phases,
                             gap=args.gap, **options)
            write_csv(steps, args.output)
            print("\n".join(summary(steps)))
            return 0
        start = load_memory(args.start_from) if args.start_from else None
        if args.command == "memory":
            built = build_memory(args.bags, settings, start=start, gap=args.gap, **options)
        else:
            built = rebuild_memory(args.bags, settings, start=start, **options)
        save_memory(built.memory, args.output)
    except (OfflineError, MemoryFileError, OSError) as error:
        print(f"offline {args.command}: error: {error}", file=sys.stderr)
        return 1
    memory: Memory = built.memory
    ids = ", ".join(str(trajectory) for trajectory, _ in built.demonstrations)
    critiques = f" and {built.critiques} critiques" if args.command == "rebuild" else ""
    print(f"wrote {args.output}: {len(memory)} datapoints ({memory.lookup} lookup, revision "
          f"{memory.revision}) from {len(built.demonstrations)} demonstrations{critiques}; "
          f"trajectory ids {ids}; by origin {by_origin(memory)}")
    return 0


def by_origin(memory: Memory) -> str:
    counts = np.bincount(memory.origin, minlength=len(ORIGINS))
    return ", ".join(f"{n} {name}" for name, n in zip(ORIGINS, counts, strict=True) if n) or "none"


def _reindex(bags: Sequence[Path]) -> int:
    for bag in bags:
        try:
            metadata = reindex(bag)
        except (BagError, BagReadError, OSError) as error:
            print(f"offline reindex: error: {error}", file=sys.stderr)
            return 1
        print(f"wrote {bag / 'metadata.yaml'}: {metadata['message_count']} messages on "
              f"{len(metadata['topics_with_message_count'])} topics")
    return 0


def _warn(message: str) -> None:
    print(f"offline: warning: {message}", file=sys.stderr)


def write_csv(steps: Sequence[EvaluatedStep], path: Path) -> None:
    """The evaluation as CSV, floats as Python writes them (they read back exactly); written to
    a temporary file beside path and renamed over it."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for s in steps:
        writer.writerow((s.episode_id, s.phase, s.step, s.stamp_ns, s.recorded.v, s.recorded.omega,
                         s.policy.v, s.policy.omega, ";".join(map(str, s.datapoints)),
                         ";".join(map(repr, s.distances))))
    write_atomically(Path(path), text.getvalue())


def summary(steps: Sequence[EvaluatedStep]) -> list[str]:
    """Per episode (or run) of each bag and overall: the mean absolute difference between the
    policy's and the recorded commands, and at how many steps they are identical. With more
    than one bag, each line names its bag too."""
    segments: dict[tuple[Path, str], list[EvaluatedStep]] = {}
    for step in steps:
        segments.setdefault((step.bag, step.segment), []).append(step)
    several_bags = len({bag for bag, _ in segments}) > 1
    lines = [_summary_line(f"{bag}: {name}" if several_bags else name, of)
             for (bag, name), of in segments.items()]
    lines.append(_summary_line(f"all {len(segments)}", steps))
    return lines


def _summary_line(name: str, steps: Sequence[EvaluatedStep]) -> str:
    dv = sum(abs(s.policy.v - s.recorded.v) for s in steps) / len(steps)
    domega = sum(abs(s.policy.omega - s.recorded.omega) for s in steps) / len(steps)
    same = sum(s.policy == s.recorded for s in steps)
    return (f"{name}: {len(steps)} steps, mean |v - v_recorded| {dv:.6f} m/s, mean "
            f"|omega - omega_recorded| {domega:.6f} rad/s, identical at {same}")


if __name__ == "__main__":
    sys.exit(main())
