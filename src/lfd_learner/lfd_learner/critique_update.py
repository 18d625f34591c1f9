"""The memory update M' = U(M, g) from a teacher's critique (paper Eq. 3), and the advice
operators a critique may carry (operators.py).

For every step t flagged bad (g = 0) and every lookup group, the datapoint j whose action was
executed at t has its scaling factor raised:

    m_j <- m_j + min(cap, kappa / D(o^t, o_j, m_j))

so that it looks farther away to later queries. Steps are taken in order, each with the m as
left by the steps before it (a datapoint used twice is raised twice, the second time by less).
kappa = 0.1 and cap = 1 in the paper (section 5.4). D = 0 (the query was on the datapoint)
raises m by the cap. A group that used several datapoints at a step (a local linear fit) had
the action of each taken: each is raised by its own D.

The paper's labels are binary; a label g in (0, 1) scales the increase by (1 - g), so g = 1
(good) changes nothing and g = 0 (bad) is Eq. 3 exactly.

A bad step that carries an operator (update "credit") is credited the way Eq. 3 credits it, to
the datapoints whose actions were executed there, in the group of the operator's action; but
instead of pushing them away, the learner corrects them: each gets the operator's signed
strength as its advice of that kind (Memory.advice; a later advice of the kind replaces it, so
that advice does not pile up), and its action counts with the operator's offset from then on
(policy.targets). The other group of such a step is left as it is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lfd_learner.errors import LfdLearnerError
from lfd_learner.memory import LookupGroup, Memory
from lfd_learner.nearest_neighbour import scaled_distances
from lfd_learner.operators import ACTION_OF_KIND, Advice


class CritiqueError(LfdLearnerError, ValueError):
    """A critique that cannot be applied; the memory is left as it was."""


@dataclass(frozen=True)
class CritiquedStep:
    """What the update needs of one executed step: its observation, the datapoints used in each
    lookup group (group after group, neighbours[g] of them in group g; one each when neighbours
    is empty), the teacher's label g (0 bad, 1 good) and the advice operator, if any."""

    observation: np.ndarray
    datapoints: tuple[int, ...]
    g: float
    neighbours: tuple[int, ...] = ()
    advice: Advice | None = None

    def per_group(self, groups: int) -> list[tuple[int, ...]]:
        counts = self.neighbours or (1,) * groups
        bounds = np.cumsum((0, *counts))
        return [self.datapoints[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


@dataclass(frozen=True)
class Change:
    """One scaling factor the update raised (over all the critique's steps)."""

    datapoint: int
    group: int
    m_before: float
    m_after: float


@dataclass(frozen=True)
class AdviceChange:
    """One datapoint's advice of one kind the update set (operators.KINDS)."""

    datapoint: int
    kind: int
    before: float
    after: float


def validate(memory: Memory, steps: Sequence[CritiquedStep], kappa: float, cap: float,
             groups: Sequence[LookupGroup]) -> None:
    """Raises CritiqueError unless every step can be applied to memory."""
    if not (math.isfinite(kappa) and kappa > 0.0):
        raise CritiqueError(f"kappa must be finite and > 0, got {kappa!r}")
    if not (math.isfinite(cap) and cap > 0.0):
        raise CritiqueError(f"cap must be finite and > 0, got {cap!r}")
    if not steps:
        raise CritiqueError("no steps to critique")
    for i, step in enumerate(steps):
        if not (math.isfinite(step.g) and 0.0 <= step.g <= 1.0):
            raise CritiqueError(f"step {i}: label g must be in [0, 1], got {step.g!r}")
        counts = step.neighbours or (1,) * len(groups)
        if len(counts) != len(groups) or sum(counts) != len(step.datapoints) or min(counts) < 1:
            raise CritiqueError(f"step {i}: {len(step.datapoints)} datapoints in groups of {counts} "
                                f"for a memory with {len(groups)} lookup groups")
        if any(not 0 <= j < len(memory) for j in step.datapoints):
            raise CritiqueError(f"step {i}: datapoint {step.datapoints} outside a memory of {len(memory)}")
        if np.shape(step.observation) != (6,) or not np.isfinite(step.observation).all():
            raise CritiqueError(f"step {i}: observation must be 6 finite values")
        if step.advice is not None and step.g == 1.0:
            raise CritiqueError(f"step {i}: operator {step.advice} on a step labelled good")


def group_of_kind(kind: int, groups: Sequence[LookupGroup]) -> int:
    """The lookup group whose action an operator of this kind corrects."""
    return next(g for g, group in enumerate(groups) if ACTION_OF_KIND[kind] in group.action_dims)


def critique_update(memory: Memory, steps: Sequence[CritiquedStep], kappa: float = 0.1,
                    cap: float = 1.0, groups: Sequence[LookupGroup] | None = None,
                    ) -> tuple[Memory, list[Change], list[AdviceChange]]:
    """Eq. 3 (and operators credited to datapoints) over an execution's critiqued steps.

    Args:
        groups: the lookup groups the policy used (their inputs); the memory's by default.

    Returns:
        The updated memory (revision + 1), the scaling factors and the advice that changed.

    Raises:
        CritiqueError: the critique is invalid; nothing was changed.
    """
    groups = tuple(groups or memory.groups)
    validate(memory, steps, kappa, cap, groups)
    m = memory.m.copy()
    advice = memory.advice.copy()
    normalized = memory.normalized(memory.observations)
    for step in steps:
        weight = 1.0 - step.g
        if weight == 0.0:
            continue
        z = memory.normalized(step.observation)
        advised = -1 if step.advice is None else group_of_kind(step.advice.operator.kind, groups)
        for g, (group, used) in enumerate(zip(groups, step.per_group(len(groups)), strict=True)):
            if step.advice is not None and g == advised:
                advice[list(used), step.advice.operator.kind] = step.advice.signed
                continue
            if step.advice is not None:
                continue
            dims = list(group.observation_dims)
            for j in used:
                distance = float(scaled_distances(z[dims], normalized[j : j + 1, dims], m[j : j + 1, g])[0])
                raise_by = cap if distance == 0.0 else min(cap, kappa / distance)
                m[j, g] += weight * raise_by
    changes = [Change(int(j), int(g), float(memory.m[j, g]), float(m[j, g]))
               for j, g in np.argwhere(m != memory.m)]
    advice_changes = [AdviceChange(int(j), int(k), float(memory.advice[j, k]), float(advice[j, k]))
                      for j, k in np.argwhere(advice != memory.advice)]
    return memory.with_update(m, advice), changes, advice_changes
