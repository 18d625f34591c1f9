"""Episode records for the critic's tests, made without ROS.

    record = simulate(InitialCondition(2.5, 0.0, -0.5, 0.0), [Command(2.0, 0.0)] * 100)
    record = straight_record(steps=50)           # known straight paths, a decision per step

simulate() runs the real world of lfd_sim (Eq. 4-8, Table 1 limits) under scripted commands, so
the records are ones the simulator could have published; straight_record() draws both paths as
straight lines with evenly spaced states, for checks against exact geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from lfd_critic.episode import EpisodeRecord
from lfd_learner.command import Command, Limits
from lfd_learner.controller import Step
from lfd_sim.world import Bounds, InitialCondition, Outcome, World, WorldConfig

WORLD = WorldConfig(dt=0.04, limits=Limits(), alpha=0.99, ball_speed_max=2.5,  # config/lfd.yaml
                    bounds=Bounds(0.0, 5.0, -5.0, 5.0), success_distance=0.3, time_limit=6.0)
DT_NS = 40_000_000
START_NS = 7_000_000_000  # an episode that does not start at 0


def decisions_at(stamps_ns: Sequence[int], commands: Sequence[Command] | None = None) -> tuple[Step, ...]:
    """A learner's decision at each stamp, step k at stamps_ns[k]."""
    return tuple(Step(int(stamp), k, np.full(6, 0.01 * k), commands[k] if commands else Command(1.0, 0.0),
                      (k % 7, k % 5), (0.1, 0.2)) for k, stamp in enumerate(stamps_ns))


def simulate(initial: InitialCondition, commands: Sequence[Command], *, episode_id: int = 1,
             phase: str = "critique", world: WorldConfig = WORLD) -> EpisodeRecord:
    """The episode the commands drive, to its outcome (or the end of the commands: a timeout)."""
    simulator = World(world)
    states = [simulator.reset(initial)]
    outcome = Outcome.TIMEOUT
    for command in commands:
        state, reached = simulator.step(command)
        states.append(state)
        if reached is not Outcome.NONE:
            outcome = reached
            break
    steps = len(states) - 1
    stamps = START_NS + DT_NS * np.arange(steps + 1, dtype=np.int64)
    return EpisodeRecord(
        episode_id=episode_id, phase=phase, initial=initial, outcome=outcome, start_ns=START_NS,
        end_ns=int(stamps[-1]), steps=steps, stamps_ns=stamps,
        robot=np.array([(s.robot.x, s.robot.y, s.robot.theta) for s in states]),
        ball=np.array([(s.ball.x, s.ball.y) for s in states]),
        decisions=decisions_at(stamps[:-1], commands) if phase in ("critique", "test") else (),
    )


Segment = tuple[tuple[float, float], tuple[float, float]]


def straight_record(steps: int = 50, robot: Segment = ((0.5, 0.5), (3.0, 2.0)),
                    ball: Segment = ((4.0, -1.0), (3.2, 1.6)), outcome: Outcome = Outcome.SUCCESS,
                    with_decisions: bool = True) -> EpisodeRecord:
    """Both paths straight from their first point to their last, states evenly spaced."""
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    (r0, r1), (b0, b1) = np.array(robot), np.array(ball)
    robot_xy, ball_xy = r0 + s * (r1 - r0), b0 + s * (b1 - b0)
    heading = np.arctan2(*(r1 - r0)[::-1])
    stamps = START_NS + DT_NS * np.arange(steps + 1, dtype=np.int64)
    return EpisodeRecord(
        episode_id=12, phase="critique", initial=InitialCondition(*b0, 0.0, 0.0, *r0, heading, "critiq", 4),
        outcome=outcome, start_ns=START_NS, end_ns=int(stamps[-1]), steps=steps, stamps_ns=stamps,
        robot=np.column_stack([robot_xy, np.full(steps + 1, heading)]), ball=ball_xy,
        decisions=decisions_at(stamps[:-1]) if with_decisions else (),
    )
