"""Demonstrations from topics: commands paired with steps whatever the arrival order, held
commands, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lfd_learner.command import Command, Limits
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.memory import OMEGA, V

DT = 0.04
STEP_NS = 40_000_000
STAMPS = [1_000_000_000 + i * STEP_NS for i in range(4)]
END_NS = STAMPS[-1] + STEP_NS  # the episode's last state, on which nobody acts
# Each within one period's acceleration of the one before, and of rest.
COMMANDS = [Command(0.1, 0.2), Command(0.05, 0.1), Command(0.1, -0.1), Command(0.08, 0.0)]


def observation(i: int) -> np.ndarray:
    return np.arange(6, dtype=float) + 10 * i


def deltas(commands: list[Command]) -> np.ndarray:
    """The (delta omega, delta v) of each command after the one before, from rest."""
    previous = Command(0.0, 0.0)
    rows = []
    for command in commands:
        row = np.zeros(2)
        row[OMEGA], row[V] = command.omega - previous.omega, command.v - previous.v
        rows.append(row)
        previous = command
    return np.array(rows)


def recorder(from_first_command: bool = True) -> DemonstrationRecorder:
    return DemonstrationRecorder(Limits(), DT, from_first_command)


def test_every_arrival_order_gives_the_same_trajectory() -> None:
    events = [("observation", i) for i in range(4)] + [("command", i) for i in range(4)]
    rng = np.random.default_rng(0)
    orders = [events, events[::-1], *(list(rng.permutation(events)) for _ in range(30))]
    for order in orders:
        demo = recorder()
        for kind, i in order:
            i = int(i)
            if kind == "observation":
                demo.add_observation(STAMPS[i], observation(i))
            else:
                demo.add_command(STAMPS[i], COMMANDS[i])
        trajectory = demo.trajectory(END_NS)
        np.testing.assert_array_equal(trajectory.observations, [observation(i) for i in range(4)])
        np.testing.assert_allclose(trajectory.actions, deltas(COMMANDS), atol=1e-15)


def test_a_command_belongs_to_the_latest_step_not_after_it() -> None:
    demo = recorder()
    for i in range(4):
        demo.add_observation(STAMPS[i], observation(i))
    demo.add_command(STAMPS[0] + 1, COMMANDS[0])  # received just after step 0 (plain Twist)
    demo.add_command(STAMPS[2] - 1, COMMANDS[1])  # still step 1
    demo.add_command(STAMPS[2], COMMANDS[2])
    demo.add_command(STAMPS[3] + STEP_NS - 1, COMMANDS[3])
    np.testing.assert_allclose(demo.trajectory(END_NS).actions, deltas(COMMANDS), atol=1e-15)


def test_the_last_command_of_a_step_counts() -> None:
    demo = recorder()
    demo.add_observation(STAMPS[0], observation(0))
    demo.add_command(STAMPS[0] + 5, Command(0.1, 0.0))
    demo.add_command(STAMPS[0], Command(0.0, 0.1))  # earlier stamp, later arrival: superseded
    demo.add_command(STAMPS[0] + 5, Command(0.05, 0.05))  # same stamp, later arrival: wins
    np.testing.assert_allclose(demo.trajectory(END_NS).actions, deltas([Command(0.05, 0.05)]))


def test_a_step_without_a_command_holds_the_one_before() -> None:
    demo = recorder()
    for i in range(4):
        demo.add_observation(STAMPS[i], observation(i))
    demo.add_command(STAMPS[0], COMMANDS[0])
    demo.add_command(STAMPS[3], COMMANDS[3])
    assert demo.missing_commands(END_NS) == 2
    held = [COMMANDS[0], COMMANDS[0], COMMANDS[0], COMMANDS[3]]
    np.testing.assert_allclose(demo.trajectory(END_NS).actions, deltas(held), atol=1e-15)


def test_steps_before_the_first_command_are_at_rest() -> None:
    demo = recorder(from_first_command=False)
    for i in range(3):
        demo.add_observation(STAMPS[i], observation(i))
    demo.add_command(STAMPS[0] - 1, Command(1.0, 1.0))  # before the first step: not this episode's
    demo.add_command(STAMPS[2], COMMANDS[2])
    assert demo.missing_commands(END_NS) == 2
    actions = demo.trajectory(END_NS).actions
    np.testing.assert_allclose(actions, deltas([Command(0.0, 0.0)] * 2 + [COMMANDS[2]]), atol=1e-15)


def test_a_reaction_delay_is_not_demonstrated() -> None:
    """The steps before the first non-zero command (a person reacting) are left out; the deltas
    of the rest are those of the whole demonstration, from rest."""
    stamps = [STAMPS[0] + i * STEP_NS for i in range(6)]
    commands = [Command(0.0, 0.0)] * 3 + COMMANDS[:3]  # a stop key, then driving from step 3
    for from_first_command, kept in ((True, [3, 4, 5]), (False, [0, 1, 2, 3, 4, 5])):
        demo = recorder(from_first_command)
        for i in range(6):
            demo.add_observation(stamps[i], observation(i))
        for i in (1, 3, 4, 5):
            demo.add_command(stamps[i], commands[i])
        trajectory = demo.trajectory(stamps[5] + 1)
        np.testing.assert_array_equal(trajectory.observations, [observation(i) for i in kept])
        np.testing.assert_allclose(trajectory.actions, deltas(commands)[-len(kept):], atol=1e-15)

    never = recorder()
    never.add_observation(STAMPS[0], observation(0))
    never.add_command(STAMPS[0], Command(0.0, 0.0))
    assert len(never.trajectory(END_NS)) == 0


def test_only_steps_before_the_end_are_taken() -> None:
    demo = recorder()
    for i in range(4):
        demo.add_observation(STAMPS[i], observation(i))
        demo.add_command(STAMPS[i], COMMANDS[i])
    demo.add_observation(END_NS, observation(4))
    assert demo.steps_before(END_NS) == 4
    assert demo.missing_commands(END_NS) == 0
    assert len(demo.trajectory(END_NS)) == 4
    assert len(demo.trajectory(STAMPS[2])) == 2


def test_commands_are_limited_and_the_deltas_replay_to_the_limited_commands() -> None:
    limits = Limits()
    demo = DemonstrationRecorder(limits, DT)
    wanted = [Command(5.0, -10.0), Command(5.0, -10.0), Command(-5.0, 10.0), Command(0.0, 0.0)]
    for i, command in enumerate(wanted):
        demo.add_observation(STAMPS[i], observation(i))
        demo.add_command(STAMPS[i], command)
    actions = demo.trajectory(END_NS).actions
    dv, dw = limits.v_dot_max * DT, limits.omega_dot_max * DT
    # Each step changes the command by at most one period's acceleration.
    np.testing.assert_allclose(actions[:, V], [dv, dv, -dv, -dv], atol=1e-15)
    np.testing.assert_allclose(actions[:, OMEGA], [-dw, -dw, dw, dw], atol=1e-15)
    # Replayed from rest, the deltas give the commands the base was held to.
    np.testing.assert_allclose(np.cumsum(actions[:, V]), [dv, 2 * dv, dv, 0.0], atol=1e-15)
    np.testing.assert_allclose(np.cumsum(actions[:, OMEGA]), [-dw, -2 * dw, -dw, 0.0], atol=1e-15)


def test_speeds_beyond_the_limits_are_recorded_at_the_limits() -> None:
    demo = DemonstrationRecorder(Limits(), dt=10.0)  # long periods: only the speed limits bind
    demo.add_observation(STAMPS[0], observation(0))
    demo.add_command(STAMPS[0], Command(9.0, -9.0))
    np.testing.assert_allclose(demo.trajectory(END_NS).actions, [[-3.0, 2.0]])


@pytest.mark.parametrize("command", [Command(math.nan, 0.0), Command(0.0, -math.inf)])
def test_a_command_that_is_not_finite_is_ignored(command: Command) -> None:
    demo = recorder()
    demo.add_observation(STAMPS[0], observation(0))
    assert demo.add_command(STAMPS[0], COMMANDS[0])
    assert not demo.add_command(STAMPS[0] + 1, command)
    np.testing.assert_allclose(demo.trajectory(END_NS).actions, deltas(COMMANDS[:1]))


def test_no_steps_give_an_empty_trajectory() -> None:
    demo = recorder()
    demo.add_command(STAMPS[0], COMMANDS[0])
    trajectory = demo.trajectory(END_NS)
    assert trajectory.observations.shape == (0, 6)
    assert trajectory.actions.shape == (0, 2)


def test_a_repeated_observation_replaces_the_earlier_one() -> None:
    demo = recorder(from_first_command=False)
    demo.add_observation(STAMPS[0], observation(0))
    demo.add_observation(STAMPS[0], observation(1))
    np.testing.assert_array_equal(demo.trajectory(END_NS).observations, [observation(1)])
