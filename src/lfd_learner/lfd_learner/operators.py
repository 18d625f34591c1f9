"""Advice operators: corrections a teacher attaches to a chunk of an execution, beyond the
binary label of Eq. 3 (Argall, Browning, Veloso, "Learning robot motion control with
demonstration and advice-operators", 2008: A-OPI).

An operator at a strength s is an offset u on one commanded speed, a function of the step's
observation o (section 5.1) and of the command c the policy gave there:

    lead_more:s   omega += s (phi_dot + theta_dot) / dt   turn towards where the ball is going:
                                                         phi_dot + theta_dot is the drift of the
                                                         ball's bearing in the world frame, and
                                                         s the gain of proportional navigation
    lead_less:s   omega -= s (phi_dot + theta_dot) / dt
    turn_more:s   omega += s omega_cmd                   turn (1 + s) times as hard
    turn_less:s   omega -= s omega_cmd
    faster:s      v += s                                 m/s
    slower:s      v -= s

Operators act on the command, never on the delta action itself: a learner of delta actions
(section 5.1) takes u_t - u_(t-1) as its delta, so that an operator held over a chunk offsets the
command by u_t and does not integrate (operators.offset_delta). The opposite operators of a kind
(lead_more and lead_less, ...) are one signed correction, the operator's `kind`; a datapoint
keeps one strength per kind (Memory.advice).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lfd_learner.errors import LfdLearnerError
from lfd_learner.memory import OMEGA, V
from lfd_learner.observations import PHI_DOT, THETA_DOT

KINDS = ("lead", "turn", "speed")  # the columns of Memory.advice
LEAD, TURN, SPEED = range(3)


class OperatorError(LfdLearnerError, ValueError):
    """An operator that does not exist, or a strength out of its range."""


@dataclass(frozen=True)
class Operator:
    name: str
    kind: int  # LEAD, TURN or SPEED
    sign: float  # +1 or -1: the direction of the kind it corrects in
    max_strength: float  # strengths are in (0, max_strength]
    about: str


OPERATORS = {op.name: op for op in (
    Operator("lead_more", LEAD, 1.0, 5.0, "turn towards where the ball is going (gain on its bearing drift)"),
    Operator("lead_less", LEAD, -1.0, 5.0, "turn less towards where the ball is going"),
    Operator("turn_more", TURN, 1.0, 1.0, "turn harder (a fraction of the commanded turn rate)"),
    Operator("turn_less", TURN, -1.0, 1.0, "turn less hard (a fraction of the commanded turn rate)"),
    Operator("faster", SPEED, 1.0, 2.0, "drive faster (m/s)"),
    Operator("slower", SPEED, -1.0, 2.0, "drive slower (m/s)"),
)}
ACTION_OF_KIND = (OMEGA, OMEGA, V)  # the action dimension each kind corrects


@dataclass(frozen=True)
class Advice:
    """An operator at a strength, as a critique range carries it ("lead_more:2")."""

    operator: Operator
    strength: float

    @classmethod
    def of(cls, name: str, strength: float) -> Advice:
        """Raises OperatorError for an unknown name or a strength out of range."""
        operator = OPERATORS.get(name)
        if operator is None:
            raise OperatorError(f"unknown operator {name!r}; operators: {', '.join(OPERATORS)}")
        if not (math.isfinite(strength) and 0.0 < strength <= operator.max_strength):
            raise OperatorError(f"operator {name}: strength must be in (0, {operator.max_strength:g}], "
                                f"got {strength!r}")
        return cls(operator, float(strength))

    @classmethod
    def parse(cls, text: str) -> Advice:
        """ "name:strength" (the teach tool's and the critic's form)."""
        name, _, strength = text.partition(":")
        try:
            value = float(strength)
        except ValueError:
            raise OperatorError(f"operator {text!r}: expected name:strength, e.g. lead_more:2") from None
        return cls.of(name, value)

    @property
    def signed(self) -> float:
        """The strength of the operator's kind, signed by its direction."""
        return self.operator.sign * self.strength

    def __str__(self) -> str:
        return f"{self.operator.name}:{self.strength:g}"


def advice_of(names: Sequence[str], strengths: Sequence[float], steps: int) -> list[Advice | None]:
    """Per-step operators as a service request carries them: names ("" none) and strengths
    parallel to the steps, or both empty for none at all.

    Raises:
        OperatorError: the lists do not match the steps, or an operator is unknown or out of range.
    """
    if not names and not strengths:
        return [None] * steps
    if not len(names) == len(strengths) == steps:
        raise OperatorError(f"{len(names)} operators and {len(strengths)} strengths for {steps} steps")
    return [Advice.of(name, strength) if name else None
            for name, strength in zip(names, strengths, strict=True)]


def offset(kind: int, signed: float, observation: np.ndarray, omega_cmd: float, dt: float) -> float:
    """u: the offset of a kind's correction, at a signed strength, on its action dimension
    (ACTION_OF_KIND), given the observation and the commanded turn rate."""
    if kind == LEAD:
        return signed * float(observation[PHI_DOT] + observation[THETA_DOT]) / dt
    if kind == TURN:
        return signed * omega_cmd
    return signed
