"""The demonstrator: a hand-written, rule-based interception policy (paper section 5.4).

The paper treats its teacher as a black box that is deliberately not optimal (it intercepted
62 % of I_test). This one acts, like the learner, on the robot's observations only:

    turn:  omega = k_phi * phi + k_phi_dot * phi_dot / dt
           (turn towards the ball, leading it by the rate at which its bearing drifts)
    drive: v = v_max * cos(phi)^2 * min(1, d / d_slow)   while |phi| < phi_drive, else 0
           (drive when roughly facing the ball, slower the more it is off the nose, and slow
           down close to it; turn in place when the ball is far off to the side)

Both the speed and the turning rule depend on the ball's angle phi: the speed rule does not
fit the paper's grouping of (d, d_dot, dr_dot) -> delta v, which leaves the learner errors of
the kind critique can correct. It is not optimal: it has no model of the ball's motion beyond
the bearing drift, and it never reverses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from lfd_learner.command import Command, Limits
from lfd_learner.observations import PHI, PHI_DOT, D
from lfd_learner.policy import Action


@dataclass(frozen=True)
class TeacherRules:
    """The teacher's gains and thresholds (config/lfd.yaml, node `teacher`)."""

    k_phi: float = 3.0  # rad/s per rad of bearing
    k_phi_dot: float = 1.0  # s: rad/s per rad/s of bearing drift
    phi_drive: float = 1.2  # rad: turn in place beyond this bearing
    d_slow: float = 0.5  # m: slow down within this distance

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> TeacherRules:
        return cls(**{name: float(parameters[name]) for name in cls.__dataclass_fields__  # type: ignore[arg-type]
                      if name in parameters})


class TeacherPolicy:
    """The rules above as a Policy (the teacher node and the headless experiment run it)."""

    def __init__(self, rules: TeacherRules, limits: Limits, dt: float) -> None:
        self.rules = rules
        self.limits = limits
        self.dt = dt

    def act(self, observation: np.ndarray, previous: Command) -> Action:
        rules = self.rules
        phi, phi_dot, d = observation[PHI], observation[PHI_DOT], observation[D]
        omega = rules.k_phi * phi + rules.k_phi_dot * phi_dot / self.dt
        if abs(phi) < rules.phi_drive:
            v = self.limits.v_max * math.cos(phi) ** 2 * min(1.0, d / rules.d_slow)
        else:
            v = 0.0
        return Action(Command(float(v), float(omega)))
