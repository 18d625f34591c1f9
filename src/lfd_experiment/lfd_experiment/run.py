"""One run of the protocol into its directory (run_directory.py): the parameter file of its
configuration (a method and a teacher profile, methods.py), its condition sets, the graph
(through ROS in lockstep, or headless), the report. `experiment run` runs one; `experiment
compare` and `sweep` run many headless, in a pool (pool.py), each through run_task.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lfd_critic.auto_critic import AutoCritic, AutoCriticConfig
from lfd_critic.episode import EpisodeRecord
from lfd_learner.atomic_file import write_atomically
from lfd_learner.memory import Memory
from lfd_learner.memory_file import load_memory, save_memory
from lfd_learner.parameter_file import node_parameters
from lfd_sim.oracle import Oracle, OracleConfig, run_oracle
from lfd_sim.world import InitialCondition, Outcome, World, WorldConfig

from lfd_experiment.examples import draw_examples
from lfd_experiment.headless import HeadlessGraph
from lfd_experiment.methods import Configuration
from lfd_experiment.metrics import EpisodeSummary, IncompleteRun, Results, percent, summarize
from lfd_experiment.prediction import RepeatPrediction
from lfd_experiment.protocol import Graph, Progress, ProtocolConfig, run_protocol
from lfd_experiment.report import write_report
from lfd_experiment.run_directory import EpisodeLog, write_parameters
from lfd_sim import initial_conditions


@dataclass(frozen=True)
class RunSpec:
    """What one run is: its configuration, the condition sets and the graph it runs on."""

    parameters: Path  # the parameter file the configuration's overrides apply to
    configuration: Configuration
    initial_conditions: Path  # the stored sets, used when seed is None
    seed: int | None = None  # draw new condition sets and round order with this seed
    conditions: int = 0  # only the first N conditions of each set (0: all)
    mode: str = "headless"  # or "ros"
    record: bool = True  # ros: record a bag
    separate: bool = False  # ros: each node in a process of its own (ros_graph.py)


@dataclass(frozen=True)
class RunResult:
    results: Results
    memory_size: int  # datapoints in the final memory
    wall_time_s: float  # the episode loop's
    cpu_time_s: float  # the episode loop's, of this process (ros: not the nodes')


def condition_sets(spec: RunSpec, world: WorldConfig, directory: Path) -> dict[str, list[InitialCondition]]:
    """The sets the run uses, written into its directory (the simulator node reads them there)."""
    target = directory / "initial_conditions.csv"
    if spec.seed is None:
        text = spec.initial_conditions.read_text()
    else:
        sets = initial_conditions.generate(world, spec.seed)
        text = initial_conditions.to_csv(sets, f"Generated for this run with seed {spec.seed}")
    target.write_text(text)
    sets = initial_conditions.load(target)
    if spec.conditions:
        sets = {name: conditions[: spec.conditions] for name, conditions in sets.items()}
    return sets


def run_parameters(spec: RunSpec, directory: Path) -> Path:
    """The run's parameter file: the configuration's, with the run's files (absolute: a relative
    path in a parameter file is taken relative to the file), lockstep and sim time."""
    directory = directory.resolve()
    path = directory / "parameters.yaml"
    sim_time: dict[str, Any] = {"use_sim_time": True}
    overrides: dict[str, dict[str, Any]] = {
        section: dict(values) for section, values in spec.configuration.overrides.items()}
    run_values: dict[str, dict[str, Any]] = {
        "/**": {"stamped_cmd": True},
        "simulator": {"clock_mode": "lockstep",
                      "initial_conditions": str(directory / "initial_conditions.csv")},
        "teacher": sim_time,
        "learner": {**sim_time, "memory_file": str(directory / "memory.npz")},
        "critic": {**sim_time, "critique_log": str(directory / "critiques.jsonl"),
                   "episode_dir": str(directory / "episodes")},
        "recorder": sim_time,
    }
    for section, values in run_values.items():
        overrides.setdefault(section, {}).update(values)
    write_parameters(spec.parameters, path, overrides,
                     f"method {spec.configuration.method}, teacher {spec.configuration.teacher}")
    return path


def run_once(spec: RunSpec, directory: Path, progress: Progress | None = None) -> RunResult | None:
    """Run the protocol into directory; None if it did not finish (report.md says why)."""
    parameters = run_parameters(spec, directory)
    world = WorldConfig.from_parameters(node_parameters(parameters, "simulator"))
    sets = condition_sets(spec, world, directory)
    config = ProtocolConfig(seed=spec.seed if spec.seed is not None else ProtocolConfig.seed)
    log = EpisodeLog(directory / "episodes.jsonl")
    episodes: list[EpisodeSummary] = []
    records: dict[int, EpisodeRecord] = {}  # the critique executions, for the Fig. 6 examples

    def on_episode(episode: EpisodeSummary, record: EpisodeRecord | None) -> None:
        episodes.append(episode)
        log.append(episode)
        if record is not None:
            records[record.episode_id] = record

    ros_graph = headless = None
    if spec.mode == "ros":
        from lfd_experiment.ros_graph import RosGraph

        ros_graph = RosGraph(directory, parameters, record=spec.record, separate=spec.separate)
        graph: Graph = ros_graph

        def memory() -> Memory:  # the learner's file, which it writes before it answers
            return load_memory(directory / "memory.npz")
    else:
        graph = (headless_graph := HeadlessGraph(parameters))
        headless = headless_graph

        def memory() -> Memory:
            return headless_graph.memory
    critic_config = AutoCriticConfig.from_parameters(node_parameters(parameters, "auto_critic"))
    critic = AutoCritic(critic_config, world,
                        RepeatPrediction(parameters, memory) if critic_config.operators else None)
    started, cpu = time.monotonic(), time.process_time()
    interrupted = False
    try:
        run_protocol(graph, sets, critic, config, progress, on_episode)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: keeping what was done", file=sys.stderr)
    finally:
        log.close()
        if ros_graph is not None:
            ros_graph.close()
        elif headless is not None:
            save_memory(headless.memory, directory / "memory.npz")
    wall, cpu = time.monotonic() - started, time.process_time() - cpu
    memory_file = directory / "memory.npz"
    memory_size = len(load_memory(memory_file)) if memory_file.exists() else 0
    run_info = {"name": directory.name, "mode": spec.mode, "method": spec.configuration.method,
                "teacher": spec.configuration.teacher, "seed": config.seed,
                "conditions": {name: len(sets[name]) for name in sets}, "episodes": len(episodes),
                "memory_size": memory_size, "wall_time_s": round(wall, 1),
                "cpu_time_s": round(cpu, 1), "interrupted": interrupted}
    try:
        results = summarize(episodes, config.test_every)
    except IncompleteRun as error:
        write_atomically(directory / "report.md", f"# Run {directory.name}: incomplete\n\n{error}\n\n"
                         f"{len(episodes)} episodes ran; they are in episodes.jsonl.\n")
        return None
    draw_examples(episodes, records, critic, directory / "examples")
    write_report(directory, results, run_info)
    return RunResult(results, memory_size, wall, cpu)


def run_task(spec: RunSpec, directory: Path) -> RunResult:
    """One run of a study, in a pool's worker: into directory, which it creates.

    Raises:
        IncompleteRun: the run did not finish.
    """
    directory.mkdir(parents=True)
    result = run_once(spec, directory)
    if result is None:
        reason = (directory / "report.md").read_text().splitlines()[2]
        raise IncompleteRun(f"the run did not finish: {reason}")
    return result


def oracle_task(spec: RunSpec, directory: Path) -> dict[str, float]:
    """The oracle (lfd_sim/oracle.py) on the run's I_critiq and I_test: percent success by set;
    each condition's outcome and steps in directory/oracle.json."""
    directory.mkdir(parents=True)
    world_config = WorldConfig.from_parameters(node_parameters(spec.parameters, "simulator"))
    oracle = Oracle(OracleConfig.from_parameters(node_parameters(spec.parameters, "oracle")), world_config)
    sets = condition_sets(spec, world_config, directory)
    world = World(world_config)
    outcomes = {name: [run_oracle(world, oracle, initial) for initial in sets[name]]
                for name in ("critiq", "test")}
    write_atomically(directory / "oracle.json", json.dumps(
        {name: [{"index": i, "outcome": outcome.name.lower(), "steps": steps}
                for i, (outcome, steps) in enumerate(runs)] for name, runs in outcomes.items()}, indent=1))
    return {name: percent(sum(outcome is Outcome.SUCCESS for outcome, _ in runs), len(runs))
            for name, runs in outcomes.items()}
