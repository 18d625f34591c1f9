"""LearnerSettings: the one reader of the learner's parameters (node, headless graph, offline)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from lfd_learner.command import Limits, control_period
from lfd_learner.learner_settings import LearnerSettings
from lfd_learner.parameter_file import node_parameters

CONFIG = Path(__file__).resolve().parents[1] / "config" / "lfd.yaml"


def test_settings_from_the_parameter_file() -> None:
    settings = LearnerSettings.from_parameters(node_parameters(CONFIG, "learner"))
    assert settings == LearnerSettings(Limits(), 0.04, "grouped", 0.1, 1.0, 500, ("critique", "test"),
                                       ("train",), True)
    assert settings.dt_ns == 40_000_000


def test_an_integer_rate_is_taken() -> None:
    parameters = {**node_parameters(CONFIG, "learner"), "control_rate": 50, "kappa": 1}
    settings = LearnerSettings.from_parameters(parameters)
    assert (settings.dt, settings.kappa) == (0.02, 1.0)


@pytest.mark.parametrize("rate", [0, -25.0, math.nan, math.inf, True, "25"])
def test_a_bad_control_rate_is_refused(rate: object) -> None:
    with pytest.raises(ValueError, match="control_rate must be a finite number > 0"):
        control_period(rate)  # type: ignore[arg-type]


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("lookup", "nearest", "unknown lookup 'nearest'"),
    ("kappa", 0.0, "kappa must be finite and > 0"),
    ("cap", math.nan, "cap must be finite and > 0"),
    ("traces_kept", 0, "traces_kept must be >= 1"),
    ("record_phases", "train", "record_phases must be a list of strings"),
    ("kappa", "0.1", "kappa must be a number"),
    ("control_rate", 0.0, "control_rate must be a finite number > 0"),
])
def test_bad_values_are_refused(name: str, value: object, reason: str) -> None:
    parameters = {**node_parameters(CONFIG, "learner"), name: value}
    with pytest.raises(ValueError, match=reason):
        LearnerSettings.from_parameters(parameters)


def test_a_missing_parameter_is_named() -> None:
    parameters = node_parameters(CONFIG, "learner")
    del parameters["cap"], parameters["lookup"]
    with pytest.raises(KeyError, match="lack lookup, cap"):
        LearnerSettings.from_parameters(parameters)
