"""The automated critic's rules (lfd_critic/auto_critic.py) on episodes of the real world model
driven by scripted commands."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from critic_records import WORLD, simulate
from lfd_critic.auto_critic import (
    AutoCritic,
    AutoCriticConfig,
    Motion,
    find_bounds,
    find_growth,
    find_loop,
    find_stalls,
    last_reachable,
    reachable,
)
from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange
from lfd_learner.command import Command
from lfd_learner.operators import Advice
from lfd_sim.world import InitialCondition, Outcome

CONFIG = AutoCriticConfig()
CRITIC = AutoCritic(CONFIG, WORLD)
LEAD = CONFIG.lead_steps


def drive(v: float, omega: float, steps: int) -> list[Command]:
    return [Command(v, omega)] * steps


def test_a_clean_interception_satisfies() -> None:
    record = simulate(InitialCondition(2.5, 0.0, -0.5, 0.0), drive(2.0, 0.0, 150))
    assert record.outcome is Outcome.SUCCESS
    assessment = CRITIC.assess(record)
    assert (assessment.satisfied, assessment.give_up, assessment.ranges) == (True, False, ())
    assert "intercepted in 1.20 s" in assessment.reason


def test_a_loop_flags_the_loop() -> None:
    """Ten steps ahead, fifty at full turn (a circle in 2.1 s at 3 rad/s), then straight."""
    record = simulate(InitialCondition(3.0, 0.0, 0.0, 0.0),
                      drive(1.0, 0.0, 10) + drive(1.0, 3.0, 50) + drive(1.5, 0.0, 90))
    loop = find_loop(Motion.of(record), CONFIG)
    assert loop is not None
    # The turning commanded in steps 10-59 shows from two steps later, ramping at omega_dot_max.
    assert 10 <= loop.first <= 16 and 60 <= loop.stop <= 70, loop
    assert "turned 3" in loop.reason  # more than 300 degrees
    ranges = CRITIC.assess(record).ranges
    times = record.times
    assert any(r.start <= times[loop.first - LEAD] and r.end >= times[loop.stop - LEAD] for r in ranges)
    assert all(r.g == 0.0 for r in ranges)


def test_turning_to_face_the_ball_is_no_loop() -> None:
    record = simulate(InitialCondition(0.5, 2.5, 0.0, 0.0), drive(0.0, 3.0, 12) + drive(2.0, 0.0, 100))
    assert record.outcome is Outcome.SUCCESS
    assert find_loop(Motion.of(record), CONFIG) is None


def test_growing_distance_is_flagged_from_where_it_starts() -> None:
    """Straight ahead past a ball that lies still to the left: the distance grows once the robot
    is level with it."""
    record = simulate(InitialCondition(1.5, 1.0, 0.0, 0.0), drive(1.0, 0.0, 150))
    distance = Motion.of(record).distance
    onset = int(np.argmin(distance))  # from here on the distance grows at every step
    assert (np.diff(distance[onset:]) > 0).all()
    (growth,) = find_growth(record, Motion.of(record), CONFIG, WORLD)
    assert growth.first == onset
    ranges = CRITIC.assess(record).ranges
    assert ranges[0].start == pytest.approx(record.times[onset - LEAD])
    assert ranges[0].end == pytest.approx(record.times[onset - LEAD + CONFIG.chunk_steps])


def test_growth_while_the_ball_is_out_of_reach_is_not_flagged() -> None:
    """The same motion away from the ball, once with a ball that stays within reach, once with
    one that leaves the bounds long before the robot could get there."""
    away = drive(1.0, 0.0, 150)
    slow = simulate(InitialCondition(0.2, 0.8, 0.0, 0.3), away)
    fast = simulate(InitialCondition(0.2, 2.0, 0.0, 2.4), away)
    assert reachable(slow, 0, WORLD) and not reachable(fast, 0, WORLD)
    assert find_growth(slow, Motion.of(slow), CONFIG, WORLD)
    assert find_growth(fast, Motion.of(fast), CONFIG, WORLD) == []


def test_an_infeasible_condition_gives_up() -> None:
    """The ball leaves the bounds in 0.2 s, 6 m away from the robot."""
    record = simulate(InitialCondition(4.5, 4.6, 0.0, 2.4), drive(2.0, 0.8, 150))
    assert record.outcome is Outcome.OUT_OF_BOUNDS
    assert not reachable(record, 0, WORLD)
    assessment = CRITIC.assess(record)
    assert (assessment.satisfied, assessment.give_up, assessment.ranges) == (False, True, ())
    assert assessment.reason.startswith("infeasible")


def test_reachability_counts_the_ball_after_the_record() -> None:
    """A ball rolling slowly away from a robot that stopped short of it: in reach later on, by
    the ball's motion beyond the last recorded state (a timeout after 1 s here)."""
    record = simulate(InitialCondition(2.0, 0.0, 0.5, 0.0), drive(0.0, 0.0, 25))
    assert record.outcome is Outcome.TIMEOUT
    assert reachable(record, record.steps, WORLD)
    assert not reachable(record, record.steps, replace(WORLD, time_limit=1.5))


def test_a_long_stall_is_flagged_even_in_a_success() -> None:
    record = simulate(InitialCondition(2.5, 0.0, 0.0, 0.0), drive(0.0, 0.0, 20) + drive(2.0, 0.0, 150))
    assert record.outcome is Outcome.SUCCESS
    (stall,) = find_stalls(Motion.of(record), CONFIG)
    assert (stall.first, stall.stop) == (0, 21)  # the first command moves the robot from step 21
    assessment = CRITIC.assess(record)
    assert not assessment.satisfied and not assessment.give_up
    assert [(r.start, r.end) for r in assessment.ranges] == [(0.0, pytest.approx(20 * 0.04))]


def test_heading_out_of_bounds_is_flagged() -> None:
    """Straight along y = 0 towards x = 5, the ball behind to the left."""
    record = simulate(InitialCondition(0.5, 3.0, 0.0, 0.0), drive(2.0, 0.0, 150))
    finding = find_bounds(record, Motion.of(record), CONFIG, WORLD)
    assert finding is not None
    x = record.robot[finding.first, 0]
    speed = Motion.of(record).speed[finding.first]
    assert (5.0 - x) / speed < CONFIG.bounds_horizon <= (5.0 - record.robot[finding.first - 1, 0]) / speed
    flagged = CRITIC.assess(record).ranges
    assert any(r.start == pytest.approx(record.times[finding.first - LEAD]) for r in flagged)


def test_a_failure_without_a_cause_is_flagged_up_to_the_point_of_no_return() -> None:
    """Too slow: the robot creeps towards a ball that lies still, and the time runs out."""
    world = replace(WORLD, time_limit=3.0)
    record = simulate(InitialCondition(3.0, 0.0, 0.0, 0.0), drive(0.3, 0.0, 50), world=world)
    assert record.outcome is Outcome.TIMEOUT
    last = last_reachable(record, world)
    assert last is not None and 25 <= last < record.steps
    assert reachable(record, last, world) and not reachable(record, last + 1, world)
    critic = AutoCritic(CONFIG, world)
    (finding,) = critic.findings(record)
    assert (finding.rule, finding.first, finding.stop) == ("failure", last - CONFIG.chunk_steps, last)
    assert critic.assess(record).ranges[-1].end == pytest.approx(record.times[last - LEAD])


def test_a_failure_never_within_reach_gives_up() -> None:
    world = replace(WORLD, time_limit=0.4)
    record = simulate(InitialCondition(3.0, 0.0, 0.0, 0.0), drive(2.0, 0.0, 10), world=world)
    assert record.outcome is Outcome.TIMEOUT and last_reachable(record, world) is None
    assessment = AutoCritic(CONFIG, world).assess(record)
    assert assessment.give_up and assessment.reason.startswith("infeasible: the robot could never")


def test_an_aborted_episode_is_not_judged() -> None:
    record = simulate(InitialCondition(2.5, 0.0, -0.5, 0.0), drive(2.0, 0.0, 5))
    record = replace(record, outcome=Outcome.ABORTED)
    assessment = CRITIC.assess(record)
    assert assessment.give_up and assessment.ranges == ()


def test_the_configuration_is_checked_and_read_from_parameters() -> None:
    config = AutoCriticConfig.from_parameters({"chunk_steps": 20, "loop_turn": 3, "unrelated": "x"})
    assert (config.chunk_steps, config.loop_turn, config.growth_steps) == (20, 3.0, 10)
    with pytest.raises(ValueError, match="chunk_steps"):
        AutoCriticConfig(chunk_steps=0)
    with pytest.raises(ValueError, match="loop_turn"):
        AutoCriticConfig(loop_turn=math.nan)
    assert AutoCriticConfig(lead_steps=0).lead_steps == 0


class ScriptedPrediction:
    """The repeat's outcome and duration under each operator, as a table; records what it was
    asked."""

    def __init__(self, table: dict[str, tuple[Outcome, float]]) -> None:
        self.table = table
        self.asked: list[tuple[CritiqueRange, ...]] = []

    def __call__(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> tuple[Outcome, float]:
        self.asked.append(tuple(ranges))
        advice = ranges[0].advice
        return self.table[str(advice)] if advice is not None else (Outcome.TIMEOUT, 9.0)


OPERATORS = ("lead_more:1", "lead_more:2", "lead_more:3")


def advising_critic(table: dict[str, tuple[Outcome, float]],
                    **config: object) -> tuple[AutoCritic, ScriptedPrediction]:
    predict = ScriptedPrediction(table)
    return AutoCritic(AutoCriticConfig(operators=OPERATORS, **config), WORLD, predict), predict  # type: ignore[arg-type]


def stalled_success() -> EpisodeRecord:
    return simulate(InitialCondition(2.5, 0.0, 0.0, 0.0), drive(0.0, 0.0, 20) + drive(2.0, 0.0, 150))


def test_advice_attaches_the_operator_predicted_to_intercept_soonest() -> None:
    record = stalled_success()
    plain = CRITIC.assess(record)
    table = {"lead_more:1": (Outcome.SUCCESS, 1.9), "lead_more:2": (Outcome.SUCCESS, 1.6),
             "lead_more:3": (Outcome.OUT_OF_BOUNDS, 1.0)}
    critic, predict = advising_critic(table)
    assessment = critic.assess(record)
    assert len(predict.asked) == 3 and not assessment.satisfied
    assert assessment.ranges == (CritiqueRange(0.0, record.duration, 0.0, Advice.parse("lead_more:2")),)
    assert assessment.reason == f"{plain.reason}; lead_more:2 predicted to intercept in 1.60 s"
    flagged, _ = advising_critic(table, operator_over="flagged")
    assert flagged.assess(record).ranges == tuple(replace(r, advice=Advice.parse("lead_more:2"))
                                                  for r in plain.ranges)
    nothing_works, _ = advising_critic({name: (Outcome.TIMEOUT, 9.0) for name in OPERATORS})
    assert nothing_works.assess(record) == plain  # Eq. 3 alone


def test_an_advised_repeat_that_intercepts_satisfies_without_a_prediction() -> None:
    critic, predict = advising_critic({})
    assessment = critic.assess(stalled_success(), advised=True)
    assert assessment.satisfied and assessment.reason.startswith("the advice was taken")
    assert predict.asked == []


@pytest.mark.parametrize(("predicted", "advised"), [(0.8, True), (0.9, False)])
def test_a_success_is_advised_only_when_an_operator_makes_it_sooner_by_advise_successes(
        predicted: float, advised: bool) -> None:
    """A clean interception in 1.20 s, advise_successes 0.15: a predicted 0.96 s (20 % sooner)
    is advice over the whole execution, a predicted 1.08 s (10 %) is not."""
    record = simulate(InitialCondition(2.5, 0.0, -0.5, 0.0), drive(2.0, 0.0, 150))
    table = {name: (Outcome.SUCCESS, predicted * record.duration) for name in OPERATORS}
    critic, predict = advising_critic(table, advise_successes=0.15)
    assessment = critic.assess(record)
    assert assessment.satisfied is not advised and len(predict.asked) == 3
    if advised:
        assert assessment.ranges == (CritiqueRange(0.0, record.duration, 0.0, Advice.parse("lead_more:1")),)
        assert "intercepted in 1.20 s" in assessment.reason
        assert "predicted to intercept in 0.96 s" in assessment.reason
    unasked, predict = advising_critic(table)  # advise_successes 0: successes are not advised
    assert unasked.assess(record).satisfied and predict.asked == []


@pytest.mark.parametrize(("config", "message"), [
    ({"advise_successes": 1.0}, "advise_successes must be below 1"),
    ({"advise_successes": -0.1}, "advise_successes must be finite and >= 0"),
    ({"operators": ("lead_harder:1",)}, "unknown operator 'lead_harder'"),
    ({"operator_over": "chunk"}, "operator_over must be execution or flagged"),
])
def test_bad_advice_settings_are_refused(config: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        AutoCriticConfig(**config)  # type: ignore[arg-type]
