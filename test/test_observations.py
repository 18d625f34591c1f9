"""The observations of paper section 5.1 against cases worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lfd_learner.geometry import Pose2D, wrap_angle
from lfd_learner.observations import (
    D_DOT,
    DR_DOT,
    OBSERVATION_NAMES,
    PHI,
    PHI_DOT,
    THETA_DOT,
    D,
    ObservationTracker,
)


def test_names_and_indices_follow_the_paper_order() -> None:
    assert OBSERVATION_NAMES == ("phi", "phi_dot", "theta_dot", "d", "d_dot", "dr_dot")
    assert (PHI, PHI_DOT, THETA_DOT, D, D_DOT, DR_DOT) == (0, 1, 2, 3, 4, 5)


def test_first_step_has_zero_differences() -> None:
    tracker = ObservationTracker()
    observation = tracker.observe(Pose2D(0.0, 0.0, 0.0), 1.0, 1.0)
    assert observation.shape == (6,)
    # Ball at 45 degrees to the left, sqrt(2) away; nothing to difference against yet.
    np.testing.assert_allclose(observation, [math.pi / 4, 0, 0, math.sqrt(2), 0, 0], atol=1e-15)


def test_second_step_is_one_step_differences() -> None:
    tracker = ObservationTracker()
    tracker.observe(Pose2D(0.0, 0.0, 0.0), 1.0, 1.0)
    # The robot moved 1 m along +x and turned to face +y; the ball is now straight ahead, 2 m off.
    observation = tracker.observe(Pose2D(1.0, 0.0, math.pi / 2), 1.0, 2.0)
    expected = [0.0, -math.pi / 4, math.pi / 2, 2.0, 2.0 - math.sqrt(2), 1.0]
    np.testing.assert_allclose(observation, expected, atol=1e-15)


def test_differences_are_per_step_not_per_second() -> None:
    tracker = ObservationTracker()
    tracker.observe(Pose2D(0.0, 0.0, 0.0), 3.0, 0.0)
    observation = tracker.observe(Pose2D(0.5, 0.0, 0.0), 3.0, 0.0)
    assert observation[D_DOT] == pytest.approx(-0.5)
    assert observation[DR_DOT] == pytest.approx(0.5)


def test_heading_difference_wraps_across_pi() -> None:
    tracker = ObservationTracker()
    tracker.observe(Pose2D(0.0, 0.0, 3.0), 1.0, 0.0)
    observation = tracker.observe(Pose2D(0.0, 0.0, -3.0), 1.0, 0.0)
    # From 3.0 rad on to -3.0 rad turning left: 2 pi - 6 rad, not -6 rad.
    assert observation[THETA_DOT] == pytest.approx(2 * math.pi - 6.0, abs=1e-12)


def test_ball_angle_difference_wraps_across_pi() -> None:
    tracker = ObservationTracker()
    first = tracker.observe(Pose2D(0.0, 0.0, 0.0), -1.0, 0.1)
    second = tracker.observe(Pose2D(0.0, 0.0, 0.0), -1.0, -0.1)
    # Behind the robot the ball crosses the -x axis: from pi - atan(0.1) to -pi + atan(0.1),
    # a turn of 2 atan(0.1) to the left.
    assert first[PHI] == pytest.approx(math.pi - math.atan(0.1), abs=1e-12)
    assert second[PHI] == pytest.approx(-math.pi + math.atan(0.1), abs=1e-12)
    assert second[PHI_DOT] == pytest.approx(2 * math.atan(0.1), abs=1e-12)


@pytest.mark.parametrize(("theta", "phi"), [(3.0, -3.0), (-3.0, 3.0), (0.5, -0.5)])
def test_ball_angle_is_relative_to_the_heading_and_wrapped(theta: float, phi: float) -> None:
    observation = ObservationTracker().observe(Pose2D(0.0, 0.0, theta), 2.0, 0.0)
    assert observation[PHI] == pytest.approx(phi, abs=1e-12)
    assert -math.pi <= observation[PHI] < math.pi


def test_distance_travelled_is_never_negative() -> None:
    tracker = ObservationTracker()
    tracker.observe(Pose2D(1.0, 0.0, 0.0), 3.0, 0.0)
    backwards = tracker.observe(Pose2D(0.5, 0.0, 0.0), 3.0, 0.0)
    assert backwards[DR_DOT] == pytest.approx(0.5)  # driving backwards still travels 0.5 m

    rng = np.random.default_rng(3)
    tracker.reset()
    for _ in range(500):
        x, y = rng.uniform(-5, 5, 2)
        observation = tracker.observe(Pose2D(x, y, rng.uniform(-4, 4)), *rng.uniform(-5, 5, 2))
        assert observation[DR_DOT] >= 0.0
        assert observation[D] >= 0.0
        for dim in (PHI, PHI_DOT, THETA_DOT):
            assert -math.pi <= observation[dim] < math.pi


def test_reset_forgets_the_previous_step() -> None:
    tracker = ObservationTracker()
    tracker.observe(Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    tracker.reset()
    observation = tracker.observe(Pose2D(1.0, 1.0, 1.0), 2.0, 3.0)
    assert observation[[PHI_DOT, THETA_DOT, D_DOT, DR_DOT]].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert observation[D] == pytest.approx(math.hypot(1.0, 2.0))


@pytest.mark.parametrize(("angle", "wrapped"), [(math.pi, -math.pi), (-math.pi, -math.pi),
                                                (3 * math.pi / 2, -math.pi / 2), (0.25, 0.25)])
def test_wrap_angle_gives_minus_pi_to_pi(angle: float, wrapped: float) -> None:
    assert wrap_angle(angle) == pytest.approx(wrapped)
