"""The paper's figures (Tables 2-6, Fig. 7 and 8) from the sequence of episodes a run executed.

Everything is derived from what each episode's events say (phase, initial condition, outcome,
duration), in the order the episodes ran, so that a recording gives the same figures as the run
that made it. The protocol (protocol.py) runs, in this order:

    train     phase train on I_train (the teacher demonstrates)
    teacher   phase teacher on I_critiq and I_test (the teacher alone)
    initial   phase test on I_critiq (the initial memory, no critique)
    rounds    for each condition of I_critiq in turn, a critique round: phase critique
              executions of that condition, the first one and its repeats after each critique;
              phase test on I_test before the first round and after every 20 rounds
    final     phase test on I_critiq (the final memory)

Definitions:
    success             outcome SUCCESS
    critiqued round     a round with more than one execution (each critique is followed by a
                        repeat, section 6.4); repeats = executions - 1
    pre / post          success of a round's first execution / of the execution right after
                        its first critique (the first one again if it was not critiqued), Table 6
    effective critique  a critiqued round whose last execution succeeds (Fig. 8)
    lengths             mean duration (s) over the conditions where the teacher, the initial
                        and the final memory all succeed (Table 4: "scenarios in which both
                        learner and teacher are initially successful", and the final memory
                        must succeed for its length to exist)
    improvement         (final - initial) / initial successes, (final - teacher) / teacher
                        (Table 3); length reduction (initial - final) / initial and
                        (teacher - final) / teacher (Table 5)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from lfd_sim.world import Outcome

from lfd_experiment.errors import LfdExperimentError

PAPER: dict[str, Any] = {
    "success": {"critiq": {"initial": 55.00, "final": 71.67, "teacher": 61.67},
                "test": {"initial": 56.00, "final": 70.00, "teacher": 62.00}},
    "improvement": {"critiq": {"over_self": 30.31, "over_teacher": 16.22},
                    "test": {"over_self": 25.00, "over_teacher": 12.90}},
    "length": {"critiq": {"initial": 2.94, "final": 2.03, "teacher": 2.97},
               "test": {"initial": 2.73, "final": 1.96, "teacher": 2.87}},
    "length_reduction": {"critiq": {"over_self": 44.94, "over_teacher": 31.59},
                         "test": {"over_self": 27.98, "over_teacher": 31.71}},
    "pre_post": [(65.00, 80.00), (60.00, 75.00), (50.00, 55.00), (50.00, 60.00), (65.00, 90.00),
                 (75.00, 85.00)],
    "pre_post_average": (60.83, 74.17),
    "critiqued_rounds": 36,
    "rounds": 120,
    "mean_repeats": 2.61,
}


@dataclass(frozen=True)
class EpisodeSummary:
    """What the figures need of one episode (all of it is in its END event)."""

    episode_id: int
    phase: str
    set: str
    index: int
    outcome: int
    duration: float  # s

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.SUCCESS


@dataclass(frozen=True)
class Round:
    index: int  # condition of I_critiq
    executions: tuple[EpisodeSummary, ...]

    @property
    def critiqued(self) -> bool:
        return len(self.executions) > 1

    @property
    def repeats(self) -> int:
        return len(self.executions) - 1

    @property
    def pre(self) -> bool:
        return self.executions[0].success

    @property
    def post(self) -> bool:
        return self.executions[1 if self.critiqued else 0].success

    @property
    def effective(self) -> bool:
        return self.critiqued and self.executions[-1].success


def _starts_round(previous: EpisodeSummary | None, episode: EpisodeSummary) -> bool:
    """A critique execution that is not the repeat of the one right before it."""
    return episode.phase == "critique" and not (
        previous is not None and previous.phase == "critique" and previous.index == episode.index)


def rounds_of(episodes: Sequence[EpisodeSummary]) -> list[Round]:
    """The critique rounds: runs of consecutive critique executions of one condition."""
    rounds: list[list[EpisodeSummary]] = []
    previous = None
    for episode in episodes:
        if _starts_round(previous, episode):
            rounds.append([episode])
        elif episode.phase == "critique":
            rounds[-1].append(episode)
        previous = episode
    return [Round(executions[0].index, tuple(executions)) for executions in rounds]


def _blocks(episodes: Sequence[EpisodeSummary], phase: str, set_name: str) -> list[list[EpisodeSummary]]:
    """Consecutive runs of episodes of one phase on one set, in order."""
    blocks: list[list[EpisodeSummary]] = []
    previous = None
    for episode in episodes:
        here = episode.phase == phase and episode.set == set_name
        if here:
            if previous is not True:
                blocks.append([])
            blocks[-1].append(episode)
        previous = here
    return blocks


def percent(count: int, total: int) -> float:
    return 100.0 * count / total if total else math.nan


def _rate(block: Sequence[EpisodeSummary]) -> float:
    return percent(sum(e.success for e in block), len(block))


def _improvement(new: float, old: float) -> float:
    return 100.0 * (new - old) / old if old else math.nan


def _reduction(new: float, old: float) -> float:
    return 100.0 * (old - new) / old if old else math.nan


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values) if values else math.nan


@dataclass(frozen=True)
class SetResults:
    """Tables 2-5 for one condition set."""

    conditions: int
    success: dict[str, float]  # initial, final, teacher: percent
    improvement: dict[str, float]  # over_self, over_teacher: percent
    length: dict[str, float]  # initial, final, teacher: s
    length_conditions: int
    length_reduction: dict[str, float]  # over_self, over_teacher: percent


@dataclass(frozen=True)
class Results:
    sets: dict[str, SetResults]
    test_curve: list[tuple[int, float]]  # (rounds done, percent success on I_test)
    teacher_test: float
    rounds: int
    critiqued_rounds: int
    mean_repeats: float  # over critiqued rounds
    pre_post: list[tuple[str, float, float]]  # ("1-20", pre %, post %)
    pre_post_average: tuple[float, float]
    effective_curve: list[tuple[int, int, int]]  # (round, effective so far, critiqued so far)

    def targets(self) -> dict[str, bool]:
        """Issue 6's targets, on I_test: met or not."""
        test = self.sets["test"]
        return {
            "critique improves the learner": test.success["final"] > test.success["initial"],
            "the final learner beats the teacher": test.success["final"] > test.success["teacher"],
            "executions get shorter after critique": test.length_reduction["over_self"] > 0.0,
        }

    def to_dict(self) -> dict:
        return {**asdict(self), "targets": self.targets()}


def _set_results(initial: list[EpisodeSummary], final: list[EpisodeSummary],
                 teacher: list[EpisodeSummary]) -> SetResults:
    by_index = [{e.index: e for e in block} for block in (initial, final, teacher)]
    common = sorted(set.intersection(*[{i for i, e in b.items() if e.success} for b in by_index]))
    counts = [sum(e.success for e in block) for block in (initial, final, teacher)]
    lengths = [_mean([b[i].duration for i in common]) for b in by_index]
    return SetResults(
        conditions=len(initial),
        success=dict(zip(("initial", "final", "teacher"),
                         (_rate(block) for block in (initial, final, teacher)), strict=True)),
        improvement={"over_self": _improvement(counts[1], counts[0]),
                     "over_teacher": _improvement(counts[1], counts[2])},
        length=dict(zip(("initial", "final", "teacher"), lengths, strict=True)),
        length_conditions=len(common),
        length_reduction={"over_self": _reduction(lengths[1], lengths[0]),
                          "over_teacher": _reduction(lengths[1], lengths[2])},
    )


class IncompleteRun(LfdExperimentError, ValueError):
    """The episodes do not contain every part of the protocol."""


def summarize(episodes: Sequence[EpisodeSummary], test_every: int = 20) -> Results:
    """The figures of a complete run.

    Raises:
        IncompleteRun: a part of the protocol is missing (e.g. a run stopped early).
    """
    tests = _blocks(episodes, "test", "test")
    critiq_tests = _blocks(episodes, "test", "critiq")
    teacher = {name: [e for e in episodes if e.phase == "teacher" and e.set == name]
               for name in ("critiq", "test")}
    if not tests or len(critiq_tests) < 2 or not all(teacher.values()):
        raise IncompleteRun("the run lacks test blocks or teacher episodes: did it finish?")
    rounds = rounds_of(episodes)
    curve, started, previous = [], 0, None
    test_starts = {block[0].episode_id: block for block in tests}
    for episode in episodes:
        started += _starts_round(previous, episode)
        if episode.episode_id in test_starts:
            curve.append((started, _rate(test_starts[episode.episode_id])))
        previous = episode
    critiqued = [r for r in rounds if r.critiqued]
    groups = [rounds[i:i + test_every] for i in range(0, len(rounds), test_every)]
    pre_post = [(f"{i * test_every + 1}-{i * test_every + len(group)}",
                 percent(sum(r.pre for r in group), len(group)),
                 percent(sum(r.post for r in group), len(group))) for i, group in enumerate(groups)]
    effective_curve, effective, so_far = [], 0, 0
    for n, r in enumerate(rounds, 1):
        so_far += r.critiqued
        effective += r.effective
        effective_curve.append((n, effective, so_far))
    return Results(
        sets={
            "critiq": _set_results(critiq_tests[0], critiq_tests[-1], teacher["critiq"]),
            "test": _set_results(tests[0], tests[-1], teacher["test"]),
        },
        test_curve=curve,
        teacher_test=_rate(teacher["test"]),
        rounds=len(rounds),
        critiqued_rounds=len(critiqued),
        mean_repeats=_mean([r.repeats for r in critiqued]),
        pre_post=pre_post,
        pre_post_average=(percent(sum(r.pre for r in rounds), len(rounds)),
                          percent(sum(r.post for r in rounds), len(rounds))),
        effective_curve=effective_curve,
    )
