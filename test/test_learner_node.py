"""The learner node over real DDS: the learner runs as a process (as `ros2 run` starts it) and
a node of the test stands in for its world, publishing /clock, episodes, odometry and ball
poses and taking the commands, decisions and memory status; for a demonstration, the real
simulator and teacher run with it.

Most tests run on sim time that the test advances one step at a time, publishing /clock at
each step's stamp: the learner's inputs are then never stale, and every step's answer is
awaited before the next step, so what is checked is exact (each command, each decision, the
memory file's bytes) and does not depend on the machine's load. Decisions are compared with
the pure pipeline (Controller over NearestNeighbourPolicy) fed the same inputs. The one timing
requirement, the stop on stale inputs, runs on the wall clock (see its test).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments, wait_for_endpoints
from lfd_learner.command import STOP, Command, Limits, limit_command
from lfd_learner.controller import Controller, InvalidObservation, Step
from lfd_learner.critique_update import CritiquedStep, critique_update
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.geometry import Pose2D, quaternion_from_yaw
from lfd_learner.inputs import Inputs, pair
from lfd_learner.memory import APPROVED, OMEGA, Memory, Trajectory, V
from lfd_learner.memory_file import load_memory, memory_bytes, save_memory
from lfd_learner.messages import ball_from_msg, command_from_twist, odometry_from_msg, to_ns, to_time
from lfd_learner.nodes import EVENT_QOS, INPUT_QOS, STATUS_QOS
from lfd_learner.observations import ObservationTracker
from lfd_learner.operators import LEAD, Advice
from lfd_learner.policy import NearestNeighbourPolicy
from nav_msgs.msg import Odometry as OdometryMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import call_service, spinning_node, wait_for
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from lfd_msgs.msg import Approval, Decision, DemonstrationEvent, EpisodeEvent, MemoryStatus
from lfd_msgs.srv import ApplyCritique, Approve, Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
DT = 0.04  # config/lfd.yaml: control_rate 25 Hz
DT_NS = 40_000_000
LIMITS = Limits()
TIMEOUT = 30.0  # s to wait for anything over DDS: generous, as the machine is shared
RECEIVED = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class State:
    """One step's inputs as the world gives them."""

    robot: Pose2D
    ball_x: float
    ball_y: float
    frame_id: str = "odom"


def states(count: int, seed: int = 0) -> list[State]:
    """A smooth made-up run: the robot curving forward, the ball rolling towards it."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0.5, 1.5, 2)
    return [State(Pose2D(0.04 * i, 0.3 * math.sin(0.05 * a * i), 0.4 * math.sin(0.04 * b * i)),
                  3.0 - 0.03 * i, 1.5 - 0.02 * a * i) for i in range(count)]


def synthetic_memory(seed: int = 1) -> Memory:
    """A memory of three demonstrations over runs like states(), with actions within the limits."""
    rng = np.random.default_rng(seed)
    demonstrations = []
    for trajectory_id in (1, 2, 3):
        tracker = ObservationTracker()
        run = states(60, seed + trajectory_id)
        observations = np.array([tracker.observe(s.robot, s.ball_x, s.ball_y) for s in run])
        actions = np.zeros((len(run), 2))
        actions[:, OMEGA] = rng.uniform(-0.28, 0.28, len(run))
        actions[:, V] = rng.uniform(-0.05, 0.12, len(run))
        demonstrations.append((trajectory_id, Trajectory(observations, actions)))
    return Memory.from_demonstrations(demonstrations)


def messages(stamp_ns: int, state: State) -> tuple[OdometryMsg, PoseStamped]:
    odometry = OdometryMsg()
    odometry.header.stamp = to_time(stamp_ns)
    odometry.header.frame_id = "odom"
    odometry.child_frame_id = "base_link"
    odometry.pose.pose.position.x, odometry.pose.pose.position.y = state.robot.x, state.robot.y
    o = odometry.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(state.robot.theta)
    ball = PoseStamped()
    ball.header.stamp = to_time(stamp_ns)
    ball.header.frame_id = state.frame_id
    ball.pose.position.x, ball.pose.position.y = state.ball_x, state.ball_y
    ball.pose.orientation.w = 1.0
    return odometry, ball


def stamp_of(episode_start_ns: int, i: int) -> int:
    return episode_start_ns + i * DT_NS


class World:
    """The learner's world, played by the test node."""

    def __init__(self, node: Node, stamped: bool = True) -> None:
        self.node = node
        self.stamped = stamped
        self.clock = node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        self.episodes = node.create_publisher(EpisodeEvent, "lfd/episode", EVENT_QOS)
        self.odom = node.create_publisher(OdometryMsg, "odom", INPUT_QOS)
        self.ball = node.create_publisher(PoseStamped, "ball", INPUT_QOS)
        # (stamp, command) in arrival order; the stamp is None for plain Twist
        self.commands: list[tuple[int | None, Command]] = []
        self.decisions: list[Decision] = []
        self.statuses: list[MemoryStatus] = []
        self.outputs = (
            node.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_command,
                                     RECEIVED),
            node.create_subscription(Decision, "lfd/decision", self.decisions.append, RECEIVED),
        )
        node.create_subscription(MemoryStatus, "lfd/memory", self.statuses.append, STATUS_QOS)
        self.enable_client = node.create_client(SetBool, "/learner/enable")
        self.critique_client = node.create_client(ApplyCritique, "/learner/apply_critique")
        self.approve_client = node.create_client(Approve, "/learner/approve")
        self.approvals: list[Approval] = []
        node.create_subscription(Approval, "lfd/approval", self.approvals.append, EVENT_QOS)

    def _on_command(self, msg: TwistStamped | Twist) -> None:
        self.commands.append((to_ns(msg.header.stamp) if self.stamped else None, command_from_twist(msg)))

    def wait_for_learner(self, revision: int | None = None, sim_time: bool = True) -> MemoryStatus:
        """Until a learner is up and matched both ways; its (latched) memory status."""
        status = wait_for(lambda: [s for s in self.statuses
                                   if revision is None or s.revision == revision], TIMEOUT)
        assert status, "no memory status from the learner"
        inputs = (self.odom, self.ball, self.episodes, *((self.clock,) if sim_time else ()))
        matched = wait_for(lambda: all(p.get_subscription_count() > 0 for p in inputs)
                           and all(o.get_publisher_count() > 0 for o in self.outputs), TIMEOUT)
        assert matched, "the learner's inputs and outputs are not matched"
        return status[-1]

    def wait_for_learner_gone(self) -> None:
        """Until no learner is matched any more: the next one to match is a new one."""
        gone = wait_for(lambda: all(o.get_publisher_count() == 0 for o in self.outputs), TIMEOUT)
        assert gone, "the stopped learner is still matched"

    def publish(self, stamp_ns: int, state: State) -> None:
        """One step: the clock at the step's stamp, then the odometry and the ball pose."""
        self.clock.publish(Clock(clock=to_time(stamp_ns)))
        odometry, ball = messages(stamp_ns, state)
        self.odom.publish(odometry)
        self.ball.publish(ball)

    def commands_at(self, stamp_ns: int) -> list[Command]:
        return [command for stamp, command in list(self.commands) if stamp == stamp_ns]

    def step(self, stamp_ns: int, state: State) -> Command:
        """Publish a step and wait for its command."""
        self.publish(stamp_ns, state)
        commands = wait_for(lambda: self.commands_at(stamp_ns), TIMEOUT)
        assert commands, f"no command for the step stamped {stamp_ns}"
        return commands[0]

    def episode_event(self, event: int, episode_id: int, phase: str, start_ns: int,
                      end_ns: int = 0, steps: int = 0) -> None:
        msg = EpisodeEvent(event=event, episode_id=episode_id, phase=phase,
                           start_stamp=to_time(start_ns), end_stamp=to_time(end_ns), steps=steps)
        if event == EpisodeEvent.END:
            msg.outcome = EpisodeEvent.OUTCOME_TIMEOUT
        self.episodes.publish(msg)

    def start_episode(self, episode_id: int, start_ns: int, phase: str = "test") -> None:
        self.clock.publish(Clock(clock=to_time(start_ns)))
        self.episode_event(EpisodeEvent.START, episode_id, phase, start_ns)

    def end_episode(self, episode_id: int, start_ns: int, steps: int, phase: str = "test") -> None:
        """END after `steps` driven steps; the last state (never published) is stamped after them."""
        self.episode_event(EpisodeEvent.END, episode_id, phase, start_ns,
                           stamp_of(start_ns, steps), steps)

    def run_episode(self, episode_id: int, start_ns: int, run: Sequence[State]) -> list[Decision]:
        """A whole episode the learner drives; its decisions."""
        self.start_episode(episode_id, start_ns)
        for i, state in enumerate(run):
            self.step(stamp_of(start_ns, i), state)
        self.end_episode(episode_id, start_ns, len(run))
        return self.wait_for_decisions(episode_id, len(run))

    def wait_for_decisions(self, episode_id: int, count: int) -> list[Decision]:
        def of_episode() -> list[Decision]:
            return [d for d in list(self.decisions) if d.episode_id == episode_id]
        assert wait_for(lambda: len(of_episode()) >= count, TIMEOUT), "decisions missing"
        return of_episode()

    def enable(self, on: bool) -> SetBool.Response:
        return call_service(self.enable_client, SetBool.Request(data=on), TIMEOUT)

    def critique(self, episode_id: int, steps: Sequence[int], g: Sequence[float],
                 operators: Sequence[str] = (), strengths: Sequence[float] = ()) -> ApplyCritique.Response:
        request = ApplyCritique.Request(episode_id=episode_id, steps=list(steps), g=list(g),
                                        operator_name=list(operators), strength=list(strengths))
        return call_service(self.critique_client, request, TIMEOUT)

    def approve(self, episode_id: int) -> Approve.Response:
        request = Approve.Request(episode_id=episode_id, source="test")
        return call_service(self.approve_client, request, TIMEOUT)


@pytest.fixture
def world() -> Iterator[World]:
    with spinning_node("learner_test") as node:
        yield World(node)


def start_learner(node_processes: list, log_dir: Path, memory_file: Path, name: str = "learner",
                  **parameters: object) -> NodeProcess:
    parameters = {"memory_file": str(memory_file), "stamped_cmd": True, "use_sim_time": True,
                  **parameters}
    process = node_process("lfd_learner", "learner", name=name, log_dir=log_dir,
                           arguments=ros_arguments([PARAMETERS], parameters, node_name="learner"))
    node_processes.append(process.start())
    return process


def saved_memory(tmp_path: Path, memory: Memory | None = None) -> Path:
    path = tmp_path / "memory.npz"
    save_memory(memory or synthetic_memory(), path)
    return path


def inputs_of(stamp_ns: int, state: State) -> Inputs:
    """The inputs the learner takes from a step's messages (the heading through its quaternion)."""
    odometry, ball = messages(stamp_ns, state)
    return pair(odometry_from_msg(odometry), ball_from_msg(ball))


def expected_steps(memory: Memory, start_ns: int, run: Sequence[State],
                   controller: Controller | None = None, first: int = 0) -> list[Step | None]:
    """What the pure pipeline does on the inputs the learner was given (None: no step taken)."""
    controller = controller or Controller(NearestNeighbourPolicy(memory), LIMITS, DT)
    steps: list[Step | None] = []
    for i, state in enumerate(run, first):
        inputs = inputs_of(stamp_of(start_ns, i), state)
        try:
            steps.append(controller.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y))
        except InvalidObservation:
            steps.append(None)
    return steps


def assert_decision_is(decision: Decision, step: Step, episode_id: int, revision: int) -> None:
    assert to_ns(decision.header.stamp) == step.stamp_ns
    assert (decision.episode_id, decision.step) == (episode_id, step.index)
    assert decision.memory_revision == revision
    assert list(decision.observation) == step.observation.tolist()
    assert tuple(decision.datapoint) == step.datapoints
    assert tuple(decision.distance) == step.distances
    assert command_from_twist(decision.command) == step.command


def load_memory_bytes(data: bytes) -> Memory:
    path = Path(tempfile.mkdtemp()) / "memory.npz"
    path.write_bytes(data)
    return load_memory(path)


def log_text(process: NodeProcess) -> str:
    return process.log_path.read_text(errors="replace")


# --- Demonstration ---------------------------------------------------------------------------


def test_a_demonstration_through_the_simulator_becomes_the_memory_file(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Train episodes in lockstep with the teacher: one datapoint per step, the learner's own
    observations of the states the simulator published, and deltas that replay to the
    commands the teacher sent."""
    memory_file = tmp_path / "memory.npz"
    common = {"stamped_cmd": True}
    simulator = {"clock_mode": "lockstep", "initial_conditions": str(REPO / "config/initial_conditions.csv")}
    for package, executable, parameters in (
            ("lfd_sim", "simulator", {**common, **simulator}),
            ("lfd_sim", "teacher", {**common, "use_sim_time": True})):
        node_processes.append(node_process(
            package, executable, log_dir=tmp_path,
            arguments=ros_arguments([PARAMETERS], parameters, node_name=executable)).start())
    start_learner(node_processes, tmp_path, memory_file)
    node = world.node
    ends: list[EpisodeEvent] = []
    node.create_subscription(EpisodeEvent, "lfd/episode",
                             lambda m: ends.append(m) if m.event == EpisodeEvent.END else None, EVENT_QOS)
    odometry: dict[int, OdometryMsg] = {}
    balls: dict[int, PoseStamped] = {}
    for kind, topic, store in ((OdometryMsg, "odom", odometry), (PoseStamped, "ball", balls)):
        node.create_subscription(kind, topic, lambda m, store=store: store.update({to_ns(m.header.stamp): m}),
                                 RECEIVED)
    reset = node.create_client(Reset, "/simulator/reset")
    assert world.wait_for_learner().datapoints == 0
    wait_for_endpoints(node, {
        topic: ({"simulator"}, {"teacher", "learner"}) for topic in ("/odom", "/ball", "/lfd/episode")
    } | {"/cmd_vel": ({"teacher", "learner"}, {"simulator", "learner"})}, TIMEOUT)

    def run(phase: str, index: int) -> EpisodeEvent:
        response = call_service(reset, Reset.Request(phase=phase, set="train", index=index), TIMEOUT)
        assert response.success, response.message
        end = wait_for(lambda: [e for e in ends if e.episode_id == response.episode_id], TIMEOUT)
        assert end, f"episode {response.episode_id} did not end"
        return end[0]

    # A first episode the teacher drives for itself (the learner does not record it): by its
    # end every node has seen the others' messages, so the train episodes lose none.
    run("teacher", 2)
    episodes = [run("train", 0), run("train", 1)]
    total = sum(e.steps for e in episodes)
    assert all(e.steps > 0 for e in episodes)
    status = wait_for(lambda: [s for s in world.statuses if s.datapoints == total], TIMEOUT)
    assert status, f"memory status never reported {total} datapoints: {world.statuses[-1:]}"
    assert (status[-1].trajectories, status[-1].last_trajectory) == (2, episodes[-1].episode_id)

    memory = load_memory(memory_file)
    assert len(memory) == total

    def steps_of(episode: EpisodeEvent) -> list[int]:
        return sorted(s for s in odometry if to_ns(episode.start_stamp) <= s < to_ns(episode.end_stamp))

    # The test node's own subscriptions may still be catching up with what the learner took in.
    assert wait_for(lambda: all(len(steps_of(e)) == e.steps and set(steps_of(e)) <= set(balls)
                                and set(steps_of(e)) <= {stamp for stamp, _ in list(world.commands)}
                                for e in episodes), TIMEOUT), "the test node missed states or commands"
    teacher = {stamp: command for stamp, command in list(world.commands)}
    offset = 0
    for episode in episodes:
        rows = slice(offset, offset + episode.steps)
        offset += episode.steps
        assert memory.trajectory[rows].tolist() == [episode.episode_id] * episode.steps
        assert memory.step[rows].tolist() == list(range(episode.steps))
        stamps = steps_of(episode)
        tracker = ObservationTracker()
        observed = []
        for stamp in stamps:
            inputs = pair(odometry_from_msg(odometry[stamp]), ball_from_msg(balls[stamp]))
            observed.append(tracker.observe(inputs.robot, inputs.ball_x, inputs.ball_y))
        np.testing.assert_array_equal(memory.observations[rows], observed)
        sent = [teacher[s] for s in stamps]
        np.testing.assert_array_equal(memory.commands[rows], [[c.omega, c.v] for c in sent])
        limited, previous = [], STOP  # the teacher sends its wanted command; the base limits it
        for command in sent:
            previous = limit_command(command, previous, LIMITS, DT)
            limited.append([previous.omega, previous.v])
        np.testing.assert_allclose(np.cumsum(memory.actions[rows], axis=0), limited, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(memory.m, np.ones((total, 2)))


# --- Driving ----------------------------------------------------------------------------------


def test_every_step_gets_one_command_and_the_decision_of_the_pure_pipeline(
        world: World, node_processes: list, tmp_path: Path) -> None:
    memory = synthetic_memory()
    start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    status = world.wait_for_learner()
    assert (status.datapoints, status.revision, status.lookup) == (len(memory), 0, "grouped")
    run = states(40)
    # Some steps give the ball in the robot's frame: the learner moves it into odom itself.
    for i in range(10, 20):
        s = run[i]
        c, sn = math.cos(s.robot.theta), math.sin(s.robot.theta)
        dx, dy = s.ball_x - s.robot.x, s.ball_y - s.robot.y
        run[i] = State(s.robot, c * dx + sn * dy, -sn * dx + c * dy, "base_link")
    start_ns = 10_000_000_000
    world.start_episode(7, start_ns)
    for i, state in enumerate(run):
        world.step(stamp_of(start_ns, i), state)
    sentinel = stamp_of(start_ns, len(run))
    world.step(sentinel, states(41)[-1])  # every command for the steps before it is in now
    decisions = world.wait_for_decisions(7, len(run) + 1)

    expected = expected_steps(memory, start_ns, run)
    for i, step in enumerate(expected):
        assert world.commands_at(stamp_of(start_ns, i)) == [step.command], f"step {i}"
        assert_decision_is(decisions[i], step, 7, 0)
    assert len({d.step for d in decisions}) == len(decisions)
    assert any(step.command != STOP for step in expected)


def test_without_stamped_cmd_each_step_gets_one_plain_twist(node_processes: list, tmp_path: Path) -> None:
    memory = synthetic_memory()
    start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory), stamped_cmd=False)
    with spinning_node("learner_plain_test") as node:
        world = World(node, stamped=False)
        world.wait_for_learner()
        run, start_ns = states(12), 5_000_000_000
        world.start_episode(1, start_ns)
        for i, state in enumerate(run):
            world.publish(stamp_of(start_ns, i), state)
            assert wait_for(lambda i=i: len(world.commands) > i, TIMEOUT), f"no command for step {i}"
        world.wait_for_decisions(1, len(run))
        expected = expected_steps(memory, start_ns, run)
        assert [command for _, command in world.commands] == [step.command for step in expected]


@pytest.mark.parametrize("case", ["plain", "after_an_episode_start", "stamped_in_the_future"])
def test_stale_inputs_stop_the_robot_within_two_control_periods(
        world: World, node_processes: list, tmp_path: Path, case: str) -> None:
    """README's real-base setup (follow_episodes false) on the wall clock: inputs at the control
    rate, then none. The stop is judged on the learner's own clock, the stamp of its zero
    commands (stamped_cmd): it must not come while the inputs are fresh, and must come within
    two control periods after they went stale (input_timeout, default two periods, after the
    last input was sent). Its control timer ticks once a period, so on an idle machine the first
    zero command comes within one period; SLACK allows for the timer callback being late when
    the shared machine is loaded.

    The same must hold when an episode's START arrives (the node does not follow episodes) and
    when the sender's clock is 10 s ahead: its stamps must not keep the inputs fresh."""
    slack_ns = 300_000_000
    timeout_ns = 2 * DT_NS  # input_timeout's default
    ahead_ns = 10_000_000_000 if case == "stamped_in_the_future" else 0
    start_learner(node_processes, tmp_path, saved_memory(tmp_path), use_sim_time=False,
                  follow_episodes=False)
    world.wait_for_learner(sim_time=False)
    if case == "after_an_episode_start":
        world.episode_event(EpisodeEvent.START, 1, "test", world.node.get_clock().now().nanoseconds)
    sent, stamps = [], []
    next_time = time.monotonic()
    for state in states(50):
        sent.append(world.node.get_clock().now().nanoseconds)
        stamps.append(sent[-1] + ahead_ns)
        world.publish(stamps[-1], state)
        next_time += DT
        time.sleep(max(0.0, next_time - time.monotonic()))  # the control rate, not a wait
    assert wait_for(lambda: world.commands_at(stamps[-1]), TIMEOUT), "the last step got no command"
    last = sent[-1]

    def stops() -> list[tuple[int, Command]]:
        return [(stamp, command) for stamp, command in list(world.commands)
                if stamp > last and stamp not in stamps]

    assert wait_for(lambda: len(stops()) >= 3, TIMEOUT), "no zero commands after the inputs stopped"
    assert all(command == STOP for _, command in stops())
    first = stops()[0][0]
    assert first - last > timeout_ns, "stopped while the inputs were still fresh"
    late_ns = first - (last + timeout_ns)
    assert late_ns <= 2 * DT_NS + slack_ns, f"first zero command {late_ns / 1e6:.0f} ms after going stale"


def test_leaving_a_driven_episode_stops_the_robot(world: World, node_processes: list,
                                                  tmp_path: Path) -> None:
    """On sim time, following episodes: at an episode's END the learner withdraws its last
    command with a zero one; and when the END never comes and the next episode starts, the
    first control tick does it."""
    start_learner(node_processes, tmp_path, saved_memory(tmp_path))
    world.wait_for_learner()
    run = states(12)
    for episode_id, start_ns, ended in ((1, 5_000_000_000, True), (2, 10_000_000_000, False)):
        world.start_episode(episode_id, start_ns)
        driven = [world.step(stamp_of(start_ns, i), state) for i, state in enumerate(run)]
        assert driven[-1] != STOP, "the synthetic memory should leave the robot moving"
        before = len(world.commands)
        if ended:
            world.end_episode(episode_id, start_ns, len(run))
        else:  # the next episode starts, its END lost; the clock goes on
            world.start_episode(episode_id + 1, 20_000_000_000)
            for i in range(1, 4):
                world.clock.publish(Clock(clock=to_time(20_000_000_000 + i * DT_NS)))
        assert wait_for(lambda: len(world.commands) > before, TIMEOUT), "no zero command"  # noqa: B023
        assert world.commands[before][1] == STOP


def test_inputs_that_keep_coming_but_never_pair_stop_the_robot(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Exact pairing on the wall clock: 20 paired steps, then odometry and ball poses that keep
    coming at the control rate but with stamps 13 ms apart (a tracker on another clock). Fresh
    messages that make no step must not keep the last command in force."""
    start_learner(node_processes, tmp_path, saved_memory(tmp_path), use_sim_time=False,
                  follow_episodes=False)
    world.wait_for_learner(sim_time=False)
    paired = []
    next_time = time.monotonic()
    for i, state in enumerate(states(40)):
        now = world.node.get_clock().now().nanoseconds
        odometry, ball = messages(now, state)
        if i >= 20:
            ball.header.stamp = to_time(now + 13_000_000)
        else:
            paired.append(now)
        world.odom.publish(odometry)
        world.ball.publish(ball)
        next_time += DT
        time.sleep(max(0.0, next_time - time.monotonic()))
    last = paired[-1]
    assert wait_for(lambda: world.commands_at(last), TIMEOUT), "the last paired step got no command"
    stops = [(stamp, command) for stamp, command in list(world.commands) if stamp > last]
    assert stops, "no zero commands while the inputs made no step"
    assert all(command == STOP for _, command in stops)
    assert stops[0][0] - last <= 4 * DT_NS + 300_000_000, "stopped too late"


def test_next_to_a_real_base_it_drives_on_the_newest_unsynchronised_inputs(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """README's real-base setup: input_sync latest, follow_episodes false, the wall clock; the
    base driver's odometry and an on-board tracker's ball pose (in base_link) come at the control
    rate with stamps of their own, which exact pairing would never match. The learner steps on
    the newest of each, once per odometry, and its observation is that ball's, seen from the
    robot."""
    start_learner(node_processes, tmp_path, saved_memory(tmp_path), use_sim_time=False,
                  follow_episodes=False, input_sync="latest")
    world.wait_for_learner(sim_time=False)
    balls = []
    next_time = time.monotonic()
    for state in states(40):
        now = world.node.get_clock().now().nanoseconds
        odometry, _ = messages(now, state)
        world.odom.publish(odometry)
        ball_x, ball_y = 2.0 + 0.01 * len(balls), -0.5 + 0.02 * len(balls)  # relative to the robot
        _, ball = messages(now + 13_000_000, State(state.robot, ball_x, ball_y, "base_link"))
        world.ball.publish(ball)
        balls.append((math.atan2(ball_y, ball_x), math.hypot(ball_x, ball_y)))
        next_time += DT
        time.sleep(max(0.0, next_time - time.monotonic()))
    assert wait_for(lambda: len(world.decisions) >= 20, TIMEOUT), f"{len(world.decisions)} steps of 40"
    time.sleep(3 * DT)  # any step still under way
    decisions = list(world.decisions)
    assert len(decisions) <= 40  # at most one step per odometry
    assert {d.episode_id for d in decisions} == {0}  # outside any episode
    for decision in decisions:
        phi, d = decision.observation[0], decision.observation[3]
        assert any(math.isclose(phi, p, abs_tol=1e-9) and math.isclose(d, q, abs_tol=1e-9)
                   for p, q in balls), f"observation {list(decision.observation)} of no ball sent"
    assert any(command != STOP for command in (command_from_twist(d.command) for d in decisions))


def test_disabled_the_learner_sends_zero_commands(world: World, node_processes: list,
                                                  tmp_path: Path) -> None:
    memory = synthetic_memory()
    start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    world.wait_for_learner()
    run, start_ns = states(24), 5_000_000_000
    world.start_episode(1, start_ns)
    for i in range(8):
        world.step(stamp_of(start_ns, i), run[i])
    before = len(world.commands)
    response = world.enable(False)
    assert response.success
    assert wait_for(lambda: len(world.commands) > before, TIMEOUT), "no stop on disabling"
    assert world.commands[before][1] == STOP  # stopped at once, not at the next step
    for i in range(8, 16):
        assert world.step(stamp_of(start_ns, i), run[i]) == STOP
    assert world.enable(True).success
    for i in range(16, 24):
        world.step(stamp_of(start_ns, i), run[i])
    world.step(stamp_of(start_ns, 24), states(25)[-1])  # sentinel
    decisions = world.wait_for_decisions(1, 17)

    controller = Controller(NearestNeighbourPolicy(memory), LIMITS, DT)
    expected = expected_steps(memory, start_ns, run[:8], controller)
    controller.interrupt()
    expected += expected_steps(memory, start_ns, run[16:], controller, first=16)
    for i in range(8, 16):
        assert world.commands_at(stamp_of(start_ns, i)) == [STOP]
    assert len(decisions) == 17  # the disabled steps have none
    for decision, step in zip(decisions, expected, strict=False):
        assert_decision_is(decision, step, 1, 0)
    assert [d.step for d in decisions[:16]] == list(range(16))  # indices go on, none repeated


def test_without_a_memory_every_step_is_a_zero_command(world: World, node_processes: list,
                                                       tmp_path: Path) -> None:
    memory_file = tmp_path / "none-yet.npz"
    process = start_learner(node_processes, tmp_path, memory_file)
    assert world.wait_for_learner().datapoints == 0
    run, start_ns = states(11), 5_000_000_000
    world.start_episode(1, start_ns)
    for i, state in enumerate(run):
        world.step(stamp_of(start_ns, i), state)
    for i in range(10):
        assert world.commands_at(stamp_of(start_ns, i)) == [STOP]
    assert world.decisions == []
    assert not memory_file.exists()
    assert "no memory" in log_text(process)


def test_a_non_finite_observation_gives_a_zero_command(world: World, node_processes: list,
                                                       tmp_path: Path) -> None:
    memory = synthetic_memory()
    process = start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    world.wait_for_learner()
    run, start_ns = states(13), 5_000_000_000
    run[5] = State(run[5].robot, math.nan, run[5].ball_y)
    run[8] = State(Pose2D(math.inf, run[8].robot.y, run[8].robot.theta), run[8].ball_x, run[8].ball_y)
    world.start_episode(1, start_ns)
    for i, state in enumerate(run):
        world.step(stamp_of(start_ns, i), state)
    decisions = world.wait_for_decisions(1, 11)
    expected = expected_steps(memory, start_ns, run)
    assert expected[5] is None and expected[8] is None
    for i in (5, 8):
        assert world.commands_at(stamp_of(start_ns, i)) == [STOP]
    for decision, step in zip(decisions, [s for s in expected if s is not None], strict=True):
        assert_decision_is(decision, step, 1, 0)
    assert wait_for(lambda: "stopping" in log_text(process) and "not finite" in log_text(process),
                    TIMEOUT), "the learner did not log why it stopped"


def test_positions_beyond_the_limit_give_a_zero_command_and_the_learner_stays_up(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Issue 13: odometry or ball coordinates of 1e154 and more killed the learner (the
    lookup's squared distances overflowed). Refused like a NaN: a zero command, one log line."""
    memory = synthetic_memory()
    process = start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    world.wait_for_learner()
    run, start_ns = states(10), 5_000_000_000
    run[3] = State(Pose2D(1e154, run[3].robot.y, run[3].robot.theta), run[3].ball_x, run[3].ball_y)
    run[6] = State(run[6].robot, run[6].ball_x, -1e300)
    world.start_episode(1, start_ns)
    for i, state in enumerate(run):
        world.step(stamp_of(start_ns, i), state)
    for i in (3, 6):
        assert world.commands_at(stamp_of(start_ns, i)) == [STOP]
    assert len(world.wait_for_decisions(1, 8)) == 8
    assert wait_for(lambda: "beyond position_limit (1000 m)" in log_text(process), TIMEOUT)
    assert process.poll() is None


def test_a_ball_in_a_foreign_frame_gives_no_command_and_an_error(world: World, node_processes: list,
                                                                 tmp_path: Path) -> None:
    memory = synthetic_memory()
    process = start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    world.wait_for_learner()
    run, start_ns = states(8), 5_000_000_000
    run[3] = State(run[3].robot, run[3].ball_x, run[3].ball_y, "map")
    world.start_episode(1, start_ns)
    for i, state in enumerate(run):
        if i == 3:
            world.publish(stamp_of(start_ns, i), state)
        else:
            world.step(stamp_of(start_ns, i), state)
    # Step 4's command came after anything the learner sent for step 3, on the same topic.
    assert world.commands_at(stamp_of(start_ns, 3)) == []
    decisions = world.wait_for_decisions(1, 7)
    assert stamp_of(start_ns, 3) not in [to_ns(d.header.stamp) for d in decisions]
    # Not a step: the next one differences against step 2, as if step 3 never came.
    controller = Controller(NearestNeighbourPolicy(memory), LIMITS, DT)
    expected = expected_steps(memory, start_ns, run[:3], controller)
    expected += expected_steps(memory, start_ns, run[4:], controller, first=4)
    for decision, step in zip(decisions, expected, strict=True):
        assert_decision_is(decision, step, 1, 0)
    assert wait_for(lambda: "ball pose is in frame 'map'" in log_text(process), TIMEOUT), \
        "the learner did not log the frame error"


def test_inputs_that_come_before_their_episodes_start_wait_for_it(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """The next episode's first state published before its START (as when it overtakes the
    event on the way): driven as that episode's first step, not dropped, not differenced
    against the last episode."""
    memory = synthetic_memory()
    start_learner(node_processes, tmp_path, saved_memory(tmp_path, memory))
    world.wait_for_learner()
    world.run_episode(1, 5_000_000_000, states(6))
    run, start_ns = states(4, seed=3), 7_000_000_000
    world.publish(start_ns, run[0])
    world.start_episode(2, start_ns)
    assert wait_for(lambda: world.commands_at(start_ns), TIMEOUT), "the early first state was dropped"
    for i in range(1, 4):
        world.step(stamp_of(start_ns, i), run[i])
    decisions = world.wait_for_decisions(2, 4)
    for decision, step in zip(decisions, expected_steps(memory, start_ns, run), strict=True):
        assert_decision_is(decision, step, 2, 0)


# --- Memory across restarts and critiques ------------------------------------------------------


def test_the_memory_and_its_decisions_survive_a_restart(world: World, node_processes: list,
                                                        tmp_path: Path) -> None:
    memory_file = saved_memory(tmp_path)
    first = start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    world.run_episode(1, 5_000_000_000, states(20))
    response = world.critique(1, range(20), [0.0] * 10 + [1.0] * 10)
    assert response.success, response.message
    status = world.wait_for_learner(revision=1)
    run, start_ns = states(30, seed=9), 20_000_000_000
    before = world.run_episode(2, start_ns, run)
    assert {d.memory_revision for d in before} == {1}
    first.stop()
    world.wait_for_learner_gone()
    world.statuses.clear()
    world.decisions.clear()
    world.commands.clear()
    start_learner(node_processes, tmp_path, memory_file, name="learner-again")
    again = world.wait_for_learner()
    assert (again.datapoints, again.trajectories) == (status.datapoints, status.trajectories)
    assert again.revision == 1
    # The world goes on (the new learner reads the old episodes' events, transient local):
    # the same inputs come as a new episode, later.
    later_ns = 40_000_000_000
    after = world.run_episode(3, later_ns, run)
    for old, new in zip(before, after, strict=True):
        assert to_ns(new.header.stamp) - to_ns(old.header.stamp) == later_ns - start_ns
        assert (new.step, new.memory_revision, new.command) == (old.step, old.memory_revision, old.command)
        for field in ("observation", "datapoint", "distance"):
            assert list(getattr(new, field)) == list(getattr(old, field))


def test_a_learner_starting_removes_what_interrupted_saves_left(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Issue 13: each kill during a save left a .memory.npz.<hex> file forever (88 files, 42.6 MB
    after 265 kills). Temporaries nobody writes any more go at start; the memory is kept."""
    memory_file = saved_memory(tmp_path)
    saved = memory_file.read_bytes()
    orphans = [tmp_path / f".memory.npz.{hex_}" for hex_ in ("0123abcd", "fedc9876")]
    for orphan in orphans:
        orphan.write_bytes(saved[: len(saved) // 2])  # as a save killed half-way leaves it
    process = start_learner(node_processes, tmp_path, memory_file)
    assert world.wait_for_learner().datapoints == len(synthetic_memory())
    assert not any(orphan.exists() for orphan in orphans)
    assert memory_file.read_bytes() == saved
    assert wait_for(lambda: log_text(process).count("left by a save that was interrupted") == 2,
                    TIMEOUT)


def test_a_critique_raises_exactly_the_m_of_the_datapoints_used_at_bad_steps(
        world: World, node_processes: list, tmp_path: Path) -> None:
    memory_file = saved_memory(tmp_path)
    start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    decisions = world.run_episode(3, 5_000_000_000, states(30))
    before = load_memory(memory_file)
    steps = list(range(30))
    g = [1.0] * 5 + [0.0] * 10 + [1.0] * 10 + [0.5] * 5
    response = world.critique(3, steps[::-1], g[::-1])  # in any order: applied by step index
    assert response.success, response.message
    assert response.memory_revision == 1

    critiqued = [CritiquedStep(np.array(d.observation), tuple(d.datapoint), label)
                 for d, label in zip(decisions, g, strict=True)]
    expected, changes, _ = critique_update(before, critiqued)
    after = load_memory(memory_file)
    assert memory_file.read_bytes() == memory_bytes(expected)
    changed = {(int(j), int(k)) for j, k in np.argwhere(after.m != before.m)}
    used = {(d.datapoint[k], k) for d, label in zip(decisions, g, strict=True) if label < 1.0
            for k in range(2)}
    assert changed == used
    assert list(zip(response.datapoint, response.group, response.m_before, response.m_after,
                    strict=True)) == [(c.datapoint, c.group, c.m_before, c.m_after) for c in changes]
    assert world.wait_for_learner(revision=1).datapoints == len(before)


def test_refused_critiques_leave_the_memory_file_byte_identical(
        world: World, node_processes: list, tmp_path: Path) -> None:
    memory_file = saved_memory(tmp_path)
    start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    world.run_episode(1, 5_000_000_000, states(10))
    world.start_episode(2, 20_000_000_000)  # still running
    world.step(20_000_000_000, states(1)[0])
    before = memory_file.read_bytes()
    refused = [
        ((1, [0, 1], [0.0, 2.0]), "label g"),
        ((1, [0, 1], [0.0, math.nan]), "label g"),
        ((1, [0, 1], [0.0]), "2 steps but 1 labels"),
        ((99, [0], [0.0]), "episode 99 is not one this learner drove"),
        ((2, [0], [0.0]), "episode 2 has not ended"),
        ((1, [3, 3], [0.0, 0.0]), "more than once"),
        ((1, [], []), "no steps"),
        ((1, [0, 10], [0.0, 0.0]), "no step 10"),
    ]
    for (episode_id, steps, g), message in refused:
        response = world.critique(episode_id, steps, g)
        assert not response.success, message
        assert message in response.message
        assert response.memory_revision == 0
        assert memory_file.read_bytes() == before
    assert [s.revision for s in world.statuses] == [0]
    accepted = world.critique(1, [0, 1], [0.0, 0.0])  # the service itself works
    assert accepted.success and accepted.memory_revision == 1
    assert memory_file.read_bytes() != before


def test_a_critique_with_operators_advises_the_datapoints_it_used_and_refusals_change_nothing(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """lead_more:2 on steps 5-14 (update credit): the learner's answer lists the advice it set,
    which is exactly the pure update's, and the file holds it; an unknown operator, a strength
    out of range, an operator on a good step or lists that do not match are refused, the file
    byte-identical."""
    memory_file = saved_memory(tmp_path)
    start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    decisions = world.run_episode(3, 5_000_000_000, states(30))
    before = memory_file.read_bytes()
    for operators, strengths, g, message in (
            (["lead_harder"], [1.0], [0.0], "unknown operator 'lead_harder'"),
            (["lead_more"], [9.0], [0.0], "strength must be in (0, 5]"),
            (["lead_more"], [1.0], [1.0], "on a step labelled good"),
            (["lead_more", "faster"], [1.0], [0.0], "2 operators and 1 strengths for 1 steps")):
        refused = world.critique(3, [4], g, operators, strengths)
        assert not refused.success and message in refused.message, refused.message
        assert memory_file.read_bytes() == before
    steps = list(range(5, 15))
    response = world.critique(3, steps, [0.0] * 10, ["lead_more"] * 10, [2.0] * 10)
    assert response.success, response.message
    memory = load_memory(memory_file)
    critiqued = [CritiquedStep(np.array(decisions[i].observation), tuple(decisions[i].datapoint), 0.0,
                               advice=Advice.of("lead_more", 2.0)) for i in steps]
    expected, changes, advised = critique_update(load_memory_bytes(before), critiqued)
    assert memory_file.read_bytes() == memory_bytes(expected)
    assert changes == [] and list(response.datapoint) == []
    assert sorted(response.advised) == sorted({decisions[i].datapoint[0] for i in steps})
    assert list(zip(response.advised, response.kind, response.advice_after, strict=True)) == [
        (a.datapoint, a.kind, a.after) for a in advised]
    np.testing.assert_array_equal(np.flatnonzero(memory.advice[:, LEAD]), sorted(response.advised))


def test_an_approved_execution_enters_the_memory_and_is_published(
        world: World, node_processes: list, tmp_path: Path) -> None:
    memory_file = saved_memory(tmp_path)
    start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    decisions = world.run_episode(1, 5_000_000_000, states(12))
    world.start_episode(2, 20_000_000_000)  # still running
    world.step(20_000_000_000, states(1)[0])
    before = memory_file.read_bytes()
    for episode_id, message in ((99, "episode 99 is not one this learner drove"),
                                (2, "episode 2 has not ended")):
        refused = world.approve(episode_id)
        assert not refused.success and message in refused.message, refused.message
        assert memory_file.read_bytes() == before
    approved = world.approve(1)
    assert approved.success, approved.message
    assert (approved.datapoints, approved.memory_revision) == (12, 0)
    memory = load_memory(memory_file)
    np.testing.assert_array_equal(memory.observations[-12:], [d.observation for d in decisions])
    np.testing.assert_array_equal(memory.origin[-12:], [APPROVED] * 12)
    np.testing.assert_array_equal(memory.trajectory[-12:], [1] * 12)
    approval = wait_for(lambda: world.approvals, TIMEOUT)
    assert approval and (approval[0].episode_id, approval[0].datapoints) == (1, 12)
    after = memory_file.read_bytes()
    again = world.approve(1)
    assert not again.success and "approved already" in again.message
    assert memory_file.read_bytes() == after


# --- Marked demonstrations (teach demo start|stop) -------------------------------------------


def test_a_marked_demonstration_next_to_a_real_base_grows_the_memory(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Not following episodes: the learner drives; ~/demonstrate true stops it and records, from
    its next step, the person's commands (any Twist source: here the test's, stamped 1 ms after
    each step); false ends it at that moment and adds it, without the steps before the first
    non-zero command; both marks go out on lfd/demonstration; then the learner drives again."""
    memory = synthetic_memory()
    memory_file = saved_memory(tmp_path, memory)
    start_learner(node_processes, tmp_path, memory_file, follow_episodes=False)
    marks: list[DemonstrationEvent] = []
    world.node.create_subscription(DemonstrationEvent, "lfd/demonstration", marks.append, EVENT_QOS)
    demonstrate = world.node.create_client(SetBool, "/learner/demonstrate")
    person = world.node.create_publisher(TwistStamped, "cmd_vel", INPUT_QOS)
    world.wait_for_learner()
    run = states(40, 7)
    start_ns = 3_000_000_000
    for i in range(5):
        world.step(stamp_of(start_ns, i), run[i])  # driving

    stop = call_service(demonstrate, SetBool.Request(data=False), TIMEOUT)
    assert not stop.success and stop.message == "no demonstration is running"
    started = call_service(demonstrate, SetBool.Request(data=True), TIMEOUT)
    assert started.success and started.message == "demonstration 4 started", started.message
    again = call_service(demonstrate, SetBool.Request(data=True), TIMEOUT)
    assert not again.success and "already running" in again.message
    sent = [Command(0.0, 0.0)] * 4 + [Command(0.1 * k, 0.3 - 0.05 * k) for k in range(21)]
    for k, command in enumerate(sent):
        stamp = stamp_of(start_ns, 5 + k)
        world.publish(stamp, run[5 + k])
        twist = TwistStamped()
        twist.header.stamp = to_time(stamp + 1_000_000)
        twist.twist.linear.x, twist.twist.angular.z = command.v, command.omega
        person.publish(twist)
    world.clock.publish(Clock(clock=to_time(stamp_of(start_ns, 30))))
    assert wait_for(lambda: marks, TIMEOUT), "no START mark"
    stopped = call_service(demonstrate, SetBool.Request(data=False), TIMEOUT)
    assert stopped.success and stopped.message == "demonstration 4 stopped"
    assert wait_for(lambda: len(marks) == 2, TIMEOUT), "no STOP mark"
    first, last = marks
    assert (first.event, first.demonstration_id) == (DemonstrationEvent.START, 4)
    assert to_ns(first.start_stamp) == stamp_of(start_ns, 5)
    assert (last.event, last.demonstration_id, last.reason) == (DemonstrationEvent.STOP, 4, "stopped")
    assert to_ns(last.end_stamp) == stamp_of(start_ns, 30)
    assert last.datapoints == 21

    recorder = DemonstrationRecorder(LIMITS, DT)
    tracker = ObservationTracker()
    for k, command in enumerate(sent):
        inputs = inputs_of(stamp_of(start_ns, 5 + k), run[5 + k])
        recorder.add_observation(inputs.stamp_ns, tracker.observe(inputs.robot, inputs.ball_x, inputs.ball_y))
        recorder.add_command(inputs.stamp_ns + 1_000_000, command)
    expected = memory.with_demonstration(4, recorder.trajectory(stamp_of(start_ns, 30)))
    assert wait_for(lambda: memory_file.read_bytes() == memory_bytes(expected), TIMEOUT)
    # The learner commanded none of the person's steps: one stop as it handed over, no more.
    during = [c for k in range(len(sent)) for c in world.commands_at(stamp_of(start_ns, 5 + k))]
    assert during in ([], [STOP])
    world.publish(stamp_of(start_ns, 31), run[31])  # driving again, with M grown
    assert wait_for(lambda: any(c != STOP for c in world.commands_at(stamp_of(start_ns, 31))), TIMEOUT)


# --- Joining a running graph -----------------------------------------------------------------


def test_a_late_learner_reads_the_episode_history_quietly(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """The transient-local history of lfd/episode that a learner joining a running graph gets:
    one info line, no error per old episode (it logged one for each train episode it did not
    see run), and it follows the next episode."""
    for episode_id in range(1, 13):
        start_ns = episode_id * 10 * 1_000_000_000
        phase = "train" if episode_id % 2 else "test"
        world.start_episode(episode_id, start_ns, phase)
        world.end_episode(episode_id, start_ns, 40, phase)
    process = start_learner(node_processes, tmp_path, saved_memory(tmp_path))
    world.wait_for_learner()
    start_ns = 200 * 1_000_000_000
    decisions = world.run_episode(13, start_ns, states(20))
    assert [d.step for d in decisions] == list(range(20))
    time.sleep(1.5)  # beyond demonstration_grace, after which an incomplete train episode is logged
    log = log_text(process)
    assert log.count("did not see run") == 1, log
    assert "ERROR" not in log and "not recorded" not in log, log


# --- Parameters at run time ------------------------------------------------------------------


def test_parameters_are_applied_at_run_time_or_read_only(
        world: World, node_processes: list, tmp_path: Path) -> None:
    """Issue 14: `ros2 param set /learner enabled false` was accepted and ignored. Now it stops
    the robot, as /learner/enable does, and either shows in the other; kappa is checked (a bad
    value refused with the reason, the old one kept) and the next critique uses the new one;
    lookup is read-only, as its descriptor says, and a set of it is refused with the reason."""
    memory_file = saved_memory(tmp_path)
    start_learner(node_processes, tmp_path, memory_file)
    world.wait_for_learner()
    node = world.node
    setting = node.create_client(SetParameters, "/learner/set_parameters")
    getting = node.create_client(GetParameters, "/learner/get_parameters")
    describing = node.create_client(DescribeParameters, "/learner/describe_parameters")

    def set_parameter(name: str, value: object) -> SetParametersResult:
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return call_service(setting, request, TIMEOUT).results[0]

    def get(name: str) -> object:
        answer = call_service(getting, GetParameters.Request(names=[name]), TIMEOUT)
        return parameter_value_to_python(answer.values[0])

    start_ns, run = 50 * 1_000_000_000, states(6)
    world.start_episode(1, start_ns)
    assert world.step(stamp_of(start_ns, 0), run[0]) != STOP
    before = len(world.commands)
    assert set_parameter("enabled", False).successful
    assert wait_for(lambda: len(world.commands) > before, TIMEOUT), "no stop on disabling"
    assert world.commands[before][1] == STOP  # at once, not at the next step
    assert [world.step(stamp_of(start_ns, i), run[i]) for i in (1, 2)] == [STOP, STOP]
    assert world.enable(True).success and get("enabled") is True
    assert world.step(stamp_of(start_ns, 3), run[3]) != STOP
    assert world.enable(False).success and get("enabled") is False
    assert world.step(stamp_of(start_ns, 4), run[4]) == STOP
    assert set_parameter("enabled", True).successful
    world.end_episode(1, start_ns, 5)

    for bad, reason in ((0.0, "parameter kappa: must be > 0, got 0.0"),
                        (math.inf, "parameter kappa: must be finite, got inf"),
                        (-1.0, "Parameter kappa out of range")):  # rclpy's, from the descriptor
        refused = set_parameter("kappa", bad)
        assert not refused.successful and reason in refused.reason, refused.reason
    assert get("kappa") == 0.1
    assert set_parameter("kappa", 0.2).successful and get("kappa") == 0.2
    decisions = world.run_episode(2, 60 * 1_000_000_000, states(10, seed=1))
    before_critique = load_memory(memory_file)
    response = world.critique(2, range(10), [0.0] * 10)
    assert response.success, response.message
    critiqued = [CritiquedStep(np.array(d.observation), tuple(d.datapoint), 0.0) for d in decisions]
    _, changes, _ = critique_update(before_critique, critiqued, kappa=0.2)
    assert list(response.m_after) == [c.m_after for c in changes]
    assert changes != critique_update(before_critique, critiqued)[1]  # kappa 0.1 would differ

    refused = set_parameter("lookup", "joint")
    assert not refused.successful and refused.reason == "Trying to set a read-only parameter: lookup."
    assert get("lookup") == "grouped"
    descriptors = call_service(describing, DescribeParameters.Request(
        names=["lookup", "memory_file", "enabled", "kappa"]), TIMEOUT).descriptors
    assert [d.read_only for d in descriptors] == [True, True, False, False]
    assert descriptors[3].floating_point_range[0].from_value == 0.0
    assert descriptors[3].additional_constraints == "> 0" and "Eq. 3" in descriptors[3].description
