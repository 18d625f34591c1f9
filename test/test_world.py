"""The ball-interception world (lfd_sim/world.py): bounds, outcomes, time limit, refused initial
conditions, and its configuration read from config/lfd.yaml the way rcl reads it."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from lfd_learner.command import STOP, Command, Limits
from lfd_learner.parameter_file import ParameterFileError, node_parameters
from lfd_sim.dynamics import BallState, RobotState
from lfd_sim.world import (
    Bounds,
    InitialCondition,
    InvalidInitialCondition,
    Outcome,
    World,
    WorldConfig,
    WorldState,
    outcome_of,
)

CONFIG_FILE = Path(__file__).resolve().parents[1] / "config" / "lfd.yaml"
BOUNDS = Bounds(0.0, 5.0, -5.0, 5.0)
CONFIG = WorldConfig(dt=0.04, limits=Limits(), alpha=0.99, ball_speed_max=2.5, bounds=BOUNDS,
                     success_distance=0.3, time_limit=6.0)
INSIDE = (2.0, 1.0)
OUTSIDE = (5.5, 1.0)


def state(robot: tuple[float, float], ball: tuple[float, float], step: int = 1) -> WorldState:
    return WorldState(RobotState(*robot, 0.0, 0.0, 0.0), BallState(*ball, 0.0, 0.0), step)


@pytest.mark.parametrize("point", [(0.0, -5.0), (0.0, 5.0), (5.0, -5.0), (5.0, 5.0), (0.0, 0.0), (2.5, 5.0)])
def test_bounds_are_closed(point: tuple[float, float]) -> None:
    assert BOUNDS.contains(*point)


@pytest.mark.parametrize("point", [
    (math.nextafter(0.0, -1.0), 0.0), (math.nextafter(5.0, 6.0), 0.0),
    (1.0, math.nextafter(-5.0, -6.0)), (1.0, math.nextafter(5.0, 6.0)), (math.nan, 0.0),
])
def test_just_outside_the_bounds_is_out(point: tuple[float, float]) -> None:
    assert not BOUNDS.contains(*point)


def test_out_of_bounds_comes_before_success_before_timeout() -> None:
    last = CONFIG.max_steps
    # robot and ball out of bounds but touching, at the time limit: out of bounds
    assert outcome_of(state(OUTSIDE, (5.6, 1.0), last), CONFIG) is Outcome.OUT_OF_BOUNDS
    # only the ball out, right next to the robot on the boundary: out of bounds
    assert outcome_of(state((5.0, 1.0), OUTSIDE, last), CONFIG) is Outcome.OUT_OF_BOUNDS
    # both in, within the success distance, at the time limit: success
    assert outcome_of(state(INSIDE, (2.1, 1.0), last), CONFIG) is Outcome.SUCCESS
    # both in, far apart, at the time limit: timeout
    assert outcome_of(state(INSIDE, (4.0, 4.0), last), CONFIG) is Outcome.TIMEOUT
    assert outcome_of(state(INSIDE, (4.0, 4.0), last - 1), CONFIG) is Outcome.NONE


def test_success_is_strictly_below_the_success_distance() -> None:
    assert math.hypot(0.3, 0.0) == 0.3
    assert outcome_of(state((1.0, 0.0), (1.3, 0.0)), CONFIG) is Outcome.NONE
    assert outcome_of(state((1.0, 0.0), (math.nextafter(1.3, 0.0), 0.0)), CONFIG) is Outcome.SUCCESS


@pytest.mark.parametrize(("time_limit", "dt", "steps"), [(6.0, 0.04, 150), (1.0, 0.1, 10), (2.0, 1 / 30, 60)])
def test_max_steps_is_the_time_limit_in_steps(time_limit: float, dt: float, steps: int) -> None:
    config = WorldConfig(dt, Limits(), 0.99, 2.5, BOUNDS, 0.3, time_limit)
    assert config.max_steps == steps


def test_an_episode_times_out_at_max_steps() -> None:
    world = World(CONFIG)
    world.reset(InitialCondition(4.0, 4.0, 0.0, 0.0))
    outcomes = [world.step(STOP)[1] for _ in range(CONFIG.max_steps)]
    assert outcomes[:-1] == [Outcome.NONE] * (CONFIG.max_steps - 1)
    assert outcomes[-1] is Outcome.TIMEOUT
    assert world.state is not None and world.state.step == 150


def test_an_episode_ends_in_success_when_the_ball_arrives() -> None:
    """A ball rolling at 2 m/s straight at a robot at rest, from 1 m: 0.7 m to go at 0.08 m per
    step takes 9 steps without decay; with alpha = 0.99, 0.08 (1 - 0.99^k) / 0.01 > 0.7 from k = 10."""
    world = World(CONFIG)
    world.reset(InitialCondition(1.0, 0.0, -2.0, 0.0, robot_x=0.0))
    outcome = Outcome.NONE
    while outcome is Outcome.NONE and world.state.step < 20:
        new_state, outcome = world.step(STOP)
    assert outcome is Outcome.SUCCESS
    assert new_state.distance < 0.3
    assert new_state.step == 10


def test_reset_starts_at_rest_at_the_given_pose() -> None:
    world = World(CONFIG)
    started = world.reset(InitialCondition(3.0, 2.0, -1.0, -0.5, robot_x=1.0, robot_y=-1.0,
                                           robot_theta=0.5))
    assert started == WorldState(RobotState(1.0, -1.0, 0.5, 0.0, 0.0), BallState(3.0, 2.0, -1.0, -0.5), 0)
    assert world.state == started


def test_reset_wraps_the_heading_as_every_step_does() -> None:
    started = World(CONFIG).reset(InitialCondition(3.0, 2.0, -1.0, -0.5, robot_theta=1.5 * math.pi))
    assert started.robot.theta == pytest.approx(-0.5 * math.pi)


def test_step_before_reset_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        World(CONFIG).step(Command(1.0, 0.0))


@pytest.mark.parametrize(("initial", "reason"), [
    (InitialCondition(math.nan, 1.0, -1.0, -1.0), "non-finite"),
    (InitialCondition(1.0, 1.0, -math.inf, -1.0), "non-finite"),
    (InitialCondition(1.0, 1.0, -1.0, -1.0, robot_theta=math.nan), "non-finite"),
    (InitialCondition(3.0, 3.0, -2.0, -1.5), "speed 2.500"),  # exactly the limit: not below it
    (InitialCondition(3.0, 3.0, -2.5, -2.5), "speed 3.536"),
    (InitialCondition(5.1, 1.0, -1.0, 0.0), "out of bounds"),
    (InitialCondition(1.0, -5.01, -1.0, 0.0), "out of bounds"),
    (InitialCondition(1.0, 1.0, -1.0, 0.0, robot_x=-0.01), "out of bounds"),
    (InitialCondition(0.0, 0.0, 0.0, 0.0), "within the success distance"),  # an all-zero request
])
def test_invalid_initial_conditions_are_refused_and_leave_the_world_as_it_was(
        initial: InitialCondition, reason: str) -> None:
    world = World(CONFIG)
    running = world.reset(InitialCondition(4.0, 4.0, -1.0, -1.0))
    with pytest.raises(InvalidInitialCondition, match=reason):
        world.reset(initial)
    assert world.state is running


def test_initial_conditions_on_the_bounds_are_valid() -> None:
    World(CONFIG).reset(InitialCondition(5.0, 5.0, -1.0, -1.0, robot_x=0.0, robot_y=-5.0))


@pytest.mark.parametrize(("name", "value"), [
    ("dt", 0.0), ("alpha", 1.01), ("alpha", math.nan), ("ball_speed_max", 0.0),
    ("success_distance", -0.1), ("time_limit", 0.0),
])
def test_out_of_range_world_parameters_are_refused(name: str, value: float) -> None:
    parameters = {"dt": 0.04, "limits": Limits(), "alpha": 0.99, "ball_speed_max": 2.5, "bounds": BOUNDS,
                  "success_distance": 0.3, "time_limit": 6.0, name: value}
    with pytest.raises(ValueError, match=name):
        WorldConfig(**parameters)


def test_inverted_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match="bounds"):
        WorldConfig(0.04, Limits(), 0.99, 2.5, Bounds(5.0, 0.0, -5.0, 5.0), 0.3, 6.0)


def test_world_config_from_the_parameter_file() -> None:
    """The simulator's world from config/lfd.yaml: the Table 1 limits and the control rate come
    from the shared `/**` section, the rest from the simulator's own."""
    parameters = node_parameters(CONFIG_FILE, "simulator")
    assert WorldConfig.from_parameters(parameters) == CONFIG


def test_shared_section_first_then_the_nodes_own(tmp_path: Path) -> None:
    path = tmp_path / "params.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    alpha: 0.5\n    control_rate: 10\n    nested: {a: 1}\n"
        "simulator:\n  ros__parameters:\n    alpha: 0.9\n    flag: true\n"
        "/simulator:\n  ros__parameters:\n    x_max: 4.0\n"
        "teacher:\n  ros__parameters:\n    alpha: 0.1\n")
    assert node_parameters(path, "simulator") == {
        "alpha": 0.9, "control_rate": 10, "nested.a": 1, "flag": True, "x_max": 4.0}
    assert node_parameters(path, "teacher") == {"alpha": 0.1, "control_rate": 10, "nested.a": 1}
    assert node_parameters(path, "other") == {"alpha": 0.5, "control_rate": 10, "nested.a": 1}


def test_integer_parameters_are_taken_and_other_types_left_out() -> None:
    parameters = {**node_parameters(CONFIG_FILE, "simulator"), "control_rate": 25, "x_max": 5,
                  "stamped_cmd": True}
    assert WorldConfig.from_parameters(parameters) == CONFIG


@pytest.mark.parametrize(("text", "reason"), [
    ("- a list\n", "not a ROS 2 parameter file"),
    ("simulator:\n  alpha: 0.9\n", "no ros__parameters"),
    ("simulator: [unclosed\n", "cannot read"),
])
def test_malformed_parameter_files_are_refused(tmp_path: Path, text: str, reason: str) -> None:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    with pytest.raises(ParameterFileError, match=reason):
        node_parameters(path, "simulator")


def test_missing_parameter_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ParameterFileError, match="cannot read"):
        node_parameters(tmp_path / "missing.yaml", "simulator")
