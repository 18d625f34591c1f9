"""The paper's figures from a sequence of episodes (lfd_experiment.metrics), on sequences
built by hand, and the protocol's order of episodes (lfd_experiment.protocol)."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest
from conftest import CONFIG
from critic_records import simulate
from lfd_critic.auto_critic import AutoCritic, AutoCriticConfig
from lfd_experiment.examples import best_rounds, draw_examples
from lfd_experiment.headless import HeadlessGraph
from lfd_experiment.metrics import EpisodeSummary, IncompleteRun, rounds_of, summarize
from lfd_experiment.protocol import ProtocolConfig, planned_episodes, run_protocol
from lfd_learner.command import Command
from lfd_learner.parameter_file import node_parameters
from lfd_sim.world import InitialCondition

from lfd_experiment import cli
from lfd_sim import initial_conditions

SUCCESS, OUT = 1, 2


class Sequence:
    """Episodes in the order a run executes them, with ids counted up."""

    def __init__(self) -> None:
        self.episodes: list[EpisodeSummary] = []

    def add(self, phase: str, set_name: str, index: int, success: bool, duration: float = 2.0) -> None:
        self.episodes.append(EpisodeSummary(len(self.episodes) + 1, phase, set_name, index,
                                            SUCCESS if success else OUT, duration))

    def block(self, phase: str, set_name: str, successes: list[bool],
              durations: list[float] | None = None) -> None:
        for i, success in enumerate(successes):
            self.add(phase, set_name, i, success, durations[i] if durations else 2.0)


def a_run() -> Sequence:
    """4 conditions per set, test_every 2: rounds 0 and 1, then 2 and 3."""
    run = Sequence()
    run.block("train", "train", [True] * 4)
    run.block("teacher", "critiq", [True, True, False, True], [2.0, 3.0, 1.0, 2.0])
    run.block("teacher", "test", [True, False, True, True], [2.0, 1.0, 2.0, 4.0])
    run.block("test", "critiq", [False, True, False, True], [1.0, 4.0, 1.0, 2.0])  # initial M
    run.block("test", "test", [True, False, False, True], [3.0, 1.0, 1.0, 4.0])  # round 0
    run.add("critique", "critiq", 2, False)  # round 1: critiqued twice, then a success
    run.add("critique", "critiq", 2, False)
    run.add("critique", "critiq", 2, True)
    run.add("critique", "critiq", 0, True)  # round 2: not critiqued
    run.block("test", "test", [True, True, False, True], [2.0, 2.0, 1.0, 3.0])  # after 2 rounds
    run.add("critique", "critiq", 1, False)  # round 3: critiqued once, still failing
    run.add("critique", "critiq", 1, False)
    run.add("critique", "critiq", 3, True)  # round 4
    run.block("test", "test", [True, True, True, True], [2.0, 2.0, 1.0, 2.0])  # final, after 4
    run.block("test", "critiq", [True, True, True, True], [1.0, 2.0, 1.0, 1.0])  # final M
    return run


def test_rounds_are_runs_of_critique_executions_of_one_condition() -> None:
    rounds = rounds_of(a_run().episodes)
    assert [(r.index, len(r.executions)) for r in rounds] == [(2, 3), (0, 1), (1, 2), (3, 1)]
    assert [r.critiqued for r in rounds] == [True, False, True, False]
    assert [r.repeats for r in rounds] == [2, 0, 1, 0]
    assert [r.pre for r in rounds] == [False, True, False, True]
    assert [r.post for r in rounds] == [False, True, False, True]  # right after the first critique
    assert [r.effective for r in rounds] == [True, False, False, False]


def test_a_repeat_is_not_confused_with_the_next_round_after_a_checkpoint() -> None:
    run = Sequence()
    run.add("critique", "critiq", 5, True)
    run.block("test", "test", [True])
    run.add("critique", "critiq", 5, True)  # the same condition again is a new round
    assert len(rounds_of(run.episodes)) == 2


def test_the_tables_by_hand() -> None:
    results = summarize(a_run().episodes, test_every=2)
    test = results.sets["test"]
    assert test.success == {"initial": 50.0, "final": 100.0, "teacher": 75.0}
    assert test.improvement == {"over_self": 100.0, "over_teacher": pytest.approx(100 / 3)}
    # conditions where teacher, initial and final all succeed on I_test: 0 and 3
    assert test.length_conditions == 2
    assert test.length == {"initial": 3.5, "final": 2.0, "teacher": 3.0}
    assert test.length_reduction == {"over_self": pytest.approx(100 * 1.5 / 3.5),
                                     "over_teacher": pytest.approx(100 / 3)}
    critiq = results.sets["critiq"]
    assert critiq.success == {"initial": 50.0, "final": 100.0, "teacher": 75.0}
    assert critiq.length_conditions == 2  # conditions 1 and 3
    assert critiq.length == {"initial": 3.0, "final": 1.5, "teacher": 2.5}
    assert results.test_curve == [(0, 50.0), (2, 75.0), (4, 100.0)]
    assert results.teacher_test == 75.0
    assert (results.rounds, results.critiqued_rounds, results.mean_repeats) == (4, 2, 1.5)
    assert results.pre_post == [("1-2", 50.0, 50.0), ("3-4", 50.0, 50.0)]
    assert results.pre_post_average == (50.0, 50.0)
    assert results.effective_curve == [(1, 1, 1), (2, 1, 1), (3, 1, 2), (4, 1, 2)]
    assert results.targets() == {"critique improves the learner": True,
                                 "the final learner beats the teacher": True,
                                 "executions get shorter after critique": True}


def test_no_common_success_gives_no_length() -> None:
    run = a_run()
    run.episodes = [e if e.phase != "teacher" else EpisodeSummary(
        e.episode_id, e.phase, e.set, e.index, OUT, e.duration) for e in run.episodes]
    results = summarize(run.episodes, test_every=2)
    assert results.sets["test"].length_conditions == 0
    assert math.isnan(results.sets["test"].length["final"])
    assert math.isnan(results.sets["test"].improvement["over_teacher"])
    assert not results.targets()["executions get shorter after critique"]
    assert results.targets()["the final learner beats the teacher"]  # 100 % against 0 %


def test_a_final_test_no_better_than_the_first_misses_the_targets() -> None:
    run = a_run()
    first_test = [e for e in run.episodes if (e.phase, e.set) == ("test", "test")][:4]
    run.block("test", "test", [e.success for e in first_test], [e.duration for e in first_test])
    run.block("test", "critiq", [True] * 4)
    targets = summarize(run.episodes, test_every=2).targets()
    assert targets == dict.fromkeys(targets, False)


def test_an_unfinished_run_is_refused() -> None:
    episodes = a_run().episodes
    with pytest.raises(IncompleteRun):
        summarize(episodes[:20], test_every=2)


def test_the_protocol_runs_the_episodes_in_the_order_the_figures_are_read_from() -> None:
    parameters = CONFIG / "lfd.yaml"
    graph = HeadlessGraph(parameters)
    sets = {name: conditions[:3] for name, conditions
            in initial_conditions.load(CONFIG / "initial_conditions.csv").items()}
    critic = AutoCritic(AutoCriticConfig.from_parameters(node_parameters(parameters, "auto_critic")),
                        graph.config)
    config = ProtocolConfig(test_every=2)
    episodes = run_protocol(graph, sets, critic, config)
    phases = [(e.phase, e.set) for e in episodes]
    head = [("train", "train")] * 3 + [("teacher", "critiq")] * 3 + [("teacher", "test")] * 3 \
        + [("test", "critiq")] * 3 + [("test", "test")] * 3
    assert phases[:15] == head
    assert phases[-6:] == [("test", "test")] * 3 + [("test", "critiq")] * 3
    rounds = rounds_of(episodes)
    assert sorted(r.index for r in rounds) == [0, 1, 2]  # every condition of I_critiq once
    assert all(r.repeats <= critic.config.max_repeats for r in rounds)
    assert len(episodes) == planned_episodes(sets, config) + sum(r.repeats for r in rounds)
    assert [e.episode_id for e in episodes] == list(range(1, len(episodes) + 1))
    train_steps = sum(round(e.duration / graph.config.dt) for e in episodes if e.phase == "train")
    assert len(graph.memory) == train_steps  # one datapoint per demonstrated step
    summarize(episodes, config.test_every)  # complete


def test_the_stored_parameters_are_what_the_headless_graph_reads() -> None:
    parameters: Path = CONFIG / "lfd.yaml"
    graph = HeadlessGraph(parameters)
    simulator = node_parameters(parameters, "simulator")
    assert graph.config.dt == 1.0 / simulator["control_rate"]
    assert graph.teacher_phases == ["train", "teacher"]
    assert (graph.learner_phases, graph.record_phases) == (("critique", "test"), ("train",))


def test_the_fig6_examples_are_the_critiqued_rounds_that_improved_most(tmp_path: Path) -> None:
    run = a_run()  # round 1 turns a failure into a success; round 3 stays a failure
    run.add("critique", "critiq", 7, True, 3.0)  # round 5: shorter by 0.5 s
    run.add("critique", "critiq", 7, True, 2.5)
    run.add("critique", "critiq", 8, True, 2.0)  # round 6: longer after critique
    run.add("critique", "critiq", 8, True, 2.4)
    chosen = best_rounds(run.episodes, 3)
    assert [(number, r.index) for number, r in chosen] == [(1, 2), (5, 7)]
    assert best_rounds(run.episodes, 1) == chosen[:1]

    # Drawn from the executions' records: the first and the last of each chosen round.
    world = HeadlessGraph(CONFIG / "lfd.yaml").config
    critic = AutoCritic(AutoCriticConfig(), world)
    initial = InitialCondition(2.5, 1.0, -0.5, 0.0)
    records = {e.episode_id: simulate(initial, [Command(1.0, 0.0)] * 40, episode_id=e.episode_id)
               for e in run.episodes if e.phase == "critique"}
    drawn = draw_examples(run.episodes, records, critic, tmp_path / "examples", count=2)
    assert [p.name for p in drawn] == ["round_1_before.png", "round_1_after.png",
                                       "round_5_before.png", "round_5_after.png"]
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in drawn)
    assert draw_examples(run.episodes[:20], records, critic, tmp_path / "none") == []
    assert not (tmp_path / "none").exists()


def test_a_sweep_gives_the_mean_and_spread_of_its_seeds_runs(tmp_path: Path) -> None:
    assert cli.main(["sweep", "--seeds", "1", "2", "--conditions", "4", "--runs", str(tmp_path),
                     "--name", "sweep"]) == 0
    sweep = json.loads((tmp_path / "sweep" / "sweep.json").read_text())
    runs = [json.loads((tmp_path / "sweep" / "paper/default" / f"seed-{seed}" / "report.json").read_text())
            ["results"] for seed in (1, 2)]
    assert (sweep["method"], sweep["teacher"]) == ("paper", "default")
    tables = [key for key in sweep["figures"] if key.count(".") == 2]
    assert len(tables) == 20
    for key in tables:
        table, name, column = key.split(".")
        values = [r["sets"][name][table][column] for r in runs]
        figure = sweep["figures"][key]
        assert figure["values"] == {"1": values[0], "2": values[1]} or math.isnan(values[0] + values[1])
        assert figure["mean"] == pytest.approx(statistics.fmean(values), nan_ok=True)
        assert figure["sd"] == pytest.approx(statistics.stdev(values), nan_ok=True)
    assert sweep["targets_met"] == {target: sum(r["targets"][target] for r in runs)
                                    for target in runs[0]["targets"]}
