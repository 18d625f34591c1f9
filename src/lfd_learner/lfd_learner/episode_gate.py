"""Episode following: which episode a controller node is in, what it does there, and which of
its inputs belong to it (controller_node.py is the ROS adapter around it).

The node acts in the episodes whose phase is one of drive_phases (Role.DRIVE) or record_phases
(Role.RECORD), on the inputs stamped from the episode's start to its end. Inputs that arrive
before the START event of their episode wait for it (at most `pending` of them), so the first
step of an episode never runs on the last one's state, whatever order the topics arrive in:
inputs stamped after the current episode's end, and, before an episode's first step, inputs
stamped more than input_timeout after its start (an episode's first step is its start state)
wait as belonging to a later episode. The latter is what a node that joins a running graph
sees: the history of episode events (transient local) comes in while the current inputs
already arrive. Not following episodes, the node acts whenever it gets inputs.

A person demonstrating makes the node record instead of drive, in an episode of any phase or,
not following episodes, at any time.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from lfd_learner.inputs import Inputs

OUTCOME_NONE = 0  # lfd_msgs/EpisodeEvent.OUTCOME_NONE


class Role(enum.Enum):
    IDLE = "idle"
    DRIVE = "drive"
    RECORD = "record"


@dataclass
class Episode:
    """The episode the node knows of, from its START (and END) events."""

    episode_id: int
    phase: str
    role: Role
    start_ns: int
    end_ns: int | None = None
    outcome: int = OUTCOME_NONE
    steps: int = 0
    begun: bool = False  # its first step (its start state) was taken


class EpisodeGate:
    def __init__(self, drive_phases: Sequence[str], record_phases: Sequence[str],
                 input_timeout_ns: int, *, follow: bool = True, pending: int = 1000) -> None:
        self.drive_phases = tuple(drive_phases)
        self.record_phases = tuple(record_phases)
        self.input_timeout_ns = input_timeout_ns
        self.follow = follow
        self.episode: Episode | None = None
        self._pending: deque[Inputs] = deque(maxlen=pending)

    def role_of(self, phase: str) -> Role:
        if phase in self.drive_phases:
            return Role.DRIVE
        if phase in self.record_phases:
            return Role.RECORD
        return Role.IDLE

    # Events -------------------------------------------------------------------------------

    def on_start(self, episode_id: int, phase: str, start_ns: int) -> tuple[Episode, list[Inputs]]:
        """A START event: the new current episode, and the waiting inputs stamped from its
        start, in arrival order, to admit() now (the others are dropped)."""
        self.episode = Episode(episode_id, phase, self.role_of(phase), start_ns)
        pending = [inputs for inputs in self._pending if inputs.stamp_ns >= start_ns]
        self._pending.clear()
        return self.episode, pending

    def on_end(self, episode_id: int, end_ns: int, outcome: int, steps: int) -> Episode | None:
        """An END event: the current episode, now ended, if it is the one; else None."""
        episode = self.episode
        if episode is None or episode.episode_id != episode_id:
            return None
        episode.end_ns, episode.outcome, episode.steps = end_ns, outcome, steps
        return episode

    # Inputs -------------------------------------------------------------------------------

    def admit(self, inputs: Inputs, demonstrating: bool = False) -> tuple[Role, Episode | None]:
        """What the node does with these inputs, and in which episode (None: not following
        episodes). Inputs of no current episode wait (module docstring): Role.IDLE."""
        if not self.follow:
            return (Role.RECORD if demonstrating else Role.DRIVE), None
        episode = self.episode
        if (episode is None or inputs.stamp_ns < episode.start_ns
                or (episode.end_ns is not None and inputs.stamp_ns > episode.end_ns)
                or (not episode.begun and inputs.stamp_ns - episode.start_ns > self.input_timeout_ns)):
            self._pending.append(inputs)
            return Role.IDLE, None
        episode.begun = True
        return (Role.RECORD if demonstrating else episode.role), episode

    def active_role(self, demonstrating: bool = False) -> Role | None:
        """What the node does now: drive or record in a running episode (always, when not
        following episodes), or nothing (None)."""
        if not self.follow:
            return Role.RECORD if demonstrating else Role.DRIVE
        episode = self.episode
        if episode is None or episode.end_ns is not None:
            return None
        if demonstrating:
            return Role.RECORD
        return None if episode.role is Role.IDLE else episode.role
