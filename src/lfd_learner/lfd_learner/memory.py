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


@dataclass(frozen=True)
class Trajectory:
    """One demonstration: the observation at each step and the action the teacher took there."""

    observations: np.ndarray  # (k, 6)
    actions: np.ndarray  # (k, 2)

    def __post_init__(self) -> None:
        if self.observations.shape != (len(self.observations), len(OBSERVATION_NAMES)):
            raise ValueError(f"observations must be (k, 6), got {self.observations.shape}")
        if self.actions.shape != (len(self.observations), len(ACTION_NAMES)):
            raise ValueError(f"actions must be ({len(self.observations)}, 2), got {self.actions.shape}")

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
    """M: datapoints (observation, action, trajectory id, step) with their scaling factors m.

    Arrays are read-only; an update makes a new Memory (with_m), which is what lets a refused
    critique leave M exactly as it was.
    """

    lookup: str
    observations: np.ndarray  # (n, 6)
    actions: np.ndarray  # (n, 2)
    trajectory: np.ndarray  # (n,) id of the demonstration each datapoint comes from
    step: np.ndarray  # (n,) index of the datapoint within its demonstration
    m: np.ndarray  # (n, groups) >= 1
    revision: int = 0  # critiques applied
    _scale: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.lookup not in LOOKUPS:
            raise ValueError(f"unknown lookup {self.lookup!r}; known: {', '.join(LOOKUPS)}")
        n = len(self.observations)
        shapes = {
            "observations": (np.shape(self.observations), (n, len(OBSERVATION_NAMES))),
            "actions": (np.shape(self.actions), (n, len(ACTION_NAMES))),
            "trajectory": (np.shape(self.trajectory), (n,)),
            "step": (np.shape(self.step), (n,)),
            "m": (np.shape(self.m), (n, len(LOOKUPS[self.lookup]))),
        }
        for name, (shape, expected) in shapes.items():
            if shape != expected:
                raise ValueError(f"memory {name} has shape {shape}, expected {expected}")
        for name, dtype in (("observations", np.float64), ("actions", np.float64), ("m", np.float64),
                            ("trajectory", np.int64), ("step", np.int64)):
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype))
        if not (np.isfinite(self.observations).all() and np.isfinite(self.actions).all()):
            raise ValueError("memory observations and actions must be finite")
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
                   np.empty(0, np.int64), np.empty((0, groups)))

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

    def with_demonstration(self, trajectory_id: int, trajectory: Trajectory) -> Memory:
        """M with one more demonstration appended; its datapoints start at m = 1."""
        k = len(trajectory)
        return Memory(
            self.lookup,
            np.concatenate([self.observations, trajectory.observations]),
            np.concatenate([self.actions, trajectory.actions]),
            np.concatenate([self.trajectory, np.full(k, trajectory_id, np.int64)]),
            np.concatenate([self.step, np.arange(k, dtype=np.int64)]),
            np.concatenate([self.m, np.ones((k, len(self.groups)))]),
            self.revision,
        )

    def with_m(self, m: np.ndarray) -> Memory:
        """M with new scaling factors after one more critique."""
        return replace(self, m=m, revision=self.revision + 1)
