"""The memory update M' = U(M, g) from a teacher's critique (paper Eq. 3).

For every step t flagged bad (g = 0) and every lookup group, the datapoint j whose action was
executed at t has its scaling factor raised:

    m_j <- m_j + min(cap, kappa / D(o^t, o_j, m_j))

so that it looks farther away to later queries. Steps are taken in order, each with the m as
left by the steps before it (a datapoint used twice is raised twice, the second time by less).
kappa = 0.1 and cap = 1 in the paper (section 5.4). D = 0 (the query was on the datapoint)
raises m by the cap.

The paper's labels are binary; a label g in (0, 1) scales the increase by (1 - g), so g = 1
(good) changes nothing and g = 0 (bad) is Eq. 3 exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lfd_learner.errors import LfdLearnerError
from lfd_learner.memory import Memory
from lfd_learner.nearest_neighbour import scaled_distances


class CritiqueError(LfdLearnerError, ValueError):
    """A critique that cannot be applied; the memory is left as it was."""


@dataclass(frozen=True)
class CritiquedStep:
    """What the update needs of one executed step: its observation, the datapoint used in each
    lookup group, and the teacher's label g (0 bad, 1 good)."""

    observation: np.ndarray
    datapoints: tuple[int, ...]
    g: float


@dataclass(frozen=True)
class Change:
    """One scaling factor the update raised (over all the critique's steps)."""

    datapoint: int
    group: int
    m_before: float
    m_after: float


def validate(memory: Memory, steps: Sequence[CritiquedStep], kappa: float, cap: float) -> None:
    """Raises CritiqueError unless every step can be applied to memory."""
    if not (math.isfinite(kappa) and kappa > 0.0):
        raise CritiqueError(f"kappa must be finite and > 0, got {kappa!r}")
    if not (math.isfinite(cap) and cap > 0.0):
        raise CritiqueError(f"cap must be finite and > 0, got {cap!r}")
    if not steps:
        raise CritiqueError("no steps to critique")
    groups = len(memory.groups)
    for i, step in enumerate(steps):
        if not (math.isfinite(step.g) and 0.0 <= step.g <= 1.0):
            raise CritiqueError(f"step {i}: label g must be in [0, 1], got {step.g!r}")
        if len(step.datapoints) != groups:
            raise CritiqueError(
                f"step {i}: {len(step.datapoints)} datapoints for a memory with {groups} lookup groups")
        if any(not 0 <= j < len(memory) for j in step.datapoints):
            raise CritiqueError(f"step {i}: datapoint {step.datapoints} outside a memory of {len(memory)}")
        if np.shape(step.observation) != (6,) or not np.isfinite(step.observation).all():
            raise CritiqueError(f"step {i}: observation must be 6 finite values")


def critique_update(memory: Memory, steps: Sequence[CritiquedStep], kappa: float = 0.1,
                    cap: float = 1.0) -> tuple[Memory, list[Change]]:
    """Eq. 3 over an execution's critiqued steps.

    Returns:
        The updated memory (revision + 1) and the scaling factors that changed.

    Raises:
        CritiqueError: the critique is invalid; nothing was changed.
    """
    validate(memory, steps, kappa, cap)
    m = memory.m.copy()
    for step in steps:
        weight = 1.0 - step.g
        if weight == 0.0:
            continue
        z = memory.normalized(step.observation)
        for g, (group, j) in enumerate(zip(memory.groups, step.datapoints, strict=True)):
            dims = list(group.observation_dims)
            point = memory.normalized(memory.observations[j])
            distance = float(scaled_distances(z[dims], point[None, dims], m[j : j + 1, g])[0])
            raise_by = cap if distance == 0.0 else min(cap, kappa / distance)
            m[j, g] += weight * raise_by
    changed = np.argwhere(m != memory.m)
    changes = [Change(int(j), int(g), float(memory.m[j, g]), float(m[j, g])) for j, g in changed]
    return memory.with_m(m), changes
