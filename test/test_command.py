"""Commands kept within the paper's Table 1 limits."""

from __future__ import annotations

import math

import pytest
from lfd_learner.command import STOP, Command, Limits, limit_command

DT = 0.04  # the project's 25 Hz control period


def test_default_limits_are_table_1() -> None:
    assert Limits() == Limits(v_max=2.0, omega_max=3.0, v_dot_max=3.0, omega_dot_max=7.0)


@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_limits_must_be_finite_and_positive(value: float) -> None:
    with pytest.raises(ValueError, match="omega_dot_max"):
        Limits(omega_dot_max=value)


def test_acceleration_is_limited_per_control_period() -> None:
    command = limit_command(Command(5.0, -10.0), STOP, Limits(), DT)
    # From rest one period allows 3.0 m/s^2 * 0.04 s and 7.0 rad/s^2 * 0.04 s.
    assert command.v == pytest.approx(0.12)
    assert command.omega == pytest.approx(-0.28)


def test_deceleration_is_limited_too() -> None:
    command = limit_command(Command(-1.0, 0.0), Command(1.0, 2.0), Limits(), DT)
    assert command.v == pytest.approx(0.88)
    assert command.omega == pytest.approx(2.0 - 0.28)


def test_speed_is_limited() -> None:
    command = limit_command(Command(3.0, 5.0), Command(1.95, 2.9), Limits(), DT)
    assert (command.v, command.omega) == (2.0, 3.0)
    command = limit_command(Command(-9.0, -9.0), STOP, Limits(), dt=10.0)
    assert (command.v, command.omega) == (-2.0, -3.0)


def test_a_command_within_the_limits_is_sent_as_it_is() -> None:
    previous = Command(1.0, -1.0)
    desired = Command(1.05, -0.9)
    assert limit_command(desired, previous, Limits(), DT) == desired


@pytest.mark.parametrize("desired", [Command(math.nan, 0.0), Command(0.0, math.inf)])
def test_a_command_that_is_not_finite_is_refused(desired: Command) -> None:
    assert not desired.is_finite()
    with pytest.raises(ValueError, match="not finite"):
        limit_command(desired, STOP, Limits(), DT)


def test_stop_is_zero() -> None:
    assert (STOP.v, STOP.omega) == (0.0, 0.0)
    assert STOP.is_finite()
