"""The learner's memory M = G(TR) (paper section 4.2): demonstrated observation-action pairs,
each with a scaling factor m per lookup group, initially 1.

Actions are 1-step deltas of the commanded speeds (section 5.1), in the order
(delta_omega_cmd, delta_v_cmd). Section 5.1 splits observations and actions into two groups,
each looked up on its own: (phi, phi_dot, theta_dot) -> delta_omega_cmd and
(d, d_dot, dr_dot) -> delta_v_cmd. The "joint" lookup uses all six observations for both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lfd_learner.observations import OBSERVATION_NAMES

ACTION_NAMES = ("delta_omega_cmd", "delta_v_cmd")
OMEGA, V = range(2)


@dataclass(frozen=True)
class LookupGroup:
    """Observation dimensions that choose the action dimensions, in one nearest-neighbour lookup."""

    name: str
    observation_dims: tuple[int, ...]
    action_dims: tuple[int, ...]


LOOKUPS: dict[str, tuple[LookupGroup, ...]] = {
    "grouped": (
        LookupGroup("omega", (0, 1, 2), (OMEGA,)),
        LookupGroup("v", (3, 4, 5), (V,)),
    ),
    "joint": (LookupGroup("joint", (0, 1, 2, 3, 4, 5), (OMEGA, V)),),
}


ORIGINS = ("demonstration", "approved", "operator")  # where a datapoint came from
DEMONSTRATION, APPROVED, OPERATOR = range(3)
ADVICE_KINDS = 3  # operators.KINDS: lead, turn, speed


@dataclass(frozen=True)
class Trajectory:
    """One trajectory of the memory: the observation at each step, the delta action taken there,
    and the command (omega_cmd, v_cmd) that was sent for it. Without commands, they are what
    the deltas replay to from rest."""

    observations: np.ndarray  # (k, 6)
    actions: np.ndarray  # (k, 2)
    commands: np.ndarray | None = None  # (k, 2)

    def __post_init__(self) -> None:
        if self.observations.shape != (len(self.observations), len(OBSERVATION_NAMES)):
            raise ValueError(f"observations must be (k, 6), got {self.observations.shape}")
        if self.actions.shape != (len(self.observations), len(ACTION_NAMES)):
            raise ValueError(f"actions must be ({len(self.observations)}, 2), got {self.actions.shape}")
        if self.commands is None:
            object.__setattr__(self, "commands", np.cumsum(self.actions, axis=0))
        elif np.shape(self.commands) != self.actions.shape:
            raise ValueError(f"commands must be ({len(self.observations)}, 2), got {np.shape(self.commands)}")

    def __len__(self) -> int:
        return len(self.observations)


def _frozen(array: np.ndarray, dtype: type) -> np.ndarray:
    """A read-only array of its own. One that already is (another Memory's) is shared, not
    copied: a memory that differs only in m keeps the very observations, and so its KD-trees
    (policy.NearestNeighbourPolicy.with_memory)."""
    if (isinstance(array, np.ndarray) and array.dtype == dtype and array.flags.owndata
            and not array.flags.writeable):
        return array
    array = np.array(array, dtype=dtype)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Memory:
    """M: datapoints (observation, action, command, trajectory id, step, origin) with their
    scaling factors m and the advice operators have put on them.

    Arrays are read-only; an update makes a new Memory (with_update), which is what lets a
    refused critique leave M exactly as it was. The memory file keeps every field, so that each
    datapoint's origin can be audited and the advice on it undone.
    """

    lookup: str
    observations: np.ndarray  # (n, 6)
    actions: np.ndarray  # (n, 2) delta_omega_cmd, delta_v_cmd
    trajectory: np.ndarray  # (n,) id of the trajectory each datapoint comes from
    step: np.ndarray  # (n,) index of the datapoint within its trajectory
    m: np.ndarray  # (n, groups) >= 1
    revision: int = 0  # critiques applied
    # Given as None, these three are filled in by __post_init__, so they are arrays once built.
    commands: np.ndarray = None  # type: ignore[assignment]  # (n, 2) omega_cmd, v_cmd sent (default: replayed deltas)
    origin: np.ndarray = None  # type: ignore[assignment]  # (n,) ORIGINS index (default: demonstration)
    # (n, ADVICE_KINDS) signed strength of each kind of operator on the datapoint (default 0):
    # its action counts as its own plus the operator's offset (policy.py, operators.py)
    advice: np.ndarray = None  # type: ignore[assignment]
    _scale: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.lookup not in LOOKUPS:
            raise ValueError(f"unknown lookup {self.lookup!r}; known: {', '.join(LOOKUPS)}")
        n = len(self.observations)
        if np.shape(self.actions) == (n, len(ACTION_NAMES)) and np.shape(self.step) == (n,):
            if self.commands is None:
                object.__setattr__(self, "commands", _replayed(self.actions, self.step))
            if self.origin is None:
                object.__setattr__(self, "origin", np.zeros(n, np.uint8))
            if self.advice is None:
                object.__setattr__(self, "advice", np.zeros((n, ADVICE_KINDS)))
        shapes = {
            "observations": (np.shape(self.observations), (n, len(OBSERVATION_NAMES))),
            "actions": (np.shape(self.actions), (n, len(ACTION_NAMES))),
            "trajectory": (np.shape(self.trajectory), (n,)),
            "step": (np.shape(self.step), (n,)),
            "m": (np.shape(self.m), (n, len(LOOKUPS[self.lookup]))),
            "commands": (np.shape(self.commands), (n, len(ACTION_NAMES))),
            "origin": (np.shape(self.origin), (n,)),
            "advice": (np.shape(self.advice), (n, ADVICE_KINDS)),
        }
        for name, (shape, expected) in shapes.items():
            if shape != expected:
                raise ValueError(f"memory {name} has shape {shape}, expected {expected}")
        for name, dtype in FIELDS.items():
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype))
        if not all(np.isfinite(getattr(self, name)).all()
                   for name in ("observations", "actions", "commands", "advice")):
            raise ValueError("memory observations, actions, commands and advice must be finite")
        if np.any(self.origin >= len(ORIGINS)):
            raise ValueError(f"memory origin must be one of {', '.join(map(str, range(len(ORIGINS))))}")
        if not (np.isfinite(self.m).all() and (self.m >= 1.0).all()):
            raise ValueError("memory scaling factors m must be finite and >= 1")
        if self.revision < 0:
            raise ValueError(f"memory revision must be >= 0, got {self.revision}")
        spans = np.ptp(self.observations, axis=0) if n else np.ones(len(OBSERVATION_NAMES))
        object.__setattr__(self, "_scale", _frozen(np.where(spans > 0.0, spans, 1.0), np.float64))

    @classmethod
    def empty(cls, lookup: str = "grouped") -> Memory:
        groups = len(LOOKUPS.get(lookup, ()))
        return cls(lookup, np.empty((0, 6)), np.empty((0, 2)), np.empty(0, np.int64),
                   np.empty(0, np.int64), np.empty((0, groups)), commands=np.empty((0, 2)))

    @classmethod
    def from_demonstrations(cls, demonstrations: Sequence[tuple[int, Trajectory]],
                            lookup: str = "grouped") -> Memory:
        """G(TR): the memory of demonstrations given as (trajectory id, trajectory)."""
        memory = cls.empty(lookup)
        for trajectory_id, trajectory in demonstrations:
            memory = memory.with_demonstration(trajectory_id, trajectory)
        return memory

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def groups(self) -> tuple[LookupGroup, ...]:
        return LOOKUPS[self.lookup]

    @property
    def scale(self) -> np.ndarray:
        """The range of each observation dimension over M: Sigma = diag(scale^2) in Eq. 9.
        A dimension that does not vary gets 1."""
        return self._scale

    def normalized(self, observations: np.ndarray) -> np.ndarray:
        """Observations (one or many) in range-normalised coordinates: o / range."""
        return observations / self._scale

    def with_demonstration(self, trajectory_id: int, trajectory: Trajectory,
                           origin: int = DEMONSTRATION) -> Memory:
        """M with one more trajectory appended (a demonstration, an approved execution or the
        datapoints an operator synthesised); its datapoints start at m = 1, without advice."""
        k = len(trajectory)
        return Memory(
            self.lookup,
            np.concatenate([self.observations, trajectory.observations]),
            np.concatenate([self.actions, trajectory.actions]),
            np.concatenate([self.trajectory, np.full(k, trajectory_id, np.int64)]),
            np.concatenate([self.step, np.arange(k, dtype=np.int64)]),
            np.concatenate([self.m, np.ones((k, len(self.groups)))]),
            self.revision,
            np.concatenate([self.commands, trajectory.commands]),
            np.concatenate([self.origin, np.full(k, origin, np.uint8)]),
            np.concatenate([self.advice, np.zeros((k, ADVICE_KINDS))]),
        )

    def with_update(self, m: np.ndarray | None = None, advice: np.ndarray | None = None) -> Memory:
        """M after one more critique: new scaling factors, new advice, or both."""
        return replace(self, m=self.m if m is None else m,
                       advice=self.advice if advice is None else advice, revision=self.revision + 1)

    def with_m(self, m: np.ndarray) -> Memory:
        """M with new scaling factors after one more critique (Eq. 3)."""
        return self.with_update(m=m)

    def without(self, origins: Sequence[int]) -> Memory:
        """M without the datapoints of these origins (ORIGINS indices); the rest as they are,
        m and advice included, at the same revision."""
        keep = ~np.isin(self.origin, list(origins))
        return Memory(self.lookup, self.observations[keep], self.actions[keep], self.trajectory[keep],
                      self.step[keep], self.m[keep], self.revision, self.commands[keep],
                      self.origin[keep], self.advice[keep])

    def previous(self) -> np.ndarray:
        """For each datapoint, the index of the one before it in its trajectory; -1 at a
        trajectory's first step."""
        index = np.arange(len(self)) - 1
        first = np.ones(len(self), dtype=bool)
        first[1:] = (self.trajectory[1:] != self.trajectory[:-1]) | (self.step[1:] != self.step[:-1] + 1)
        return np.where(first, -1, index)


FIELDS = {"observations": np.float64, "actions": np.float64, "trajectory": np.int64, "step": np.int64,
          "m": np.float64, "commands": np.float64, "origin": np.uint8, "advice": np.float64}


def _replayed(actions: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The commands the deltas replay to from rest, trajectory by trajectory (a step 0 starts one)."""
    commands = np.array(actions, dtype=np.float64, copy=True).reshape(-1, len(ACTION_NAMES))
    for i in range(1, len(commands)):
        if step[i] != 0:
            commands[i] += commands[i - 1]
    return commands
