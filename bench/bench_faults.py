"""Issue 13's fault suite at length: prints figures, asserts nothing. test/test_faults.py runs
the same faults briefly (these functions, with small counts) and asserts what must hold; the bad
files and arguments are all in test/test_bad_input.py.

    fuzz       hostile requests to every service of the graph (simulator, teacher, learner,
               critic): nodes still up, requests refused and taken, and memory-file changes on
               refused requests (must be 0)
    saves      kill -9 of the learner while it saves critiques, and a restart: memory files that
               do not load (must be 0), kills that interrupted a save, temporaries left after the
               restart (must be 0)
    odometry   hostile odometry and ball poses (NaN, inf, 1e154, 1e300, stamps far in the future,
               foreign frames) to a learner next to a "real base": it stays up, and every command
               is finite, within the Table 1 limits, and zero where its inputs were refused
    watchdog   the stale-input stop on the wall clock, with follow_episodes false: inputs at the
               control rate then none; the first zero command's delay in control periods and the
               commands after it, plainly, after an episode's START, and stamped 10 s ahead
    recorder   kill -9 of a recorder of a lockstep graph at random moments: bags rosbags cannot
               read (must be 0), metadata.yaml behind the MCAP, and after `offline reindex`;
               the graph goes on (the dead reader is no end of the simulator)
    load       a short lockstep run through the graph under CPU load against the headless run:
               the memory byte for byte

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_faults.py [--only fuzz saves ...] [--requests 1000] [--kills 50]
                                 [--messages 2000] [--repeats 10] [--loops 6]

It uses ROS_DOMAIN_ID (default 115) and localhost-only discovery, and test/ros_helpers.py.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import multiprocessing
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "test"))
os.environ.setdefault("ROS_DOMAIN_ID", "115")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from lfd_bag.bag_reader import read_raw  # noqa: E402
from lfd_bag.bag_writer import reindex  # noqa: E402
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments  # noqa: E402
from lfd_learner.command import Limits  # noqa: E402
from lfd_learner.geometry import quaternion_from_yaw  # noqa: E402
from lfd_learner.memory_file import MemoryFileError, load_memory  # noqa: E402
from lfd_learner.messages import command_from_twist, to_ns, to_time  # noqa: E402
from lfd_learner.nodes import EVENT_QOS, INPUT_QOS  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import call_service, spinning_node, wait_for  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from lfd_msgs.msg import CritiqueRange, EpisodeEvent  # noqa: E402
from lfd_msgs.srv import ApplyCritique, Critique, GetEpisode, ListEpisodes, Reset  # noqa: E402

PARAMETERS = REPO / "config" / "lfd.yaml"
CONDITIONS = REPO / "config" / "initial_conditions.csv"
TIMEOUT = 30.0
DT_NS = 40_000_000
RECEIVED = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LOCKSTEP = {"stamped_cmd": True, "use_sim_time": True}


def start(
    processes: list[NodeProcess],
    directory: Path,
    package: str,
    executable: str,
    name: str | None = None,
    **parameters: object,
) -> NodeProcess:
    process = node_process(
        package,
        executable,
        log_dir=directory,
        name=name,
        arguments=ros_arguments([PARAMETERS], parameters, node_name=executable),
    ).start()
    processes.append(process)
    return process


@contextlib.contextmanager
def stopped_at_exit(processes: list[NodeProcess]) -> Iterator[list[NodeProcess]]:
    try:
        yield processes
    finally:
        for process in reversed(processes):
            process.stop()


class Episodes:
    """Episodes started over /simulator/reset, awaited to their END."""

    def __init__(self, node: Node) -> None:
        self.ends: dict[int, EpisodeEvent] = {}
        node.create_subscription(EpisodeEvent, "lfd/episode", self._on_event, EVENT_QOS)
        self.reset = node.create_client(Reset, "/simulator/reset")

    def _on_event(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.END:
            self.ends[msg.episode_id] = msg

    def run(self, phase: str, set_name: str, index: int, timeout: float = TIMEOUT) -> EpisodeEvent:
        response = call_service(self.reset, Reset.Request(phase=phase, set=set_name, index=index), TIMEOUT)
        if not response.success:
            raise RuntimeError(f"reset refused: {response.message}")
        end = wait_for(lambda: self.ends.get(response.episode_id), timeout)
        if end is None:
            raise RuntimeError(f"episode {response.episode_id} did not end")
        return end


def lockstep_graph(
    processes: list[NodeProcess], directory: Path, memory_file: Path, critic: bool = True
) -> None:
    """Simulator (lockstep), teacher, learner and (critic): the experiment's graph."""
    start(
        processes,
        directory,
        "lfd_sim",
        "simulator",
        clock_mode="lockstep",
        stamped_cmd=True,
        initial_conditions=str(CONDITIONS),
    )
    start(processes, directory, "lfd_sim", "teacher", **LOCKSTEP)
    start(processes, directory, "lfd_learner", "learner", memory_file=str(memory_file), **LOCKSTEP)
    if critic:
        start(
            processes,
            directory,
            "lfd_critic",
            "critic",
            use_sim_time=True,
            critique_log=str(directory / "critiques.jsonl"),
            episode_dir=str(directory / "episodes"),
            learner_timeout=TIMEOUT,
        )


def settle(node: Node, services: list[tuple[type, str]]) -> None:
    for service_type, name in services:
        if not node.create_client(service_type, name).wait_for_service(timeout_sec=TIMEOUT):
            raise RuntimeError(f"{name} did not come up")
    time.sleep(3.5)  # one discovery announcement period: every endpoint matched (graph.py)


# --- fuzz -------------------------------------------------------------------------------------


def hostile_float(rng: random.Random) -> float:
    return rng.choice(
        [
            math.nan,
            math.inf,
            -math.inf,
            1.8e299,
            -1e300,
            1.7e308,
            0.0,
            -0.0,
            1e-320,
            -1.0,
            0.5,
            1.0,
            2.0,
            rng.uniform(-10, 10),
            rng.uniform(0, 3),
            5e-324,
        ]
    )


def hostile_uint(rng: random.Random, known: list[int]) -> int:
    return rng.choice([*known, *known, 0, 1, 2**31, 2**32 - 1, rng.randrange(2**32)])


def hostile_text(rng: random.Random) -> str:
    return rng.choice(
        [
            "",
            "train",
            "critique",
            "test",
            "teacher",
            "critiq",
            "x" * 10_000,
            "\u00e9\u4e2d",
            "../../etc",
            "test\n",
            " test",
        ]
    )


@dataclass
class FuzzFigures:
    requests: int = 0
    refused: int = 0
    taken: int = 0
    unanswered: int = 0
    changed_on_refusal: int = 0


def fuzz_requests(rng: random.Random, known: list[int], steps: int) -> dict[str, Callable[[], Any]]:
    """A hostile request of each service, by its name; a fifth of the critiques are well formed,
    so that the fuzz goes on over memories that change."""

    def ranges() -> list[CritiqueRange]:
        if rng.random() < 0.2:
            start = rng.uniform(0.0, steps * DT_NS / 1e9 / 2)
            return [CritiqueRange(start=start, end=start + 0.2, g=rng.choice([0.0, 0.5, 1.0]))]
        count = rng.choice([0, 1, 2, 3, 10, 200])
        return [
            CritiqueRange(start=hostile_float(rng), end=hostile_float(rng), g=hostile_float(rng))
            for _ in range(count)
        ]

    def apply() -> ApplyCritique.Request:
        if rng.random() < 0.2:
            chosen = rng.sample(range(steps), rng.randrange(1, steps))
            return ApplyCritique.Request(episode_id=rng.choice(known), steps=chosen,
                                         g=[rng.choice([0.0, 0.3, 1.0]) for _ in chosen])
        count = rng.choice([0, 1, 5, steps, 3 * steps])
        indices = [rng.choice([rng.randrange(max(steps, 1)), 2**32 - 1, steps, 0]) for _ in range(count)]
        g = [hostile_float(rng) for _ in range(rng.choice([count, count, count + 1, 0]))]
        return ApplyCritique.Request(episode_id=hostile_uint(rng, known), steps=indices, g=g)

    def reset() -> Reset.Request:
        request = Reset.Request(
            phase=rng.choice(["", "bogus", "x" * 10_000, "train"]),
            set=hostile_text(rng),
            index=hostile_uint(rng, [0, 5, 126]),
        )
        condition = request.initial_condition
        for name in ("ball_x", "ball_y", "ball_vx", "ball_vy", "robot_x", "robot_y", "robot_theta"):
            setattr(condition, name, hostile_float(rng))
        if request.phase == "train":  # a valid phase only with a hostile condition
            request.set = ""
        return request

    return {
        "/simulator/reset": reset,
        "/learner/apply_critique": apply,
        "/learner/enable": lambda: SetBool.Request(data=rng.random() < 0.5),
        "/teacher/enable": lambda: SetBool.Request(data=rng.random() < 0.5),
        "/critic/critique": lambda: Critique.Request(
            episode_id=hostile_uint(rng, known), ranges=ranges(), source=hostile_text(rng)
        ),
        "/critic/list_episodes": lambda: ListEpisodes.Request(max_count=hostile_uint(rng, [0, 1, 3])),
        "/critic/get_episode": lambda: GetEpisode.Request(episode_id=hostile_uint(rng, known)),
    }


SERVICE_TYPES = {
    "/simulator/reset": Reset,
    "/learner/apply_critique": ApplyCritique,
    "/learner/enable": SetBool,
    "/teacher/enable": SetBool,
    "/critic/critique": Critique,
    "/critic/list_episodes": ListEpisodes,
    "/critic/get_episode": GetEpisode,
}


def refused(response: Any) -> bool:
    return hasattr(response, "success") and not response.success


def fuzz(directory: Path, requests: int, seed: int = 13) -> tuple[dict[str, FuzzFigures], list[str]]:
    """requests hostile requests to each service of a running graph with a memory and episodes
    to critique. Memory-file changes are counted on the refused requests of the services that
    can change it (apply_critique, critique), with no episode running. The figures, and the
    nodes that ended."""
    rng = random.Random(seed)
    memory_file = directory / "memory.npz"
    figures = {name: FuzzFigures() for name in SERVICE_TYPES}
    processes: list[NodeProcess] = []
    with stopped_at_exit(processes), spinning_node("fuzz") as node:
        lockstep_graph(processes, directory, memory_file)
        episodes = Episodes(node)
        settle(node, [(Reset, "/simulator/reset"), (Critique, "/critic/critique")])
        for index in range(4):
            episodes.run("train", "train", index)
        wait_for(lambda: memory_file.exists(), TIMEOUT)
        known = [episodes.run("critique", "critiq", index).episode_id for index in range(3)]
        steps = min(end.steps for end in episodes.ends.values() if end.episode_id in known)
        wait_for(
            lambda: all(
                call_service(
                    node.create_client(GetEpisode, "/critic/get_episode"),
                    GetEpisode.Request(episode_id=i),
                    TIMEOUT,
                ).success
                for i in known
            ),
            TIMEOUT,
        )
        makers = fuzz_requests(rng, known, steps)
        clients = {name: node.create_client(kind, name) for name, kind in SERVICE_TYPES.items()}
        for name, make in makers.items():
            for _ in range(requests):
                before = memory_file.read_bytes()
                try:
                    response = call_service(clients[name], make(), TIMEOUT)
                except TimeoutError:
                    figures[name].unanswered += 1
                    continue
                finally:
                    figures[name].requests += 1
                if refused(response):
                    figures[name].refused += 1
                    if name in ("/learner/apply_critique", "/critic/critique"):
                        figures[name].changed_on_refusal += memory_file.read_bytes() != before
                else:
                    figures[name].taken += 1
                if name == "/simulator/reset" and not refused(response):
                    wait_for(lambda r=response: r.episode_id in episodes.ends, TIMEOUT)
            call_service(clients["/learner/enable"], SetBool.Request(data=True), TIMEOUT)
            call_service(clients["/teacher/enable"], SetBool.Request(data=True), TIMEOUT)
        ended = [process.name for process in processes if process.poll() is not None]
    return figures, ended


# --- kills during saves -------------------------------------------------------------------------


@dataclass
class SaveFigures:
    kills: int = 0
    during_a_save: int = 0  # a temporary of the memory file was there after the kill
    unreadable: int = 0  # memory files that did not load after a kill
    left_after_restart: int = 0  # temporaries still there once the next learner was up
    saves: int = 0  # critiques the learner applied (and saved) in all


def kill_during_saves(directory: Path, kills: int, seed: int = 13) -> SaveFigures:
    """The simulator and teacher stay up; a learner is started, drives one critique episode, and
    takes critiques of it back to back (each one saved before it answers) until, after a random
    delay, it is killed with SIGKILL; then the next one starts on the same file."""
    rng = random.Random(seed)
    memory_file = directory / "memory.npz"
    figures = SaveFigures()
    processes: list[NodeProcess] = []
    with stopped_at_exit(processes), spinning_node("saves") as node:
        lockstep_graph(processes, directory, memory_file, critic=False)
        episodes = Episodes(node)
        settle(node, [(Reset, "/simulator/reset"), (ApplyCritique, "/learner/apply_critique")])
        for index in range(8):  # a memory of some size, so that a save takes a while
            episodes.run("train", "train", index)
        wait_for(lambda: memory_file.exists(), TIMEOUT)
        learner = processes[2]
        for kill in range(kills + 1):
            if kill:
                learner = start(
                    processes,
                    directory,
                    "lfd_learner",
                    "learner",
                    name=f"learner-{kill}",
                    memory_file=str(memory_file),
                    **LOCKSTEP,
                )
                client = node.create_client(ApplyCritique, "/learner/apply_critique")
                if not client.wait_for_service(timeout_sec=TIMEOUT):
                    raise RuntimeError("the restarted learner did not come up")
                wait_for(
                    lambda learner=learner: not temporaries(memory_file) or learner.poll() is not None,
                    TIMEOUT,
                )
                figures.left_after_restart += len(temporaries(memory_file))
                if kill == kills:
                    break
                time.sleep(3.5)  # its endpoints matched
            # A killed learner's readers stay matched until their lease runs out (20 s): the
            # simulator may wait for that before this episode goes on (publishing.py).
            end = episodes.run("critique", "critiq", kill % 100, timeout=120)
            client = node.create_client(ApplyCritique, "/learner/apply_critique")
            request = ApplyCritique.Request(
                episode_id=end.episode_id, steps=list(range(end.steps)), g=[0.0] * end.steps
            )
            deadline = time.monotonic() + rng.uniform(0.05, 1.5)
            while time.monotonic() < deadline:
                future = client.call_async(request)
                if wait_for(future.done, TIMEOUT) and future.result().success:
                    figures.saves += 1
            client.call_async(request)  # and the kill within the time one takes, or soon after
            time.sleep(rng.uniform(0.0, 0.03))
            os.killpg(learner.pid, signal.SIGKILL)
            learner.stop()
            figures.kills += 1
            figures.during_a_save += bool(temporaries(memory_file))
            try:
                load_memory(memory_file)
            except MemoryFileError:
                figures.unreadable += 1
    return figures


def temporaries(path: Path) -> list[Path]:
    return [p for p in path.parent.iterdir() if p.name.startswith(f".{path.name}.")]


# --- hostile odometry ---------------------------------------------------------------------------


@dataclass
class OdometryFigures:
    messages: int = 0
    commands: int = 0
    not_finite: int = 0
    beyond_limits: int = 0
    refused_not_stopped: int = 0  # steps on refused inputs that got a command other than zero
    ended: list[str] = field(default_factory=list)


def hostile_pose(rng: random.Random) -> tuple[float, float, float, float]:
    """x, y, yaw and the ball's x of one step: mostly sane, sometimes broken."""

    def value(sane: float) -> float:
        return rng.choice([sane] * 6 + [math.nan, math.inf, -math.inf, 1e154, -1e300, 1001.0])

    return (
        value(rng.uniform(0, 3)),
        value(rng.uniform(-1, 1)),
        value(rng.uniform(-3, 3)),
        value(rng.uniform(1, 4)),
    )


def hostile_odometry(directory: Path, messages: int, seed: int = 13) -> OdometryFigures:
    """The learner next to a real base (input_sync exact on the wall clock, follow_episodes false,
    stamped commands), with a memory; the critic and teacher take the same messages. Each step:
    odometry and a ball pose of the same stamp, sometimes broken (hostile_pose), sometimes in a
    foreign frame or stamped far ahead."""
    rng = random.Random(seed)
    figures = OdometryFigures()
    limits = Limits()
    processes: list[NodeProcess] = []
    memory_file = directory / "memory.npz"
    with stopped_at_exit(processes), spinning_node("odometry") as node:
        lockstep_graph(processes, directory, memory_file, critic=False)
        episodes = Episodes(node)
        settle(node, [(Reset, "/simulator/reset")])
        for index in range(3):
            episodes.run("train", "train", index)
        wait_for(lambda: memory_file.exists(), TIMEOUT)
        for process in processes:
            process.stop()
        processes.clear()
        real_base = {"input_sync": "exact", "follow_episodes": False, "stamped_cmd": True}
        start(
            processes,
            directory,
            "lfd_learner",
            "learner",
            name="learner-real-base",
            memory_file=str(memory_file),
            **real_base,
        )
        start(processes, directory, "lfd_sim", "teacher", name="teacher-real-base", **real_base)
        start(
            processes,
            directory,
            "lfd_critic",
            "critic",
            name="critic-real-base",
            critique_log=str(directory / "critiques.jsonl"),
            episode_dir="",
        )
        commands: dict[int, list] = {}
        node.create_subscription(
            TwistStamped,
            "cmd_vel",
            lambda m: commands.setdefault(to_ns(m.header.stamp), []).append(command_from_twist(m)),
            RECEIVED,
        )
        odom = node.create_publisher(Odometry, "odom", INPUT_QOS)
        ball = node.create_publisher(PoseStamped, "ball", INPUT_QOS)
        wait_for(lambda: odom.get_subscription_count() >= 3 and ball.get_subscription_count() >= 3, TIMEOUT)
        time.sleep(3.5)
        refused_stamps = []
        for _ in range(messages):
            x, y, yaw, ball_x = hostile_pose(rng)
            frame = rng.choice(["odom"] * 19 + ["map"])
            stamp = node.get_clock().now().nanoseconds + rng.choice([0] * 19 + [10_000_000_000])
            broken = not (all(abs(v) <= 1000.0 for v in (x, y, ball_x)) and math.isfinite(yaw))
            odometry = Odometry()
            odometry.header.stamp, odometry.header.frame_id, odometry.child_frame_id = (
                to_time(stamp),
                "odom",
                "base_link",
            )
            odometry.pose.pose.position.x, odometry.pose.pose.position.y = x, y
            o = odometry.pose.pose.orientation
            o.x, o.y, o.z, o.w = quaternion_from_yaw(yaw) if math.isfinite(yaw) else (0.0, 0.0, yaw, 1.0)
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = to_time(stamp), frame
            pose.pose.position.x, pose.pose.position.y = ball_x, 1.0
            odom.publish(odometry)
            ball.publish(pose)
            if broken and frame == "odom":
                refused_stamps.append(stamp)
            figures.messages += 2
            time.sleep(0.04)
        time.sleep(2.0)
        for sent in list(commands.values()):
            for command in sent:
                figures.commands += 1
                figures.not_finite += not command.is_finite()
                figures.beyond_limits += (
                    abs(command.v) > limits.v_max or abs(command.omega) > limits.omega_max
                )
        figures.refused_not_stopped = sum(
            any(c.v or c.omega for c in commands.get(s, [])) for s in refused_stamps
        )
        figures.ended = [process.name for process in processes if process.poll() is not None]
    return figures


# --- the stale-input stop -----------------------------------------------------------------------


@dataclass
class StopFigures:
    delays: list[float] = field(default_factory=list)  # first zero command after the last input, periods
    after_stop: list[int] = field(default_factory=list)  # commands other than zero after it


def watchdog(directory: Path, repeats: int, case: str) -> StopFigures:
    """README's real-base setup (input_sync latest, follow_episodes false) on the wall clock,
    test/test_learner_node.py's stop test repeated: inputs at the control rate for 2 s, then
    none; case "after_start" sends an episode START first, "future" stamps the inputs 10 s ahead.
    The delay is from the last input sent to the first zero command, on the learner's clock (its
    commands are stamped)."""
    figures = StopFigures()
    memory_file = directory / "memory.npz"
    processes: list[NodeProcess] = []
    with stopped_at_exit(processes), spinning_node(f"watchdog_{case}") as node:
        if not memory_file.exists():
            lockstep_graph(processes, directory, memory_file, critic=False)
            episodes = Episodes(node)
            settle(node, [(Reset, "/simulator/reset")])
            for index in range(2):
                episodes.run("train", "train", index)
            wait_for(lambda: memory_file.exists(), TIMEOUT)
            for process in processes:
                process.stop()
            processes.clear()
        start(
            processes,
            directory,
            "lfd_learner",
            "learner",
            name=f"learner-{case}",
            memory_file=str(memory_file),
            input_sync="latest",
            follow_episodes=False,
            stamped_cmd=True,
        )
        commands: list[tuple[int, Any]] = []
        node.create_subscription(
            TwistStamped,
            "cmd_vel",
            lambda m: commands.append((to_ns(m.header.stamp), command_from_twist(m))),
            RECEIVED,
        )
        odom = node.create_publisher(Odometry, "odom", INPUT_QOS)
        ball = node.create_publisher(PoseStamped, "ball", INPUT_QOS)
        events = node.create_publisher(EpisodeEvent, "lfd/episode", EVENT_QOS)
        wait_for(lambda: odom.get_subscription_count() and ball.get_subscription_count(), TIMEOUT)
        time.sleep(3.5)
        ahead = 10_000_000_000 if case == "future" else 0
        for _ in range(repeats):
            if case == "after_start":
                events.publish(
                    EpisodeEvent(
                        event=EpisodeEvent.START,
                        episode_id=1,
                        phase="test",
                        start_stamp=to_time(node.get_clock().now().nanoseconds),
                    )
                )
            last = 0
            next_time = time.monotonic()
            for i in range(50):
                last = node.get_clock().now().nanoseconds
                odometry, pose = Odometry(), PoseStamped()
                odometry.header.stamp = pose.header.stamp = to_time(last + ahead)
                odometry.header.frame_id, odometry.child_frame_id, pose.header.frame_id = (
                    "odom",
                    "base_link",
                    "odom",
                )
                odometry.pose.pose.position.x = 0.02 * i
                odometry.pose.pose.orientation.w = 1.0
                pose.pose.position.x, pose.pose.position.y = 3.0, 1.0
                odom.publish(odometry)
                ball.publish(pose)
                next_time += DT_NS / 1e9
                time.sleep(max(0.0, next_time - time.monotonic()))
            time.sleep(1.0)
            # The stop is stamped by the learner's clock, after the last input was sent; driven
            # commands carry their inputs' stamps (10 s ahead in case "future").
            received = list(commands)  # in arrival order
            stops = [k for k, (stamp, c) in enumerate(received)
                     if last < stamp < last + 5_000_000_000 and not (c.v or c.omega)]
            if stops:
                first = stops[0]
                figures.delays.append((received[first][0] - last) / DT_NS)
                figures.after_stop.append(sum(1 for _, c in received[first + 1:] if c.v or c.omega))
            commands.clear()
    return figures


# --- kills of the recorder ----------------------------------------------------------------------


@dataclass
class RecorderFigures:
    kills: int = 0
    unreadable: int = 0  # bags rosbags could not open, before reindex
    behind: int = 0  # bags whose metadata.yaml counted fewer messages than the MCAP held
    missed: int = 0  # messages rosbags did not read (of topics metadata.yaml lacked), all bags
    missed_after_reindex: int = 0
    episodes_after_kills: int = 0  # episodes the graph ran after the last kill


def rosbags_count(bag: Path) -> int:
    with AnyReader([bag]) as reader:
        return sum(1 for _ in reader.messages())


def kill_recorder(directory: Path, kills: int, seed: int = 13) -> RecorderFigures:
    """A lockstep graph runs episodes back to back while recorders of it are started and killed
    with SIGKILL after random times; each bag is read with rosbags, reindexed, read again."""
    rng = random.Random(seed)
    figures = RecorderFigures()
    processes: list[NodeProcess] = []
    with stopped_at_exit(processes), spinning_node("recorders") as node:
        lockstep_graph(processes, directory, directory / "memory.npz", critic=False)
        episodes = Episodes(node)
        settle(node, [(Reset, "/simulator/reset")])
        running = [True]
        index = [0]

        def drive() -> None:
            while running[0]:
                episodes.run("teacher", "test", index[0] % 100, timeout=120)
                index[0] += 1

        driver = threading.Thread(target=drive, daemon=True)
        driver.start()
        bags = []
        for kill in range(kills):
            bag = directory / f"bag{kill}"
            recorder = start(
                processes,
                directory,
                "lfd_bag",
                "recorder",
                name=f"recorder-{kill}",
                output=str(bag),
                use_sim_time=True,
                flush_period=rng.choice([0.1, 0.5, 2.0]),
            )
            wait_for(lambda bag=bag: (bag / "metadata.yaml").exists(), TIMEOUT)  # it has started
            time.sleep(rng.uniform(0.0, 4.0))
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.stop()
            figures.kills += 1
            bags.append(bag)
        before = index[0]
        wait_for(lambda: index[0] >= before + 20, 180)
        figures.episodes_after_kills = index[0] - before
        running[0] = False
        driver.join(timeout=150)
    for bag in bags:
        mcap = next(bag.glob("*.mcap"), None)
        if mcap is None:  # killed before it had started
            figures.kills -= 1
            continue
        in_mcap = sum(1 for _ in read_raw(mcap))
        try:
            read = rosbags_count(bag)
        except Exception:  # whatever rosbags raises for a bag it cannot open
            figures.unreadable += 1
            read = 0
        figures.missed += in_mcap - read
        listed = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        figures.behind += listed["message_count"] < in_mcap
        reindex(bag)
        figures.missed_after_reindex += in_mcap - rosbags_count(bag)
    return figures


# --- CPU load -----------------------------------------------------------------------------------


def _busy(stop: Any) -> None:
    while not stop.is_set():
        pass


def under_load(directory: Path, loops: int, conditions: int = 5) -> dict[str, Any]:
    """`experiment run --conditions N` through the graph with `loops` busy processes, and the
    same run headless: the memory and outcomes must be the same bytes."""

    def run(mode: str) -> tuple[float, Path]:
        started = time.monotonic()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "lfd_experiment.cli",
                "run",
                "--mode",
                mode,
                "--runs",
                str(directory),
                "--name",
                mode,
                "--conditions",
                str(conditions),
                "--no-bag",
            ],
            cwd=REPO,
            check=True,
            capture_output=True,
            timeout=1800,
        )
        return time.monotonic() - started, directory / mode

    stop = multiprocessing.Event()
    busy = [multiprocessing.Process(target=_busy, args=(stop,), daemon=True) for _ in range(loops)]
    for process in busy:
        process.start()
    try:
        ros_time, ros = run("ros")
    finally:
        stop.set()
        for process in busy:
            process.join(timeout=5)
            process.kill()
    _, headless = run("headless")
    return {
        "busy loops": loops,
        "ros run (s)": round(ros_time, 1),
        "memory identical": (ros / "memory.npz").read_bytes() == (headless / "memory.npz").read_bytes(),
        "episodes identical": (ros / "episodes.jsonl").read_text()
        == (headless / "episodes.jsonl").read_text(),
    }


# --- main ---------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only",
        nargs="+",
        choices=["fuzz", "saves", "odometry", "watchdog", "recorder", "load"],
        default=["fuzz", "saves", "odometry", "watchdog", "recorder", "load"],
    )
    parser.add_argument("--requests", type=int, default=1000, help="fuzz: requests per service")
    parser.add_argument("--kills", type=int, default=50, help="saves, recorder: kills")
    parser.add_argument("--messages", type=int, default=2000, help="odometry: steps")
    parser.add_argument("--repeats", type=int, default=10, help="watchdog: stops per case")
    parser.add_argument("--loops", type=int, default=6, help="load: busy processes")
    options = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-faults-") as temporary:
        root = Path(temporary)

        def directory(name: str) -> Path:
            path = root / name
            path.mkdir()
            return path

        if "fuzz" in options.only:
            started = time.monotonic()
            figures, ended = fuzz(directory("fuzz"), options.requests)
            print(
                f"fuzz, {options.requests} hostile requests per service "
                f"({time.monotonic() - started:.0f} s); "
                f"nodes that ended: {ended or 'none'}"
            )
            for name, f in figures.items():
                print(
                    f"  {name:26s} refused {f.refused:5d}  taken {f.taken:5d}  unanswered {f.unanswered:3d}  "
                    f"memory changes on refusal {f.changed_on_refusal}"
                )
        if "saves" in options.only:
            f = kill_during_saves(directory("saves"), options.kills)
            print(
                f"kill -9 of the learner while it saves: {f.kills} kills, {f.during_a_save} during a save "
                f"({f.saves} saves in all); memory files that did not load {f.unreadable}; temporaries "
                f"left after the restarts {f.left_after_restart}"
            )
        if "odometry" in options.only:
            f = hostile_odometry(directory("odometry"), options.messages)
            print(
                f"hostile odometry and ball poses: {f.messages} messages, {f.commands} commands; not "
                f"finite {f.not_finite}, beyond the limits {f.beyond_limits}, a refused step not "
                f"stopped {f.refused_not_stopped}; nodes that ended: {f.ended or 'none'}"
            )
        if "watchdog" in options.only:
            place = directory("watchdog")
            print(
                f"stale-input stop, follow_episodes false, {options.repeats} stops per case "
                "(control periods from the last input to the first zero command):"
            )
            for case in ("plain", "after_start", "future"):
                f = watchdog(place, options.repeats, case)
                if f.delays:
                    print(
                        f"  {case:12s} median {statistics.median(f.delays):.2f}, min {min(f.delays):.2f}, "
                        f"max {max(f.delays):.2f}; commands after the stop: at most {max(f.after_stop)}"
                        f"; stops seen {len(f.delays)} of {options.repeats}"
                    )
                else:
                    print(f"  {case:12s} no stop in {options.repeats} tries")
        if "recorder" in options.only:
            f = kill_recorder(directory("recorder"), options.kills)
            print(
                f"kill -9 of a recorder of the lockstep graph: {f.kills} kills; bags rosbags cannot open "
                f"{f.unreadable}; metadata.yaml behind the MCAP in {f.behind} ({f.missed} messages "
                f"missed); after offline reindex {f.missed_after_reindex} missed; the graph ran "
                f"{f.episodes_after_kills} episodes after the last kill"
            )
        if "load" in options.only:
            print(f"lockstep under CPU load: {under_load(directory('load'), options.loops)}")


if __name__ == "__main__":
    main()
