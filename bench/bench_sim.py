"""How fast the simulated world runs: prints figures, asserts nothing.

1. World.step, the pure dynamics in this process: steps per second, median of repeats.
2. The headless teacher loop (World + Controller(TeacherPolicy), as test_teacher.py runs it) on
   I_test: steps per second; what the policy and the world cost without any messages.
3. The lockstep graph through DDS: the simulator (clock_mode lockstep, stamped_cmd) and the
   teacher (use_sim_time, stamped_cmd), the installed executables, each in its process; a
   number of episodes of phase "teacher" from I_test, each started by /simulator/reset and
   awaited on lfd/episode. Real-time factor = simulated s (steps * dt) / wall s, and steps per
   second; median and range over repeats. Once with Fast DDS's default transports, once with
   FASTDDS_BUILTIN_TRANSPORTS=SHM, each in a child process of its own (this script's own
   participant must use the transport the nodes use).
4. --profile: the same lockstep run once more with both nodes under cProfile; the functions
   that take the most time, per simulated step.
5. Publishing a step's Odometry and Decision (lockstep QoS) to a reader in another process:
   as message classes, refilled (as the nodes published them before), and as bytes
   (lfd_learner.messages, as they publish them now); median us a message, building it
   included, and the ratio.

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_sim.py [--episodes 30] [--repeats 3] [--profile]

It uses ROS_DOMAIN_ID (default 111) and localhost-only discovery.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pstats
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from lfd_experiment.graph import NodeProcess, executable_path, node_process, ros_arguments
from lfd_learner.command import Command
from lfd_learner.controller import Controller, Step
from lfd_learner.geometry import quaternion_from_yaw
from lfd_learner.messages import decision_cdr, decision_msg, odometry_cdr, set_time
from lfd_learner.nodes import EVENT_QOS, STATE_LOCKSTEP_QOS
from lfd_learner.parameter_file import node_parameters
from lfd_sim.initial_conditions import load
from lfd_sim.teacher import TeacherPolicy, TeacherRules
from lfd_sim.world import InitialCondition, Outcome, World, WorldConfig, measured_inputs
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from lfd_msgs.msg import Decision, EpisodeEvent
from lfd_msgs.srv import Reset

REPO = Path(__file__).resolve().parents[1]
CONFIG_FILE = REPO / "config" / "lfd.yaml"
SETS_FILE = REPO / "config" / "initial_conditions.csv"
CONFIG = WorldConfig.from_parameters(node_parameters(CONFIG_FILE, "simulator"))
TRANSPORTS = {"default": None, "SHM": "SHM"}
TIMEOUT = 120.0
# Runs a node's script under cProfile with a CPU-time clock (time blocked waiting for messages
# does not count), profiling only between SIGUSR1 and SIGUSR2 (start-up does not count either),
# and writes the profile at SIGUSR2.
PROFILED = """
import cProfile, os, runpy, signal, sys, time
output, script = sys.argv[1], sys.argv[2]
sys.argv = sys.argv[2:]
profile = cProfile.Profile(time.process_time)
def dump(*_):
    profile.disable()
    profile.dump_stats(output + ".part")
    os.replace(output + ".part", output)
signal.signal(signal.SIGUSR1, lambda *_: profile.enable())
signal.signal(signal.SIGUSR2, dump)
try:
    runpy.run_path(script, run_name="__main__")
except SystemExit:
    pass
"""


def bench_world(repeats: int, steps: int = 50_000) -> None:
    world = World(CONFIG)
    command = Command(0.5, 0.1)
    rates = []
    for _ in range(repeats):
        world.reset(InitialCondition(4.5, 4.5, -0.05, -0.05))
        start = time.perf_counter()
        for _ in range(steps):
            world.step(command)
        rates.append(steps / (time.perf_counter() - start))
    print(f"World.step (pure dynamics + outcome), {steps} steps, median of {repeats}: "
          f"{statistics.median(rates):,.0f} steps/s = RTF {statistics.median(rates) * CONFIG.dt:,.0f} "
          f"[{min(rates):,.0f} .. {max(rates):,.0f}]")


def bench_headless_teacher(repeats: int) -> None:
    rules = TeacherRules.from_parameters(node_parameters(CONFIG_FILE, "teacher"))
    controller = Controller(TeacherPolicy(rules, CONFIG.limits, CONFIG.dt), CONFIG.limits, CONFIG.dt)
    world = World(CONFIG)
    conditions = load(SETS_FILE)["test"]
    rates = []
    for _ in range(repeats):
        steps = 0
        start = time.perf_counter()
        for initial in conditions:
            state, outcome = world.reset(initial), Outcome.NONE
            controller.reset()
            while outcome is Outcome.NONE:
                inputs = measured_inputs(state, state.step)
                command = controller.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y).command
                state, outcome = world.step(command)
            steps += state.step
        rates.append(steps / (time.perf_counter() - start))
    print(f"headless teacher on I_test ({steps} steps), median of {repeats}: "
          f"{statistics.median(rates):,.0f} steps/s = RTF {statistics.median(rates) * CONFIG.dt:,.0f} "
          f"[{min(rates):,.0f} .. {max(rates):,.0f}]")


def start_nodes(log_dir: Path, profile_dir: Path | None) -> list[NodeProcess]:
    """The simulator and the teacher, as the graph starts them for a deterministic lockstep run."""
    nodes = [("simulator", {"clock_mode": "lockstep", "stamped_cmd": True,
                            "initial_conditions": str(SETS_FILE)}),
             ("teacher", {"use_sim_time": True, "stamped_cmd": True})]
    processes = []
    for name, parameters in nodes:
        arguments = ros_arguments([CONFIG_FILE], parameters, node_name=name)
        process = node_process("lfd_sim", name, arguments=arguments, log_dir=log_dir)
        if profile_dir is not None:
            process.command = [sys.executable, "-c", PROFILED, str(profile_dir / f"{name}.prof"),
                               str(executable_path("lfd_sim", name)), *arguments]
        processes.append(process.start())
    return processes


class Driver:
    """The bench's node: starts episodes, waits for their END."""

    def __init__(self) -> None:
        rclpy.init()
        self.node = rclpy.create_node("bench_sim")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.ends: dict[int, EpisodeEvent] = {}
        self.node.create_subscription(EpisodeEvent, "lfd/episode", self._on_event, EVENT_QOS)
        self.reset_client = self.node.create_client(Reset, "/simulator/reset")

    def _on_event(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.END:
            self.ends[msg.episode_id] = msg

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise SystemExit(f"bench: {what} not within {timeout} s")
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_graph(self) -> None:
        """Until the teacher takes the simulator's topics and the simulator takes its commands."""
        def nodes(infos: list) -> set[str]:
            return {info.node_name for info in infos}
        self.spin_until(lambda: self.reset_client.service_is_ready(), TIMEOUT, "the reset service")
        self.spin_until(lambda: "teacher" in nodes(self.node.get_subscriptions_info_by_topic("/odom"))
                        and "teacher" in nodes(self.node.get_subscriptions_info_by_topic("/ball"))
                        and "simulator" in nodes(self.node.get_subscriptions_info_by_topic("/cmd_vel")),
                        TIMEOUT, "the teacher")

    def episode(self, index: int) -> int:
        """Run the teacher on I_test[index]; its steps."""
        future = self.reset_client.call_async(Reset.Request(phase="teacher", set="test", index=index))
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        response = future.result()
        if response is None or not response.success:
            raise SystemExit(f"bench: reset refused: {response and response.message}")
        episode_id = response.episode_id
        self.spin_until(lambda: episode_id in self.ends, TIMEOUT, f"END of episode {episode_id}")
        return self.ends[episode_id].steps

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time a process has used (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def signal_all(processes: list[NodeProcess], sig: signal.Signals) -> None:
    """Signal the nodes, and give them the time to take it (their spin loop wakes every 0.1 s)."""
    for process in processes:
        os.kill(process.pid, sig)
    time.sleep(0.5)


def lockstep(episodes: int, repeats: int, profile_dir: Path | None) -> None:
    """The child process: one transport, all repeats; prints a RESULT line for the parent:
    per run, steps, wall s, and CPU s of the simulator, the teacher and this driver."""
    with tempfile.TemporaryDirectory(prefix="lfd-bench-sim-") as directory:
        processes = start_nodes(Path(directory), profile_dir)
        driver = Driver()
        runs = []
        pids = [process.pid for process in processes] + [os.getpid()]
        try:
            driver.wait_for_graph()
            driver.episode(0)  # warm-up: every endpoint matched, every code path loaded
            if profile_dir is not None:
                signal_all(processes, signal.SIGUSR1)
            for _ in range(repeats):
                cpu = [cpu_seconds(pid) for pid in pids]
                start = time.perf_counter()
                steps = sum(driver.episode(index) for index in range(episodes))
                wall = time.perf_counter() - start
                runs.append((steps, wall, *(cpu_seconds(pid) - c for pid, c in zip(pids, cpu, strict=True))))
            if profile_dir is not None:
                signal_all(processes, signal.SIGUSR2)
                driver.spin_until(lambda: all((profile_dir / f"{p.name}.prof").exists() for p in processes),
                                  TIMEOUT, "the profiles")
        finally:
            driver.close()
            for process in processes:
                process.stop()
    print("RESULT " + json.dumps(runs), flush=True)


def bench_lockstep(episodes: int, repeats: int) -> dict[str, float]:
    print(f"lockstep simulator + teacher through DDS, {episodes} episodes of I_test per run, "
          f"{repeats} runs, control rate {1 / CONFIG.dt:g} Hz:")
    medians = {}
    for label, transports in TRANSPORTS.items():
        env = dict(os.environ)
        env.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
        if transports:
            env["FASTDDS_BUILTIN_TRANSPORTS"] = transports
        runs = child_runs(env, episodes, repeats)
        rtfs = [steps * CONFIG.dt / wall for steps, wall, *_ in runs]
        rates = [steps / wall for steps, wall, *_ in runs]
        medians[label] = statistics.median(rtfs)
        cpu = [statistics.median(run[2 + i] / run[0] * 1e3 for run in runs) for i in range(3)]
        print(f"  {label:7s} RTF {statistics.median(rtfs):5.1f}x [{min(rtfs):.1f} .. {max(rtfs):.1f}]  "
              f"{statistics.median(rates):6.0f} steps/s = {1e3 / statistics.median(rates):.2f} ms/step "
              f"({runs[0][0]} steps per run); CPU ms/step: simulator {cpu[0]:.2f}, teacher {cpu[1]:.2f}, "
              f"driver {cpu[2]:.2f}")
    print(f"  SHM / default: {medians['SHM'] / medians['default']:.2f}")
    return medians


def child_runs(env: dict[str, str], episodes: int, repeats: int,
               profile_dir: Path | None = None) -> list[list[float]]:
    command = [sys.executable, __file__, "lockstep", "--episodes", str(episodes), "--repeats", str(repeats)]
    if profile_dir is not None:
        command += ["--profile-dir", str(profile_dir)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"bench child failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    (line,) = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    return json.loads(line.removeprefix("RESULT "))


def bench_profile(episodes: int, top: int) -> None:
    with tempfile.TemporaryDirectory(prefix="lfd-bench-profile-") as directory:
        profile_dir = Path(directory)
        ((steps, wall, *_),) = child_runs(dict(os.environ), episodes, 1, profile_dir)
        print(f"profile: {steps} steps in {wall:.2f} s under cProfile, CPU time only "
              f"(RTF {steps * CONFIG.dt / wall:.1f}x: cProfile itself slows the nodes down)")
        for name in ("simulator", "teacher"):
            stats = pstats.Stats(str(profile_dir / f"{name}.prof"))
            entries = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)  # tottime
            total = sum(entry[2] for _, entry in entries)
            print(f"  {name}: {total / steps * 1e6:.0f} us of profiled CPU per step; "
                  f"top {top} functions by own time, us per step:")
            for (file, line, function), (_, calls, tottime, cumtime, _) in entries[:top]:
                where = f"{Path(file).name}:{line}" if line else file
                print(f"    {tottime / steps * 1e6:7.1f} own {cumtime / steps * 1e6:8.1f} cum "
                      f"{calls / steps:5.1f} calls  {function} ({where})")


PUBLISHED = {"bench/odom": OdometryMsg, "bench/decision": Decision}  # the topics of 5.


def subscribe() -> None:
    """The reader of 5., in a process of its own, until SIGINT."""
    rclpy.init()
    node = rclpy.create_node("bench_reader")
    for topic, msg_type in PUBLISHED.items():
        node.create_subscription(msg_type, topic, lambda _: None, STATE_LOCKSTEP_QOS, raw=True)
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        rclpy.spin(node)


def bench_publish(repeats: int, count: int = 2000) -> None:
    reader = subprocess.Popen([sys.executable, __file__, "subscribe"])
    rclpy.init()
    node = rclpy.create_node("bench_writer")
    try:
        publishers = {topic: node.create_publisher(msg_type, topic, STATE_LOCKSTEP_QOS)
                      for topic, msg_type in PUBLISHED.items()}
        deadline = time.monotonic() + TIMEOUT
        while any(p.get_subscription_count() < 1 for p in publishers.values()):
            if time.monotonic() > deadline:
                raise SystemExit("bench: the reader did not appear")
            time.sleep(0.05)
        time.sleep(1.0)
        odometry, decision = OdometryMsg(), Decision()
        odometry.header.frame_id, odometry.child_frame_id = "odom", "base_link"
        step = Step(0, 0, np.arange(6.0), Command(0.5, 0.1), (12, 345), (0.2, 0.3))

        def odometry_classes(k: int) -> None:
            set_time(odometry.header.stamp, k)
            pose = odometry.pose.pose
            pose.position.x, pose.position.y = 1.0, 2.0
            o = pose.orientation
            o.x, o.y, o.z, o.w = quaternion_from_yaw(0.5)
            odometry.twist.twist.linear.x, odometry.twist.twist.angular.z = 0.5, 0.1
            publishers["bench/odom"].publish(odometry)

        ways: dict[str, dict[str, Callable[[int], None]]] = {
            "Odometry": {
                "classes": odometry_classes,
                "bytes": lambda k: publishers["bench/odom"].publish(
                    odometry_cdr(k, "odom", "base_link", 1.0, 2.0, 0.5, 0.5, 0.1))},
            "Decision": {
                "classes": lambda k: publishers["bench/decision"].publish(decision_msg(step, 1, k, decision)),
                "bytes": lambda k: publishers["bench/decision"].publish(decision_cdr(step, 1, k))},
        }
        print(f"\npublishing to a reader in another process ({count} messages, median of {repeats}):")
        for name, by_way in ways.items():
            medians: dict[str, list[float]] = {way: [] for way in by_way}
            for _ in range(repeats):
                for way, publish in by_way.items():
                    times = []
                    for k in range(count):
                        start = time.perf_counter()
                        publish(k)
                        end = time.perf_counter()
                        times.append(end - start)
                        while time.perf_counter() < end + 0.0002:
                            pass  # a busy process's pace (a sleep would idle the core and cool it)
                    medians[way].append(statistics.median(times) * 1e6)
            classes, raw = (statistics.median(medians[way]) for way in ("classes", "bytes"))
            print(f"  {name:9s} as message classes {classes:5.1f} us, as bytes {raw:5.1f} us "
                  f"(ratio {classes / raw:.2f})")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        reader.send_signal(signal.SIGINT)
        reader.wait(TIMEOUT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", choices=["bench", "lockstep", "subscribe"], default="bench")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="also profile the nodes with cProfile")
    parser.add_argument("--top", type=int, default=14, help="functions shown per profiled node")
    parser.add_argument("--profile-dir", type=Path, help=argparse.SUPPRESS)
    options = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "111")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="lfd-bench-log-"))
    if options.mode == "lockstep":
        lockstep(options.episodes, options.repeats, options.profile_dir)
        return
    if options.mode == "subscribe":
        subscribe()
        return
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    bench_world(options.repeats)
    bench_headless_teacher(options.repeats)
    bench_lockstep(options.episodes, options.repeats)
    bench_publish(options.repeats)
    if options.profile:
        bench_profile(options.episodes, options.top)


if __name__ == "__main__":
    main()
