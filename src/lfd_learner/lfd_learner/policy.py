"""The learner's policy pi = NN(o, M) (paper Eq. 2): in each lookup group, the action of the
datapoint at the smallest scaled distance is executed, as a delta on the previous command.

Options beyond the paper (PolicyOptions; the study's methods set them, config/lfd.yaml):
    inputs        which observations each group looks up with (the paper's: section 5.1)
    model         nearest: the paper's 1-NN; local_linear: locally weighted linear regression
                  over the `neighbours` nearest datapoints under the same scaled distance
                  (Atkeson, Moore, Schaal 1997), tricube weights on sqrt(D) with the bandwidth
                  just past the farthest of them; the estimate at the query is the action
    actions       delta: the paper's 1-step differences of the commands, added to the previous
                  command; command: the command itself, as the demonstrator sent it
A datapoint's action counts with the advice operators have put on it (Memory.advice,
operators.py): its command offset by u, or for deltas u_j - u_(j-1) along its trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfd_learner.command import Command
from lfd_learner.memory import OMEGA, LookupGroup, Memory, V
from lfd_learner.nearest_neighbour import ScaledNearestNeighbour
from lfd_learner.operators import ACTION_OF_KIND, KINDS, offset

MODELS = ("nearest", "local_linear")
ACTIONS = ("delta", "command")


@dataclass(frozen=True)
class Action:
    """What a policy chose at one step: the command, and for a memory-based policy the datapoints
    it used and their scaled distances D, group after group (empty for other policies).
    neighbours is how many each group used; empty when each used one (the paper's 1-NN)."""

    command: Command
    datapoints: tuple[int, ...] = ()
    distances: tuple[float, ...] = ()
    neighbours: tuple[int, ...] = ()


@dataclass(frozen=True)
class GroupModel:
    """How one lookup group chooses its action."""

    group: LookupGroup
    model: str = "nearest"
    neighbours: int = 1

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; models: {', '.join(MODELS)}")
        if self.neighbours < 1 or (self.model == "nearest" and self.neighbours != 1):
            raise ValueError(f"group {self.group.name}: {self.model} takes neighbours "
                             f"{'1' if self.model == 'nearest' else '>= 1'}, got {self.neighbours}")
        if self.model == "local_linear" and self.neighbours <= len(self.group.observation_dims):
            raise ValueError(f"group {self.group.name}: a local linear fit over "
                             f"{len(self.group.observation_dims)} inputs needs more neighbours "
                             f"than that, got {self.neighbours}")


@dataclass(frozen=True)
class PolicyOptions:
    """The learner's options; None groups: the memory's lookup groups, each 1-NN."""

    groups: tuple[GroupModel, ...] | None = None
    actions: str = "delta"
    dt: float = 0.04  # s: the control period, for operators that are rates per step

    def __post_init__(self) -> None:
        if self.actions not in ACTIONS:
            raise ValueError(f"unknown actions {self.actions!r}; actions: {', '.join(ACTIONS)}")

    def models(self, memory: Memory) -> tuple[GroupModel, ...]:
        if self.groups is None:
            return tuple(GroupModel(group) for group in memory.groups)
        if len(self.groups) != len(memory.groups):
            raise ValueError(f"{len(self.groups)} lookup groups for a {memory.lookup} memory "
                             f"of {len(memory.groups)}")
        return self.groups


PAPER = PolicyOptions()


def advice_offsets(memory: Memory, dt: float) -> np.ndarray:
    """u: each datapoint's command offset (n, 2) from the advice on it."""
    u = np.zeros((len(memory), 2))
    for kind in range(len(KINDS)):
        signed = memory.advice[:, kind]
        for j in np.flatnonzero(signed):
            u[j, ACTION_OF_KIND[kind]] += offset(kind, float(signed[j]), memory.observations[j],
                                                 float(memory.commands[j, OMEGA]), dt)
    return u


def targets(memory: Memory, options: PolicyOptions) -> np.ndarray:
    """The action each datapoint stands for (n, 2): its delta or its command, with its advice."""
    base = memory.actions if options.actions == "delta" else memory.commands
    if not memory.advice.any():
        return base
    u = advice_offsets(memory, options.dt)
    if options.actions == "delta":
        previous = memory.previous()
        u = u - np.where(previous[:, None] >= 0, u[previous], 0.0)
    return base + u


def _selector(dims: tuple[int, ...]) -> slice | list[int]:
    """What picks a group's dimensions out of an observation: a slice when they are contiguous
    (as in both lookups), since a slice is a view, several times cheaper than an index list."""
    if dims == tuple(range(dims[0], dims[-1] + 1)):
        return slice(dims[0], dims[-1] + 1)
    return list(dims)


def local_linear(points: np.ndarray, values: np.ndarray, z: np.ndarray, distances: np.ndarray) -> np.ndarray:
    """The weighted linear fit of values (k, a) over points (k, dims), evaluated at z; weights
    tricube in sqrt(D), the bandwidth just past the farthest point."""
    radius = math.sqrt(float(distances[-1]))
    if radius == 0.0:
        return values.mean(axis=0)
    u = np.sqrt(distances) / (radius * (1.0 + 1e-6))
    weights = np.sqrt((1.0 - u ** 3) ** 3)
    design = np.hstack([np.ones((len(points), 1)), points - z]) * weights[:, None]
    coefficients, *_ = np.linalg.lstsq(design, values * weights[:, None], rcond=None)
    return coefficients[0]


class NearestNeighbourPolicy:
    """1-NN over a memory, one lookup per group (or, by option, a local linear fit)."""

    def __init__(self, memory: Memory, options: PolicyOptions = PAPER,
                 indexes: list[ScaledNearestNeighbour] | None = None) -> None:
        if len(memory) == 0:
            raise ValueError("the memory is empty: demonstrate the task first")
        self.memory = memory
        self.options = options
        self.models = options.models(memory)
        self._dims = [_selector(model.group.observation_dims) for model in self.models]
        self._indexes = indexes or [
            ScaledNearestNeighbour(memory.normalized(memory.observations)[:, dims])
            for dims in self._dims
        ]
        self._m = [(memory.m[:, g], memory.m[:, g].tolist()) for g in range(len(self.models))]
        self._targets = targets(memory, options)
        self._nearest_only = all(model.model == "nearest" for model in self.models)

    def with_memory(self, memory: Memory) -> NearestNeighbourPolicy:
        """The policy over an updated memory; the trees are kept when only m or advice changed."""
        if memory.observations is self.memory.observations:
            return NearestNeighbourPolicy(memory, self.options, self._indexes)
        return NearestNeighbourPolicy(memory, self.options)

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        z = self.memory.normalized(observation)
        value = [0.0, 0.0] if self.options.actions == "delta" else [previous.omega, previous.v]
        datapoints: list[int] = []
        distances: list[float] = []
        neighbours = []
        for model, dims, index, m in zip(self.models, self._dims, self._indexes, self._m, strict=True):
            action_dims = model.group.action_dims
            if model.model == "nearest":
                datapoint, distance = index.query(z[dims], *m)
                for a in action_dims:
                    value[a] = float(self._targets[datapoint, a])
                datapoints.append(datapoint)
                distances.append(distance)
                neighbours.append(1)
                continue
            used, used_distances = index.query_k(z[dims], m[0], model.neighbours)
            fitted = local_linear(index.points[used], self._targets[used][:, list(action_dims)],
                                  z[dims], used_distances)
            for a, fit in zip(action_dims, fitted, strict=True):
                value[a] = float(fit)
            datapoints += used.tolist()
            distances += used_distances.tolist()
            neighbours.append(len(used))
        if self.options.actions == "delta":
            command = Command(previous.v + value[V], previous.omega + value[OMEGA])
        else:
            command = Command(value[V], value[OMEGA])
        return Action(command, tuple(datapoints), tuple(distances),
                      () if self._nearest_only else tuple(neighbours))
