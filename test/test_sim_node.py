"""The simulator node over real DDS: the installed executable in a process of its own, and a node
of the test process that resets it, drives it and listens to it.

Each simulator runs in a namespace of its own (topics, service and /clock), so that several can
run side by side; its parameters are config/lfd.yaml's, given in a generated parameter file for
the namespaced node with the test's few changes (rcl matches a file's `simulator` section only
to the node /simulator). In lockstep the test answers every state with the next command of a
fixed sequence, so that every run is exactly reproducible and comparable with the pure World.
lockstep_timeout is set far beyond any test's duration: the simulator never steps on its own,
however slowly a loaded machine lets the test answer.
"""

from __future__ import annotations

import math
import statistics
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments
from lfd_learner.command import STOP, Command
from lfd_learner.messages import odometry_from_msg, to_ns, to_time, twist_from_command
from lfd_learner.nodes import COMMAND_QOS, EVENT_QOS, INPUT_QOS
from lfd_learner.parameter_file import node_parameters
from lfd_sim.initial_conditions import load
from lfd_sim.messages import initial_condition_msg
from lfd_sim.world import InitialCondition, Outcome, World, WorldConfig, WorldState, measured_inputs
from nav_msgs.msg import Odometry
from rclpy.node import Node
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import Reset

REPO = Path(__file__).resolve().parents[1]
CONFIG_FILE = REPO / "config" / "lfd.yaml"
SETS_FILE = REPO / "config" / "initial_conditions.csv"
SIMULATOR_PARAMETERS = node_parameters(CONFIG_FILE, "simulator")
WORLD = WorldConfig.from_parameters(SIMULATOR_PARAMETERS)
SETS = load(SETS_FILE)
DT_NS = round(WORLD.dt * 1e9)
TIMEOUT = 60.0  # s: generous, for a machine shared with other test sessions
# A condition of I_test on which the random commands below give a long episode (checked).
CONDITION = SETS["test"][4]
# Seeded random commands, often beyond Table 1's limits, reversing and turning hard.
_rng = np.random.default_rng(2007)
COMMANDS = [Command(float(v), float(omega))
            for v, omega in zip(_rng.uniform(-1.0, 3.0, 200), _rng.uniform(-5.0, 5.0, 200), strict=True)]
# Bad commands among good ones: what is not finite is taken as a stop, the rest is clamped.
BAD = [Command(math.nan, 0.0), Command(0.5, math.nan), Command(math.inf, 0.0), Command(1e9, 1e9),
       Command(-math.inf, math.inf), Command(-1e9, -1e9), Command(1e9, -1e9)]
BAD_COMMANDS = [c for pair in zip(COMMANDS, BAD * 3, strict=False) for c in pair] + COMMANDS[len(BAD) * 3:]
# Conditions given explicitly: a ball leaving the bounds at step 2 (0.1 m from x = 0, 0.096 m a step)...
LEAVING = InitialCondition(0.1, 2.0, -2.4, 0.0)
# ... and one where nothing happens for a long time.
QUIET = InitialCondition(4.5, 4.5, -0.05, -0.05)


def parameter_file(directory: Path, namespace: str, overrides: dict[str, object]) -> Path:
    document = yaml.safe_load(CONFIG_FILE.read_text())
    parameters = {**document["simulator"]["ros__parameters"], "initial_conditions": str(SETS_FILE),
                  "lockstep_timeout": 3600.0, **overrides}
    path = directory / f"{namespace.strip('/')}.yaml"
    path.write_text(yaml.safe_dump({"/**": document["/**"],
                                    f"{namespace}/simulator": {"ros__parameters": parameters}}))
    return path


@dataclass
class Trajectory:
    """One episode as the test received it: a state per step."""

    start: EpisodeEvent
    end: EpisodeEvent
    odometry: list[Odometry]
    balls: list[PoseStamped]

    def values(self) -> list[tuple[float, ...]]:
        """Every number of every state, stamps relative to the episode's start."""
        start_ns = to_ns(self.start.start_stamp)
        return [(to_ns(o.header.stamp) - start_ns, o.pose.pose.position.x, o.pose.pose.position.y,
                 o.pose.pose.position.z, o.pose.pose.orientation.x, o.pose.pose.orientation.y,
                 o.pose.pose.orientation.z, o.pose.pose.orientation.w, o.twist.twist.linear.x,
                 o.twist.twist.angular.z, to_ns(b.header.stamp) - start_ns, b.pose.position.x,
                 b.pose.position.y) for o, b in zip(self.odometry, self.balls, strict=True)]


@dataclass
class Simulator:
    """A simulator process and the test node's publisher, subscriptions and client for it."""

    node: Node
    process: NodeProcess
    namespace: str
    stamped: bool
    lock: threading.Lock = field(default_factory=threading.Lock)
    odometry: dict[int, Odometry] = field(default_factory=dict)  # by stamp
    balls: dict[int, PoseStamped] = field(default_factory=dict)
    arrivals: list[tuple[float, Odometry]] = field(default_factory=list)  # (monotonic s, message)
    events: dict[tuple[int, int], EpisodeEvent] = field(default_factory=dict)  # (episode, event)
    event_order: list[tuple[int, int]] = field(default_factory=list)  # as they arrived

    def __post_init__(self) -> None:
        ns = self.namespace
        self.publisher = self.node.create_publisher(
            TwistStamped if self.stamped else Twist, f"{ns}/cmd_vel", COMMAND_QOS)
        self.node.create_subscription(Odometry, f"{ns}/odom", self._on_odometry, INPUT_QOS)
        self.node.create_subscription(PoseStamped, f"{ns}/ball", self._on_ball, INPUT_QOS)
        self.node.create_subscription(EpisodeEvent, f"{ns}/lfd/episode", self._on_event, EVENT_QOS)
        self.client = self.node.create_client(Reset, f"{ns}/simulator/reset")

    def _on_odometry(self, msg: Odometry) -> None:
        with self.lock:
            self.odometry[to_ns(msg.header.stamp)] = msg
            self.arrivals.append((time.monotonic(), msg))

    def _on_ball(self, msg: PoseStamped) -> None:
        with self.lock:
            self.balls[to_ns(msg.header.stamp)] = msg

    def _on_event(self, msg: EpisodeEvent) -> None:
        with self.lock:
            self.events[(msg.episode_id, msg.event)] = msg
            self.event_order.append((msg.episode_id, msg.event))

    def state(self, stamp_ns: int) -> tuple[Odometry, PoseStamped] | None:
        with self.lock:
            if stamp_ns in self.odometry and stamp_ns in self.balls:
                return self.odometry[stamp_ns], self.balls[stamp_ns]
        return None

    def event(self, episode_id: int, event: int) -> EpisodeEvent | None:
        with self.lock:
            return self.events.get((episode_id, event))

    def reset(self, phase: str = "test", set_name: str = "", index: int = 0,
              initial: InitialCondition | None = None) -> Reset.Response:
        request = Reset.Request(phase=phase, set=set_name, index=index)
        if initial is not None:
            request.initial_condition = initial_condition_msg(initial)
        return call_service(self.client, request, TIMEOUT)

    def send(self, command: Command, stamp_ns: int) -> None:
        twist = twist_from_command(command)
        if self.stamped:
            msg = TwistStamped(twist=twist)
            msg.header.stamp = to_time(stamp_ns)
            msg.header.frame_id = "base_link"
            self.publisher.publish(msg)
        else:
            self.publisher.publish(twist)

    def connect(self) -> None:
        """Wait until the simulator serves resets and the test's topics are matched both ways: a
        first episode's START and first state (published during the reset) have arrived."""
        assert wait_for(lambda: self.publisher.get_subscription_count() > 0, TIMEOUT), \
            f"no simulator subscribes to {self.namespace}/cmd_vel; log: {self.process.log_path}"
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            response = self.reset(initial=QUIET)
            assert response.success, response.message
            if wait_for(lambda response=response: self.state(to_ns(response.start_stamp))
                        and self.event(response.episode_id, EpisodeEvent.START), timeout=5.0):
                return
        raise AssertionError(f"no state from the simulator in {self.namespace}")

    def drive(self, response: Reset.Response, commands: Sequence[Command],
              before: Callable[[int], None] | None = None) -> Trajectory:
        """Lockstep: answer each state of the episode the reset started with the next command,
        stamped with that state's stamp, until its END. before(stamp) runs before each answer."""
        assert response.success, response.message
        episode_id, stamp_ns = response.episode_id, to_ns(response.start_stamp)
        odometry, balls = [], []
        for command in [*commands, None]:
            def arrived(stamp_ns: int = stamp_ns) -> bool:
                end = self.event(episode_id, EpisodeEvent.END)
                return bool(self.state(stamp_ns) or (end and to_ns(end.end_stamp) < stamp_ns))
            assert wait_for(arrived, TIMEOUT), f"no state at {stamp_ns} ns in {self.namespace}"
            state = self.state(stamp_ns)
            if state is None:
                break  # the episode ended with the state before
            odometry.append(state[0])
            balls.append(state[1])
            end = self.event(episode_id, EpisodeEvent.END)
            if end is not None and to_ns(end.end_stamp) == stamp_ns:
                break
            assert command is not None, "the episode outlasted the commands"
            if before is not None:
                before(stamp_ns)
            self.send(command, stamp_ns)
            stamp_ns += DT_NS
        end = wait_for(lambda: self.event(episode_id, EpisodeEvent.END), TIMEOUT)
        assert end is not None, f"no END of episode {episode_id}"
        return Trajectory(self.event(episode_id, EpisodeEvent.START), end, odometry, balls)


@pytest.fixture(scope="module")
def test_node() -> Iterator[Node]:
    with spinning_node("sim_node_test") as node:
        yield node


@pytest.fixture(scope="module")
def start(test_node: Node, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Simulator]]:
    """start(namespace, **parameters): a simulator, connected; all are stopped after the module."""
    directory = tmp_path_factory.mktemp("simulators")
    processes: list[NodeProcess] = []

    def start_simulator(namespace: str, **overrides: object) -> Simulator:
        arguments = ros_arguments([parameter_file(directory, namespace, overrides)],
                                  remaps={"__ns": namespace, "/clock": f"{namespace}/clock"})
        process = node_process("lfd_sim", "simulator", arguments=arguments, log_dir=directory,
                               name=f"simulator_{namespace.strip('/')}").start()
        processes.append(process)
        simulator = Simulator(test_node, process, namespace, bool(overrides.get("stamped_cmd")))
        simulator.connect()
        return simulator

    yield start_simulator
    for process in reversed(processes):
        process.stop()


@pytest.fixture(scope="module")
def lockstep(start: Callable[..., Simulator]) -> Simulator:
    return start("/lockstep", clock_mode="lockstep", stamped_cmd=True)


@pytest.fixture(scope="module")
def lockstep_twist(start: Callable[..., Simulator]) -> Simulator:
    return start("/lockstep_twist", clock_mode="lockstep", stamped_cmd=False)


@pytest.fixture(scope="module")
def realtime(start: Callable[..., Simulator]) -> Simulator:
    return start("/realtime", clock_mode="realtime", stamped_cmd=False)


def world_run(initial: InitialCondition, commands: Sequence[Command]) -> tuple[list[WorldState], Outcome]:
    """The pure World driven by the commands as the simulator takes them (not finite: a stop)."""
    world = World(WORLD)
    states, outcome = [world.reset(initial)], Outcome.NONE
    for command in commands:
        state, outcome = world.step(command if command.is_finite() else STOP)
        states.append(state)
        if outcome is not Outcome.NONE:
            break
    return states, outcome


def assert_matches_world(trajectory: Trajectory, initial: InitialCondition,
                         commands: Sequence[Command]) -> None:
    """Pose (through the odometry's quaternion, as every controller reads it), speeds and ball of
    every state equal the World's bit for bit; stamps are dt apart; END tells the World's outcome."""
    states, outcome = world_run(initial, commands)
    assert len(trajectory.odometry) == len(states)
    start_ns = to_ns(trajectory.start.start_stamp)
    for step, state in enumerate(states):
        odometry, ball = trajectory.odometry[step], trajectory.balls[step]
        expected = measured_inputs(state, start_ns + step * DT_NS)
        received = odometry_from_msg(odometry)
        assert received.stamp_ns == expected.stamp_ns == to_ns(ball.header.stamp)
        assert received.pose == expected.robot, f"step {step}"
        twist = odometry.twist.twist
        assert (twist.linear.x, twist.angular.z) == (state.robot.v, state.robot.omega), f"step {step}"
        position = ball.pose.position
        assert (position.x, position.y) == (expected.ball_x, expected.ball_y), f"step {step}"
    assert trajectory.end.outcome == outcome
    assert trajectory.end.steps == len(states) - 1
    assert to_ns(trajectory.end.end_stamp) == to_ns(trajectory.odometry[-1].header.stamp)


def ignored_commands(simulator: Simulator) -> Callable[[int], None]:
    """Before each answer, wild commands stamped for the step before and the step after: the
    simulator must take only the command stamped for the current step."""
    def send(stamp_ns: int) -> None:
        simulator.send(Command(1e9, -1e9), stamp_ns - DT_NS)
        simulator.send(Command(-1e9, 1e9), stamp_ns + DT_NS)
    return send


def test_lockstep_is_deterministic_and_is_the_pure_world(
        lockstep: Simulator, start: Callable[..., Simulator]) -> None:
    """The same commands from the same condition: twice through one simulator (two resets), once
    through a fresh one, give the same states bit for bit, and those are the pure World's."""
    wild = ignored_commands(lockstep)
    first = lockstep.drive(lockstep.reset("test", "test", CONDITION.index), COMMANDS, wild)
    again = lockstep.drive(lockstep.reset("test", "test", CONDITION.index), COMMANDS, wild)
    fresh_simulator = start("/fresh", clock_mode="lockstep", stamped_cmd=True)
    fresh = fresh_simulator.drive(fresh_simulator.reset("test", "test", CONDITION.index), COMMANDS)
    fresh_simulator.process.stop()
    assert len(first.odometry) > 50, "choose a condition that lasts: this one ends too soon"
    assert first.values() == again.values() == fresh.values()
    assert_matches_world(first, CONDITION, COMMANDS)


def test_plain_twist_in_lockstep_is_the_pure_world(lockstep_twist: Simulator) -> None:
    trajectory = lockstep_twist.drive(lockstep_twist.reset("test", "test", CONDITION.index), COMMANDS)
    assert_matches_world(trajectory, CONDITION, COMMANDS)


@pytest.mark.parametrize("simulator_name", ["lockstep", "lockstep_twist"])
def test_bad_commands_stop_or_are_clamped(simulator_name: str, request: pytest.FixtureRequest) -> None:
    """NaN, infinite and absurd (1e9) commands: the robot's state stays finite and within the
    limits (a stop for what is not finite, clamping for the rest), and the node goes on."""
    simulator: Simulator = request.getfixturevalue(simulator_name)
    trajectory = simulator.drive(simulator.reset("test", "test", CONDITION.index), BAD_COMMANDS)
    assert len(trajectory.odometry) > 2 * len(BAD), "the episode ended before all bad commands"
    assert_matches_world(trajectory, CONDITION, BAD_COMMANDS)
    limits = WORLD.limits
    speeds = [(o.twist.twist.linear.x, o.twist.twist.angular.z) for o in trajectory.odometry]
    for (v0, w0), (v1, w1) in zip(speeds, speeds[1:], strict=False):
        assert abs(v1) <= limits.v_max and abs(w1) <= limits.omega_max
        assert abs(v1 - v0) <= limits.v_dot_max * WORLD.dt + 1e-12
        assert abs(w1 - w0) <= limits.omega_dot_max * WORLD.dt + 1e-12
    assert simulator.process.poll() is None
    assert simulator.reset("test", "test", 0).success


def test_episode_events_and_resets_by_set_and_explicitly(lockstep: Simulator) -> None:
    stored = SETS["test"][3]
    response = lockstep.reset("test", "test", 3)
    assert response.success, response.message
    assert response.initial_condition == initial_condition_msg(stored)
    # Three steps, then a reset: the running episode ends ABORTED.
    start_ns = to_ns(response.start_stamp)
    for step in range(3):
        assert wait_for(lambda step=step: lockstep.state(start_ns + step * DT_NS), TIMEOUT)
        lockstep.send(STOP, start_ns + step * DT_NS)
    assert wait_for(lambda: lockstep.state(start_ns + 3 * DT_NS), TIMEOUT)

    explicit = InitialCondition(2.0, -1.0, -2.0, 0.0, robot_x=1.0, robot_y=-1.0, robot_theta=0.5)
    second = lockstep.reset("critique", initial=explicit)
    assert second.success, second.message
    assert second.episode_id == response.episode_id + 1
    assert second.initial_condition == initial_condition_msg(explicit)
    first_start = wait_for(lambda: lockstep.event(response.episode_id, EpisodeEvent.START), TIMEOUT)
    first_end = wait_for(lambda: lockstep.event(response.episode_id, EpisodeEvent.END), TIMEOUT)
    assert (first_start.phase, first_start.initial_condition) == ("test", initial_condition_msg(stored))
    assert first_start.outcome == EpisodeEvent.OUTCOME_NONE
    assert (first_start.steps, to_ns(first_start.end_stamp)) == (0, 0)
    assert to_ns(first_start.start_stamp) == start_ns
    assert first_end.outcome == EpisodeEvent.OUTCOME_ABORTED
    assert (first_end.steps, to_ns(first_end.end_stamp)) == (3, start_ns + 3 * DT_NS)
    assert first_end.initial_condition == first_start.initial_condition
    # The lockstep clock leaves reset_gap between one episode's last state and the next's first.
    assert to_ns(second.start_stamp) == start_ns + 3 * DT_NS + 1_000_000_000

    # The explicit episode: the ball rolls straight at the robot, which waits: a success.
    trajectory = lockstep.drive(second, [STOP] * 40)
    assert trajectory.start.phase == "critique"
    assert trajectory.start.initial_condition == initial_condition_msg(explicit)
    assert trajectory.end.outcome == EpisodeEvent.OUTCOME_SUCCESS
    assert_matches_world(trajectory, explicit, [STOP] * 40)
    order = [(episode, event) for episode, event in lockstep.event_order
             if episode in (response.episode_id, second.episode_id)]
    assert order == [(response.episode_id, EpisodeEvent.START), (response.episode_id, EpisodeEvent.END),
                     (second.episode_id, EpisodeEvent.START), (second.episode_id, EpisodeEvent.END)]


@pytest.mark.parametrize(("request_fields", "reason"), [
    ({"phase": "practice", "set_name": "test"}, "unknown phase 'practice'"),
    ({"set_name": "validation"}, "unknown set 'validation'"),
    ({"set_name": "test", "index": 100}, "index 100 does not exist"),
    ({"set_name": "train", "index": 500}, "index 500 does not exist"),
    ({"initial": InitialCondition(math.nan, 1.0, -1.0, -1.0)}, "non-finite"),
    ({"initial": InitialCondition(3.0, 3.0, -2.4, -2.4)}, "ball speed 3.394"),
    ({"initial": InitialCondition(3.0, 6.0, -1.0, -1.0)}, "out of bounds"),
    ({"initial": InitialCondition(0.0, 0.0, 0.0, 0.0)}, "within the success distance"),
])
def test_bad_resets_are_refused_and_the_running_episode_goes_on(
        lockstep: Simulator, request_fields: dict, reason: str) -> None:
    running = lockstep.reset("test", "test", 0)
    start_ns = to_ns(running.start_stamp)
    assert wait_for(lambda: lockstep.state(start_ns), TIMEOUT)
    lockstep.send(COMMANDS[0], start_ns)
    assert wait_for(lambda: lockstep.state(start_ns + DT_NS), TIMEOUT)

    refused = lockstep.reset(**{"phase": "test", **request_fields})
    assert not refused.success
    assert reason in refused.message

    # The episode runs on from where it was: its next step comes, no event came in between.
    lockstep.send(COMMANDS[1], start_ns + DT_NS)
    assert wait_for(lambda: lockstep.state(start_ns + 2 * DT_NS), TIMEOUT)
    assert lockstep.event(running.episode_id, EpisodeEvent.END) is None
    assert lockstep.event(running.episode_id + 1, EpisodeEvent.START) is None
    states, _ = world_run(SETS["test"][0], COMMANDS[:2])
    received = odometry_from_msg(lockstep.state(start_ns + 2 * DT_NS)[0])
    assert received.pose == measured_inputs(states[2], 0).robot


def test_lockstep_commands_between_episodes_are_ignored(lockstep: Simulator) -> None:
    trajectory = lockstep.drive(lockstep.reset("test", initial=LEAVING), [Command(1.0, 1.0)] * 10)
    assert trajectory.end.outcome == EpisodeEvent.OUTCOME_OUT_OF_BOUNDS
    last_ns = to_ns(trajectory.end.end_stamp)
    for stamp_ns in (last_ns, last_ns + DT_NS):
        lockstep.send(Command(1.5, 2.0), stamp_ns)
    # Nothing steps: no state after the END (waiting a while; a state would come within ms).
    assert wait_for(lambda: lockstep.state(last_ns + DT_NS), timeout=1.0) is None
    assert lockstep.process.poll() is None
    # The next episode starts at rest and follows its own commands only.
    again = lockstep.drive(lockstep.reset("test", "test", CONDITION.index), COMMANDS)
    assert_matches_world(again, CONDITION, COMMANDS)


def test_realtime_publishes_at_the_control_rate_in_rep_105_frames(realtime: Simulator) -> None:
    """A timing requirement, so with slack: over 2 s of wall time, between half and one and a
    half times the 25 Hz control rate, and a median stamp interval within 10 ms of 40 ms (a
    loaded machine delays some ticks; the median does not move with a few)."""
    response = realtime.reset("test", initial=QUIET)
    assert response.success, response.message
    begin = time.monotonic()
    while time.monotonic() < begin + 2.5:  # drive straight ahead at 0.5 m/s, as a teleop would
        realtime.send(Command(0.5, 0.0), 0)
        time.sleep(0.04)
    start_ns = to_ns(response.start_stamp)
    with realtime.lock:
        window = [msg for arrival, msg in realtime.arrivals
                  if begin + 0.25 <= arrival < begin + 2.25 and to_ns(msg.header.stamp) >= start_ns]
        balls = [realtime.balls.get(to_ns(msg.header.stamp)) for msg in window]
    assert 25 <= len(window) <= 75, f"{len(window)} odometry messages in 2 s"
    stamps = [to_ns(msg.header.stamp) for msg in window]
    assert abs(statistics.median(np.diff(stamps)) - DT_NS) <= 10_000_000
    for odometry, ball in zip(window, balls, strict=True):
        assert (odometry.header.frame_id, odometry.child_frame_id) == ("odom", "base_link")
        assert ball is not None and ball.header.frame_id == "odom"
    last = window[-1]
    assert last.twist.twist.linear.x == pytest.approx(0.5)
    assert last.pose.pose.position.x > 0.2 and last.pose.pose.position.y == 0.0


def test_realtime_stops_the_robot_when_commands_stop(realtime: Simulator) -> None:
    """The watchdog of a base driver: after 1 s of 0.5 m/s commands at the control rate the
    commands stop; the robot keeps the last command for cmd_timeout (the simulator times it from
    the command's arrival, after it was sent), then decelerates at v_dot_max to rest. Stamps and
    the test's time.time_ns() are both the machine's system clock. The slack, for a loaded
    machine, covers the last command's delivery and the tick period."""
    cmd_timeout_ns = round(SIMULATOR_PARAMETERS["cmd_timeout"] * 1e9)
    braking_ns = round(0.5 / WORLD.limits.v_dot_max * 1e9)
    slack_ns = 1_000_000_000
    response = realtime.reset("test", initial=QUIET)
    assert response.success, response.message
    begin = time.monotonic()
    while True:
        last_sent_ns = time.time_ns()
        realtime.send(Command(0.5, 0.0), 0)
        if time.monotonic() >= begin + 1.0:
            break
        time.sleep(WORLD.dt)

    def after_last_command() -> list[tuple[int, float]]:
        with realtime.lock:
            return sorted((stamp, msg.twist.twist.linear.x) for stamp, msg in realtime.odometry.items()
                          if stamp > last_sent_ns)

    stop_ns = wait_for(lambda: next((stamp for stamp, v in after_last_command() if v == 0.0), None), TIMEOUT)
    assert stop_ns is not None, "the robot never stopped after the commands stopped"
    end = realtime.event(response.episode_id, EpisodeEvent.END)
    assert end is None or to_ns(end.end_stamp) >= stop_ns, "the episode ended before the robot stopped"
    moving = [v for stamp, v in after_last_command() if stamp <= last_sent_ns + cmd_timeout_ns]
    assert moving, "no state within cmd_timeout of the last command"
    assert moving == pytest.approx([0.5] * len(moving))
    assert stop_ns - last_sent_ns <= cmd_timeout_ns + braking_ns + slack_ns, \
        f"stopped {(stop_ns - last_sent_ns) / 1e9:.3f} s after the last command"


def test_realtime_commands_between_episodes_are_ignored(realtime: Simulator) -> None:
    """After the END, the simulator publishes the final pose with a zero twist at the control
    rate, like a base at rest, and commands do not move it."""
    response = realtime.reset("test", initial=LEAVING)

    def commanded_until_end() -> EpisodeEvent | None:  # the robot moving as the episode ends
        realtime.send(Command(1.0, 0.5), 0)
        return realtime.event(response.episode_id, EpisodeEvent.END)
    end = wait_for(commanded_until_end, TIMEOUT, interval=0.04)
    assert end is not None and end.outcome == EpisodeEvent.OUTCOME_OUT_OF_BOUNDS
    end_ns = to_ns(end.end_stamp)

    def after_end() -> list[Odometry]:
        with realtime.lock:
            return [msg for stamp, msg in realtime.odometry.items() if stamp > end_ns]

    def commanded_until_ten_states_after_end() -> bool:
        realtime.send(Command(1.5, 2.0), 0)
        return len(after_end()) >= 10
    assert wait_for(commanded_until_ten_states_after_end, TIMEOUT, interval=0.04)
    final = wait_for(lambda: realtime.odometry.get(end_ns), TIMEOUT)
    assert final.twist.twist.linear.x != 0.0
    for msg in after_end():
        assert msg.pose.pose == final.pose.pose
        assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.0, 0.0)
    last_ns = to_ns(after_end()[-1].header.stamp)
    with realtime.lock:
        assert realtime.balls[last_ns].pose == realtime.balls[end_ns].pose
    assert realtime.process.poll() is None
    assert realtime.reset("test", "test", 0).success


def test_realtime_publishes_the_robot_at_rest_before_the_first_episode(
        test_node: Node, tmp_path: Path) -> None:
    """Like a base driver: odometry at the control rate from the start, the robot at the odom
    origin with a zero twist; no ball before an episode has placed one."""
    namespace = "/at_rest"
    arguments = ros_arguments([parameter_file(tmp_path, namespace, {"clock_mode": "realtime"})],
                              remaps={"__ns": namespace})
    process = node_process("lfd_sim", "simulator", arguments=arguments, log_dir=tmp_path).start()
    try:
        simulator = Simulator(test_node, process, namespace, False)
        assert wait_for(lambda: len(simulator.odometry) >= 5, TIMEOUT), "no odometry before an episode"
        with simulator.lock:
            resting = list(simulator.odometry.values())
            assert not simulator.balls
    finally:
        process.stop()
    for msg in resting:
        position, twist = msg.pose.pose.position, msg.twist.twist
        assert (position.x, position.y, msg.pose.pose.orientation.w) == (0.0, 0.0, 1.0)
        assert (twist.linear.x, twist.angular.z) == (0.0, 0.0)
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
