"""Demonstrations captured from the topics: the teacher's commands paired with the learner's own
observations, giving one trajectory of the training set TR (paper section 3).

Whatever publishes the commands is the teacher: the teacher node, or a person with a teleop.
A command belongs to the step whose stamp is the latest not after the command's stamp (with
TwistStamped, the stamp the sender gave it; with plain Twist, the time it was received), so
the order in which steps and commands arrive does not matter. When a step gets several
commands, the last one counts, as it is the one the base held; a step with none holds the
command before it. The deltas are those of the commands kept within the base's limits exactly as
the learner's own commands are (command.limit_command), so replaying them from rest reproduces
the limited commands; the trajectory also keeps each step's command as the demonstrator sent it
(before the limits where the demonstrator sends it so, as a person's teleop and the teacher node
do), which a learner of commands (policy.py, actions "command") learns from.

The same class builds trajectories live in the learner node and offline from recorded bags.
"""

from __future__ import annotations

import bisect

import numpy as np

from lfd_learner.command import STOP, Command, Limits, limit_command
from lfd_learner.memory import OMEGA, Trajectory, V


class DemonstrationRecorder:
    """Collects one demonstration's steps and commands."""

    def __init__(self, limits: Limits, dt: float, from_first_command: bool = True) -> None:
        self.limits = limits
        self.dt = dt
        self.from_first_command = from_first_command
        self._steps: dict[int, np.ndarray] = {}
        self._commands: list[tuple[int, int, Command]] = []  # (stamp, arrival, command)

    def add_observation(self, stamp_ns: int, observation: np.ndarray) -> None:
        """A step's observation."""
        self._steps[stamp_ns] = np.asarray(observation, dtype=np.float64)

    def add_command(self, stamp_ns: int, command: Command) -> bool:
        """The teacher's command; False (and ignored) if it is not finite."""
        if not command.is_finite():
            return False
        self._commands.append((stamp_ns, len(self._commands), command))
        return True

    def _steps_before(self, end_ns: int) -> tuple[list[int], list[Command | None]]:
        """The stamps of the steps before end_ns, and the command of each (None: none of its
        own). A command stamped at or after end_ns answers the last state, on which nobody acts,
        and belongs to no step."""
        stamps = sorted(stamp for stamp in self._steps if stamp < end_ns)
        by_step: list[Command | None] = [None] * len(stamps)
        for stamp, _, command in sorted(self._commands, key=lambda item: item[:2]):
            i = bisect.bisect_right(stamps, stamp) - 1
            if i >= 0 and stamp < end_ns:
                by_step[i] = command
        return stamps, by_step

    def steps_before(self, end_ns: int) -> int:
        return len(self._steps_before(end_ns)[0])

    def missing_commands(self, end_ns: int) -> int:
        """How many steps before end_ns have no command of their own yet."""
        return sum(command is None for command in self._steps_before(end_ns)[1])

    def trajectory(self, end_ns: int) -> Trajectory:
        """The demonstration as (observation, delta command) pairs, over the steps stamped
        before end_ns (the episode's last state, on which nobody acts), from the first with a
        non-zero command if from_first_command (none if there is none)."""
        stamps, commands = self._steps_before(end_ns)
        if self.from_first_command:
            first = next((i for i, c in enumerate(commands) if c is not None and c != STOP),
                         len(commands))
            stamps, commands = stamps[first:], commands[first:]
        previous = held = STOP
        actions, sent = [], []
        for command in commands:
            held = command if command is not None else held
            limited = limit_command(held, previous, self.limits, self.dt)
            action = np.zeros(2)
            action[OMEGA] = limited.omega - previous.omega
            action[V] = limited.v - previous.v
            actions.append(action)
            sent.append((held.omega, held.v))
            previous = limited
        observations = [self._steps[stamp] for stamp in stamps]
        return Trajectory(np.array(observations).reshape(-1, 6), np.array(actions).reshape(-1, 2),
                          np.array(sent).reshape(-1, 2))
