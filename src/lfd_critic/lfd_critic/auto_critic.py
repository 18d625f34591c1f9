"""An automated critic for unattended runs, standing in for the human teacher of section 6.

The paper's teacher critiqued by interception success and efficiency, flagging where the
execution began to 'go wrong' and what was not 'smart' (a loop, Fig. 6), in chunks of typically
20-30 points (section 4.2); they stopped repeating an execution once it was satisfactory or
infeasible for the robot (section 6.4). Here those judgements are explicit rules on the
episode's states, each a function of its own with its thresholds in AutoCriticConfig.

Steps. State k is the k-th of the K + 1 states; motion step k goes from state k to state k + 1
(k = 0 .. K - 1). A rule finds the motion steps where something goes wrong; the decisions to
blame come lead_steps earlier, since a command moves the robot only from the step after next
(lfd_sim/dynamics.py): a finding over motion steps [a, b) flags decisions [a - lead, b - lead),
clipped to the episode.

Rules (each reports the motion step it starts at, its onset):
    growth  the robot-ball distance grows at each of at least growth_steps consecutive steps, by
            growth_min in all, while the ball is still reachable: flags chunk_steps from the onset
    loop    the robot's heading turns in one direction by loop_turn or more: the tightest such
            stretch, widened while the turning goes on (faster than loop_turn_rate): flags the
            loop
    stall   the robot neither drives (speed below stall_speed) nor turns (below
            stall_turn_rate) for stall_steps or more: flags the stall
    bounds  for bounds_steps consecutive steps the robot travels towards the bounds, would leave
            them within bounds_horizon s at its speed, and the ball is farther than the bounds
            ahead: flags chunk_steps from the onset
    failure an episode that failed with none of the above: flags the chunk_steps up to the point
            of no return, the last state from which the ball was still within reach (below);
            when that point comes before chunk_steps, the first chunk_steps (past the point, all
            of a shorter episode)

Advice (beyond the paper; operators configured): for a verdict with flagged ranges the critic
predicts the repeat under each of its operators (the Prediction it is given runs the learner's
own memory and policy in the pure World: it knows the world's exact dynamics, the ball's motion
and the learner, which a person watching does not) and attaches the one under which the repeat
intercepts soonest, over the whole execution or over the flagged ranges; with none that
intercepts, the ranges go without an operator (Eq. 3). A repeat that followed advice and
intercepts satisfies it: the advice was taken. With advise_successes > 0 it also advises an
execution it is satisfied with when, under an operator over the whole execution, the repeat is
predicted to intercept that fraction sooner (the paper's teacher critiqued successes for their
efficiency too, section 6.4).

Verdict:
    satisfied  the robot intercepted the ball and no rule found anything (success and efficient)
    give up    the episode failed and, from the earliest onset (where it went wrong), the ball
               was out of reach: even accelerating at the limit to top speed in a straight line
               the robot could not have come within success_distance of the ball before the ball
               leaves the bounds (recorded, then extrapolated with Eq. 7-8) or the time limit
               passes; or it failed with nothing found and was never within reach. Also an
               aborted episode. Giving up after max_repeats repetitions of an initial condition
               is the caller's: it counts them.
    otherwise  the flagged ranges, all labelled bad (g = 0); the good parts are left unlabelled,
               since Eq. 3 leaves a datapoint of a good step as it is
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Protocol

import numpy as np
from lfd_learner.operators import Advice
from lfd_sim.dynamics import BallState, step_ball
from lfd_sim.initial_conditions import reach
from lfd_sim.world import Outcome, WorldConfig

from lfd_critic.episode import EpisodeRecord
from lfd_critic.ranges import CritiqueRange


@dataclass(frozen=True)
class AutoCriticConfig:
    """The rules' thresholds (config/lfd.yaml, section auto_critic). Steps at 25 Hz."""

    chunk_steps: int = 25  # section 4.2: chunks of typically 20-30 points
    lead_steps: int = 1  # a command moves the robot from the step after next (dynamics.py)
    growth_steps: int = 10  # 0.4 s of growing distance is sustained
    growth_min: float = 0.1  # m of growth over the stretch
    loop_turn: float = 1.5 * math.pi  # rad: a direct interception turns at most about pi
    loop_turn_rate: float = 1.0  # rad/s: the loop goes on while the robot turns this fast
    stall_steps: int = 13  # about 0.5 s
    stall_speed: float = 0.05  # m/s
    stall_turn_rate: float = 0.1  # rad/s
    bounds_horizon: float = 0.75  # s to the bounds at the current speed
    bounds_steps: int = 3
    max_repeats: int = 5  # for the caller; section 6.4: 2.61 repeats per critiqued execution
    # Advice (beyond the paper): the operators the critic may attach, as "name:strength"; none:
    # the paper's critique. It attaches the one under which its prediction of the repeat
    # intercepts soonest, over the whole execution (operator_over "execution") or the flagged
    # ranges ("flagged"); a repeat that followed advice and intercepts satisfies it.
    operators: tuple[str, ...] = ()
    operator_over: str = "execution"
    # Advise a satisfying execution too when an operator is predicted to make it this fraction
    # shorter; 0: never.
    advise_successes: float = 0.0
    # Approve (origin approved) an execution it is satisfied with that followed a critique.
    approve: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                continue
            zero_allowed = f.name in ("lead_steps", "advise_successes")
            in_range = value >= 0 if zero_allowed else value > 0
            if not (math.isfinite(value) and in_range):
                raise ValueError(f"auto critic parameter {f.name} must be finite and "
                                 f"{'>= 0' if zero_allowed else '> 0'}, got {value!r}")
        if self.advise_successes >= 1:
            raise ValueError(f"auto critic parameter advise_successes must be below 1 (a fraction of "
                             f"the execution's duration), got {self.advise_successes!r}")
        if self.operator_over not in ("execution", "flagged"):
            raise ValueError(f"auto critic parameter operator_over must be execution or flagged, "
                             f"got {self.operator_over!r}")
        object.__setattr__(self, "operators", tuple(self.operators))
        self.advice()  # refuses unknown operators and strengths out of range

    def advice(self) -> tuple[Advice, ...]:
        return tuple(Advice.parse(text) for text in self.operators)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> AutoCriticConfig:
        """From parameters by name (config/lfd.yaml's auto_critic section); others are defaults."""
        return cls(**{f.name: type(f.default)(parameters[f.name])  # type: ignore[misc]
                      for f in fields(cls) if f.name in parameters})


@dataclass(frozen=True)
class Finding:
    """Something a rule found over motion steps [first, stop); first is its onset."""

    rule: str
    first: int
    stop: int
    reason: str


@dataclass(frozen=True)
class Assessment:
    satisfied: bool
    give_up: bool
    ranges: tuple[CritiqueRange, ...]  # to flag (empty when satisfied or giving up)
    reason: str


@dataclass(frozen=True)
class Motion:
    """What the rules look at, from the record's states."""

    times: np.ndarray  # (K+1,) s from the start
    distance: np.ndarray  # (K+1,) robot-ball distance
    heading: np.ndarray  # (K+1,) unwrapped robot heading
    step: np.ndarray  # (K, 2) robot displacement of each motion step
    speed: np.ndarray  # (K,) m/s
    turn_rate: np.ndarray  # (K,) rad/s, signed (CCW positive)

    @classmethod
    def of(cls, record: EpisodeRecord) -> Motion:
        robot = record.robot
        times = record.times
        dt = np.diff(times)
        step = np.diff(robot[:, :2], axis=0)
        heading = np.unwrap(robot[:, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(dt > 0, np.linalg.norm(step, axis=1) / dt, 0.0)
            turn_rate = np.where(dt > 0, np.diff(heading) / dt, 0.0)
        return cls(times, np.linalg.norm(record.ball - robot[:, :2], axis=1), heading, step, speed, turn_rate)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs [first, stop) of True in a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def ball_in_bounds(record: EpisodeRecord, world: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """The ball's times and positions while it is in the bounds and the time limit has not
    passed: the recorded ones, then Eq. 7-8 from its last recorded velocity."""
    times, balls = list(record.times), [tuple(b) for b in record.ball]
    if len(balls) > 1 and world.bounds.contains(*balls[-1]):
        velocity = (record.ball[-1] - record.ball[-2]) / (times[-1] - times[-2]) * world.alpha
        ball = BallState(*balls[-1], *velocity)
        while times[-1] + world.dt <= world.time_limit + 1e-9:
            ball = step_ball(ball, world.alpha, world.dt)
            times.append(times[-1] + world.dt)
            balls.append((ball.x, ball.y))
            if not world.bounds.contains(ball.x, ball.y):
                break
    inside = [world.bounds.contains(*b) for b in balls]
    stop = inside.index(False) if False in inside else len(balls)
    return np.array(times[:stop]), np.array(balls[:stop]).reshape(-1, 2)


def _reachable(record: EpisodeRecord, state: int, world: WorldConfig,
               ball: tuple[np.ndarray, np.ndarray]) -> bool:
    ball_times, balls = ball[0][state:], ball[1][state:]
    if len(balls) == 0:
        return False
    robot, times = record.robot[:, :2], record.times
    other = state + 1 if state < len(times) - 1 else state - 1
    gap = abs(times[other] - times[state])
    speed = float(np.linalg.norm(robot[other] - robot[state]) / gap) if gap > 0 else 0.0
    t_running = min(speed, world.limits.v_max) / world.limits.v_dot_max  # as if from rest this long ago
    drives = np.vectorize(lambda t: reach(t_running + t, world) - reach(t_running, world))
    gaps = np.linalg.norm(balls - robot[state], axis=1) - world.success_distance
    return bool((gaps <= drives(ball_times - times[state])).any())


def reachable(record: EpisodeRecord, state: int, world: WorldConfig) -> bool:
    """Could the robot, from state `state` and its speed there, driving straight at the limits
    of Table 1 (and facing the right way), come within success_distance of the ball while the
    ball is in the bounds and the time limit has not passed (ball_in_bounds)?"""
    return _reachable(record, state, world, ball_in_bounds(record, world))


def last_reachable(record: EpisodeRecord, world: WorldConfig) -> int | None:
    """The last state from which the ball was reachable (the point of no return); None if it
    never was."""
    ball = ball_in_bounds(record, world)
    return next((k for k in range(record.steps, -1, -1) if _reachable(record, k, world, ball)), None)


# Rules ------------------------------------------------------------------------------------

def find_growth(record: EpisodeRecord, motion: Motion, config: AutoCriticConfig,
                world: WorldConfig) -> list[Finding]:
    findings = []
    for first, stop in runs(np.diff(motion.distance) > 0.0):
        growth = motion.distance[stop] - motion.distance[first]
        if stop - first >= config.growth_steps and growth >= config.growth_min \
                and reachable(record, first, world):
            findings.append(Finding(
                "growth", first, first + config.chunk_steps,
                f"the distance to the ball grew by {growth:.2f} m over "
                f"{motion.times[stop] - motion.times[first]:.2f} s from t={motion.times[first]:.2f} s"))
    return findings


def find_loop(motion: Motion, config: AutoCriticConfig) -> Finding | None:
    heading = motion.heading
    for width in range(1, len(heading)):
        turns = heading[width:] - heading[:-width]
        over = np.flatnonzero(np.abs(turns) >= config.loop_turn)
        if len(over):
            first = int(over[0])
            stop = first + width
            rate = motion.turn_rate * np.sign(turns[first])  # turning in the loop's direction
            while first > 0 and rate[first - 1] > config.loop_turn_rate:
                first -= 1
            while stop < len(rate) and rate[stop] > config.loop_turn_rate:
                stop += 1
            total = abs(heading[stop] - heading[first])
            return Finding("loop", first, stop,
                           f"a loop: the robot turned {math.degrees(total):.0f} degrees from "
                           f"t={motion.times[first]:.2f} s to {motion.times[stop]:.2f} s")
    return None


def find_stalls(motion: Motion, config: AutoCriticConfig) -> list[Finding]:
    still = (motion.speed < config.stall_speed) & (np.abs(motion.turn_rate) < config.stall_turn_rate)
    return [Finding("stall", first, stop,
                    f"a stall: the robot stood still from t={motion.times[first]:.2f} s to "
                    f"{motion.times[stop]:.2f} s")
            for first, stop in runs(still) if stop - first >= config.stall_steps]


def bounds_ahead(position: np.ndarray, direction: np.ndarray, world: WorldConfig) -> float:
    """Distance from position along the unit direction to where it leaves the bounds."""
    b = world.bounds
    exits = []
    for axis, (low, high) in enumerate(((b.x_min, b.x_max), (b.y_min, b.y_max))):
        if direction[axis] > 0:
            exits.append((high - position[axis]) / direction[axis])
        elif direction[axis] < 0:
            exits.append((low - position[axis]) / direction[axis])
    return max(0.0, min(exits)) if exits else math.inf


def find_bounds(record: EpisodeRecord, motion: Motion, config: AutoCriticConfig,
                world: WorldConfig) -> Finding | None:
    towards = np.zeros(len(motion.speed), dtype=bool)
    ahead = np.full(len(motion.speed), math.inf)
    for k, (step, speed) in enumerate(zip(motion.step, motion.speed, strict=True)):
        if speed < config.stall_speed:
            continue
        ahead[k] = bounds_ahead(record.robot[k, :2], step / np.linalg.norm(step), world)
        towards[k] = (ahead[k] / speed < config.bounds_horizon
                      and motion.distance[k] > ahead[k] + world.success_distance)
    for first, stop in runs(towards):
        if stop - first >= config.bounds_steps:
            return Finding("bounds", first, first + config.chunk_steps,
                           f"heading out of bounds: at t={motion.times[first]:.2f} s the robot was "
                           f"{ahead[first]:.2f} m from the bounds, the ball "
                           f"{motion.distance[first]:.2f} m away")
    return None


def find_failure(record: EpisodeRecord, config: AutoCriticConfig, world: WorldConfig) -> Finding | None:
    """The chunk before the point of no return; None if the ball was never within reach."""
    last = last_reachable(record, world)
    if last is None:
        return None
    stop = min(record.steps, max(last, config.chunk_steps))
    first = max(0, stop - config.chunk_steps)
    return Finding("failure", first, stop,
                   f"{record.outcome.name.lower().replace('_', ' ')} with no loop, stall, growing "
                   f"distance or heading out of bounds: the ball was last within reach at "
                   f"t={record.times[last]:.2f} s")


# The critic -------------------------------------------------------------------------------

class Prediction(Protocol):
    """What the repeat of a critiqued execution would do after this critique: its outcome and
    duration (s). The critic's stand-in for watching the repeat (lfd_experiment/prediction.py)."""

    def __call__(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> tuple[Outcome, float]: ...


class AutoCritic:
    def __init__(self, config: AutoCriticConfig, world: WorldConfig,
                 predict: Prediction | None = None) -> None:
        self.config = config
        self.world = world
        self.predict = predict

    def findings(self, record: EpisodeRecord) -> list[Finding]:
        """What every rule finds, by onset; the failure rule only when nothing else is found."""
        if record.steps == 0:
            return []
        motion = Motion.of(record)
        findings = [*find_growth(record, motion, self.config, self.world), *find_stalls(motion, self.config)]
        findings += [f for f in (find_loop(motion, self.config),
                                 find_bounds(record, motion, self.config, self.world)) if f is not None]
        if not findings and record.outcome is not Outcome.SUCCESS:
            failure = find_failure(record, self.config, self.world)
            findings += [failure] if failure is not None else []
        return sorted(findings, key=lambda f: f.first)

    def assess(self, record: EpisodeRecord, advised: bool = False) -> Assessment:
        """The verdict on an execution; advised: it is the repeat after a critique with advice."""
        if advised and record.outcome is Outcome.SUCCESS:
            return Assessment(True, False, (), f"the advice was taken: intercepted in "
                                               f"{record.duration:.2f} s")
        assessment = self._judge(record)
        if assessment.give_up or not self.config.operators:
            return assessment
        if not assessment.satisfied:
            best = self._best_advice(record, assessment.ranges, math.inf)
            if best is None:
                return assessment
            return replace(assessment, ranges=best[1], reason=f"{assessment.reason}; {best[2]} "
                           f"predicted to intercept in {best[0]:.2f} s")
        if advised or not self.config.advise_successes:
            return assessment
        sooner = (1.0 - self.config.advise_successes) * record.duration
        best = self._best_advice(record, (CritiqueRange(0.0, record.duration, 0.0),), sooner)
        if best is None:
            return assessment
        return Assessment(False, False, best[1], f"{assessment.reason}; {best[2]} predicted to "
                          f"intercept in {best[0]:.2f} s")

    def _best_advice(self, record: EpisodeRecord, ranges: tuple[CritiqueRange, ...],
                     within: float) -> tuple[float, tuple[CritiqueRange, ...], Advice] | None:
        """The operator under which the predicted repeat intercepts soonest and before `within`
        s, with the ranges it goes on: the whole execution or the given ranges (operator_over);
        None if none does."""
        if self.predict is None:
            raise ValueError("the automated critic needs a prediction of the repeat to choose operators")
        best: tuple[float, tuple[CritiqueRange, ...], Advice] | None = None
        for advice in self.config.advice():
            if self.config.operator_over == "execution":
                advised: tuple[CritiqueRange, ...] = (CritiqueRange(0.0, record.duration, 0.0, advice),)
            else:
                advised = tuple(replace(r, advice=advice) for r in ranges)
            outcome, duration = self.predict(record, advised)
            if outcome is Outcome.SUCCESS and duration < within and (best is None or duration < best[0]):
                best = (duration, advised, advice)
        return best

    def _judge(self, record: EpisodeRecord) -> Assessment:
        if record.outcome in (Outcome.NONE, Outcome.ABORTED):
            return Assessment(False, True, (), f"the episode was {record.outcome.name.lower()}: "
                                                "nothing to judge")
        findings = self.findings(record)
        success = record.outcome is Outcome.SUCCESS
        if success and not findings:
            return Assessment(True, False, (), f"intercepted in {record.duration:.2f} s without a loop, "
                                               "stall, growing distance or heading out of bounds")
        if not success and not findings:
            return Assessment(False, True, (), "infeasible: the robot could never have reached the ball, "
                              "even at top speed, before it left the bounds or the time ran out")
        onset = findings[0].first
        if not success and not reachable(record, onset, self.world):
            return Assessment(False, True, (), f"infeasible: from t={record.times[onset]:.2f} s, where it "
                              "went wrong, the robot could not reach the ball even at top speed before "
                              "the ball left the bounds or the time ran out")
        reason = "; ".join(f.reason for f in findings)
        return Assessment(False, False, self.ranges(record, findings), reason)

    def ranges(self, record: EpisodeRecord, findings: list[Finding]) -> tuple[CritiqueRange, ...]:
        """The findings' decisions as bad time ranges, overlapping ones merged."""
        lead, steps = self.config.lead_steps, record.steps
        spans = sorted((max(0, f.first - lead), min(steps, f.stop - lead)) for f in findings)
        merged: list[list[int]] = []
        for first, stop in spans:
            if stop <= first:
                continue
            if merged and first <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], stop)
            else:
                merged.append([first, stop])
        times = record.times
        return tuple(CritiqueRange(float(times[first]), float(times[stop]), 0.0) for first, stop in merged)
