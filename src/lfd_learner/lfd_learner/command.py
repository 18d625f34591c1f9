"""Velocity commands to a differential-drive base, and the limits they are kept within (Table 1)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class Limits:
    """Acceleration and velocity constraints of the SegwayRMP-style base (paper Table 1)."""

    v_max: float = 2.0  # m/s
    omega_max: float = 3.0  # rad/s
    v_dot_max: float = 3.0  # m/s^2
    omega_dot_max: float = 7.0  # rad/s^2

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> Limits:
        """The limits of a node's parameters (config/lfd.yaml's /** section).

        Raises:
            ValueError: a limit is not a number, or not finite and > 0.
        """
        values = []
        for f in fields(cls):
            value = parameters[f.name]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"limit {f.name} must be a number, got {value!r}")
            values.append(float(value))
        return cls(*values)

    def __post_init__(self) -> None:
        for name in ("v_max", "omega_max", "v_dot_max", "omega_dot_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"limit {name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class Command:
    """Commanded translational (m/s) and rotational (rad/s) speed: the paper's a = (v_cmd, omega_cmd)."""

    v: float
    omega: float

    def is_finite(self) -> bool:
        return math.isfinite(self.v) and math.isfinite(self.omega)


STOP = Command(0.0, 0.0)


def control_period(control_rate: float) -> float:
    """dt (s), the period every node of the graph steps at: 1 / control_rate (Hz).

    Raises:
        ValueError: the rate is not a finite number > 0.
    """
    if isinstance(control_rate, bool) or not isinstance(control_rate, (int, float)) \
            or not (math.isfinite(control_rate) and control_rate > 0.0):
        raise ValueError(f"control_rate must be a finite number > 0 (Hz), got {control_rate!r}")
    return 1.0 / control_rate


def clamp(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def limit_command(desired: Command, previous: Command, limits: Limits, dt: float) -> Command:
    """The command sent to the base: within the speed limits, and changed from the previous one
    by no more than the acceleration limits allow in one control period.

    A command that is not finite is refused (the caller stops the robot instead).

    Raises:
        ValueError: desired is NaN or infinite.
    """
    if not desired.is_finite():
        raise ValueError(f"command is not finite: {desired}")
    dv, dw = limits.v_dot_max * dt, limits.omega_dot_max * dt
    v = clamp(clamp(desired.v, previous.v - dv, previous.v + dv), -limits.v_max, limits.v_max)
    omega = clamp(
        clamp(desired.omega, previous.omega - dw, previous.omega + dw),
        -limits.omega_max,
        limits.omega_max,
    )
    return Command(v, omega)
