"""The learner's policy pi = NN(o, M) (paper Eq. 2): in each lookup group, the action of the
datapoint at the smallest scaled distance is executed, as a delta on the previous command."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_learner.command import Command
from lfd_learner.memory import OMEGA, Memory, V
from lfd_learner.nearest_neighbour import ScaledNearestNeighbour


@dataclass(frozen=True)
class Action:
    """What a policy chose at one step: the command, and for a memory-based policy the datapoint
    and its scaled distance D in each lookup group (empty for other policies)."""

    command: Command
    datapoints: tuple[int, ...] = ()
    distances: tuple[float, ...] = ()


def _selector(dims: tuple[int, ...]) -> slice | list[int]:
    """What picks a group's dimensions out of an observation: a slice when they are contiguous
    (as in both lookups), since a slice is a view, several times cheaper than an index list."""
    if dims == tuple(range(dims[0], dims[-1] + 1)):
        return slice(dims[0], dims[-1] + 1)
    return list(dims)


class NearestNeighbourPolicy:
    """1-NN over a memory, one lookup per group."""

    def __init__(self, memory: Memory, indexes: list[ScaledNearestNeighbour] | None = None) -> None:
        if len(memory) == 0:
            raise ValueError("the memory is empty: demonstrate the task first")
        self.memory = memory
        self._dims = [_selector(group.observation_dims) for group in memory.groups]
        self._indexes = indexes or [
            ScaledNearestNeighbour(memory.normalized(memory.observations)[:, dims])
            for dims in self._dims
        ]
        self._m = [(memory.m[:, g], memory.m[:, g].tolist()) for g in range(len(memory.groups))]

    def with_memory(self, memory: Memory) -> NearestNeighbourPolicy:
        """The policy over an updated memory; the trees are kept when only m changed."""
        if memory.observations is self.memory.observations:
            return NearestNeighbourPolicy(memory, self._indexes)
        return NearestNeighbourPolicy(memory)

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        z = self.memory.normalized(observation)
        delta = [0.0, 0.0]
        datapoints, distances = [], []
        for group, dims, index, m in zip(self.memory.groups, self._dims, self._indexes, self._m,
                                         strict=True):
            datapoint, distance = index.query(z[dims], *m)
            for a in group.action_dims:
                delta[a] = float(self.memory.actions[datapoint, a])
            datapoints.append(datapoint)
            distances.append(distance)
        command = Command(previous.v + delta[V], previous.omega + delta[OMEGA])
        return Action(command, tuple(datapoints), tuple(distances))
