"""The rule-based teacher (lfd_sim/teacher.py): its rules on hand-made observations, and its
success on I_test in the pure world, which must be neither 0 nor 1 (the paper's teacher is
deliberately not optimal: 62 % on its I_test)."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from lfd_learner.command import STOP, Command, Limits
from lfd_learner.controller import Controller
from lfd_learner.geometry import Pose2D
from lfd_learner.parameter_file import node_parameters
from lfd_sim.initial_conditions import load
from lfd_sim.teacher import TeacherPolicy, TeacherRules
from lfd_sim.world import Outcome, World, WorldConfig, measured_inputs

REPO = Path(__file__).resolve().parents[1]
DT = 0.04
RULES = TeacherRules()  # k_phi 3, k_phi_dot 1, phi_drive 1.2, d_slow 0.5
TEACHER = TeacherPolicy(RULES, Limits(), DT)


def act(phi: float, d: float = 2.0, phi_dot: float = 0.0) -> Command:
    """The teacher's command for an observation (phi, phi_dot, theta_dot, d, d_dot, dr_dot)."""
    return TEACHER.act(np.array([phi, phi_dot, 0.0, d, 0.0, 0.0]), STOP).command


def test_straight_ahead_and_far_it_drives_at_top_speed_without_turning() -> None:
    assert act(0.0) == Command(2.0, 0.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_it_turns_towards_the_ball(sign: float) -> None:
    """phi > 0 is a ball to the left (CCW): turn left, omega > 0; and the mirror image."""
    command = act(sign * 0.3)
    assert command.omega == pytest.approx(sign * 0.9)  # k_phi * phi
    assert command.v == pytest.approx(2.0 * math.cos(0.3) ** 2)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_it_leads_a_drifting_bearing(sign: float) -> None:
    """A bearing drifting by 0.01 rad per step is 0.25 rad/s: turn with it, k_phi_dot * 0.25."""
    assert act(0.0, phi_dot=sign * 0.01).omega == pytest.approx(sign * 0.25)


@pytest.mark.parametrize("phi", [1.2, 1.5, math.pi - 0.1, -1.2, -2.0])
def test_beyond_phi_drive_it_turns_in_place(phi: float) -> None:
    command = act(phi)
    assert command.v == 0.0
    assert command.omega == pytest.approx(3.0 * phi)
    assert math.copysign(1.0, command.omega) == math.copysign(1.0, phi)


def test_just_inside_phi_drive_it_still_drives() -> None:
    assert act(math.nextafter(1.2, 0.0)).v > 0.0


@pytest.mark.parametrize(("d", "v"), [(3.0, 2.0), (0.5, 2.0), (0.25, 1.0), (0.1, 0.4)])
def test_it_slows_down_near_the_ball(d: float, v: float) -> None:
    assert act(0.0, d=d).v == pytest.approx(v)


def test_its_commands_are_kept_within_the_limits_by_the_controller() -> None:
    """The rules ask for far more than the base can do (6 rad/s here); the controller sends the
    Table 1 acceleration step from rest."""
    controller = Controller(TEACHER, Limits(), DT)
    step = controller.step(0, Pose2D(0.0, 0.0, 0.0), 0.0, 3.0)  # ball 90 degrees to the left
    assert step.command == Command(0.0, pytest.approx(0.28))


def test_rules_from_the_parameter_file() -> None:
    parameters = node_parameters(REPO / "config" / "lfd.yaml", "teacher")
    assert TeacherRules.from_parameters(parameters) == TeacherRules(3.0, 1.0, 1.2, 0.5)
    assert TeacherRules.from_parameters({"k_phi": 2}) == TeacherRules(k_phi=2.0)


def test_the_teacher_is_good_but_not_perfect_on_i_test() -> None:
    """Every I_test condition in the pure world, the teacher driving on the inputs as the graph
    delivers them (measured_inputs); the fraction of successes is reported, not fixed here."""
    config = WorldConfig.from_parameters(node_parameters(REPO / "config" / "lfd.yaml", "simulator"))
    rules = TeacherRules.from_parameters(node_parameters(REPO / "config" / "lfd.yaml", "teacher"))
    controller = Controller(TeacherPolicy(rules, config.limits, config.dt), config.limits, config.dt)
    world = World(config)
    outcomes: Counter[Outcome] = Counter()
    for initial in load(REPO / "config" / "initial_conditions.csv")["test"]:
        state, outcome = world.reset(initial), Outcome.NONE
        controller.reset()
        while outcome is Outcome.NONE:
            inputs = measured_inputs(state, state.step)
            command = controller.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y).command
            state, outcome = world.step(command)
        outcomes[outcome] += 1
    fraction = outcomes[Outcome.SUCCESS] / sum(outcomes.values())
    print(f"teacher on I_test: {fraction:.0%} success (paper: 62 %); "
          + ", ".join(f"{outcome.name.lower()} {count}" for outcome, count in sorted(outcomes.items())))
    assert 0.0 < fraction < 1.0
