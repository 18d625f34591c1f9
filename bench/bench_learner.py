"""How fast the learner is: prints figures, asserts nothing.

1. ScaledNearestNeighbour.query against numpy brute force (brute_force_nearest), microseconds
   per query at 1e3 to 1e6 datapoints in 3-D (one lookup group), with random m >= 1 and some
   m large (as critiques leave them). Goals: <= 20 us at the paper's scale (~1e4 datapoints),
   <= 200 us at 1e6, >= 10x faster than brute force at 1e5.
2. NearestNeighbourPolicy.act per step (both groups) over a memory of ~1e4 datapoints.
3. Odometry-to-cmd_vel latency through DDS: this script publishes odometry and ball pose pairs
   (exact sync, follow_episodes false, stamped_cmd true) to a learner process (the installed
   executable) with a memory file of random datapoints, and measures from publishing the ball
   pose (the message that completes the step) to receiving that step's command, one step at a
   time. Goals: p50 < 1 ms, p99 < 2 ms. Also the learner process's CPU time per step (all its
   threads: DDS, deserialization, the step), from /proc: what a loaded machine must find for it.

Medians over repeats. Run from the workspace root after `source install/setup.bash`:

    python bench/bench_learner.py [--repeats 5] [--steps 3000] [--parts nn policy dds]

It uses ROS_DOMAIN_ID (default 114) and localhost-only discovery. On a shared, loaded machine
the latency's p99 measures the scheduler (a step that has to wait for another process's time
slice takes about 4 ms); as root, `chrt -f 10 python bench/bench_learner.py --parts dds` runs
this script and the learner it starts at a real-time priority, which shows the latency of the
code itself. (Do not do that with the CPU-bound parts: they would hold a core.)
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("ROS_DOMAIN_ID", "114")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from lfd_experiment.graph import node_process, ros_arguments
from lfd_learner.command import Command
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.memory_file import save_memory
from lfd_learner.messages import to_ns, to_time
from lfd_learner.nearest_neighbour import ScaledNearestNeighbour, brute_force_nearest
from lfd_learner.nodes import INPUT_QOS, STATUS_QOS
from lfd_learner.policy import NearestNeighbourPolicy
from nav_msgs.msg import Odometry
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.qos import QoSProfile

from lfd_msgs.msg import MemoryStatus

REPO = Path(__file__).resolve().parents[1]
SIZES = (1_000, 10_000, 100_000, 1_000_000)


def random_m(rng: np.random.Generator, n: int) -> np.ndarray:
    m = 1.0 + rng.exponential(0.5, n)
    large = rng.random(n) < 0.05
    m[large] = rng.uniform(10.0, 1e3, large.sum())
    return m


def per_query_us(query: Callable[[np.ndarray], object], queries: np.ndarray, repeats: int) -> float:
    """Median over repeats of the mean time of one query, in microseconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for z in queries:
            query(z)
        times.append((time.perf_counter() - start) / len(queries) * 1e6)
    return statistics.median(times)


def bench_nearest_neighbour(repeats: int) -> None:
    print("1-NN query, 3-D, random m (5% of them 10-1000), us per query, median of", repeats)
    print(f"  {'points':>9} {'KD-tree':>9} {'brute':>10} {'ratio':>7}")
    rng = np.random.default_rng(0)
    for n in SIZES:
        points = rng.uniform(0.0, 1.0, size=(n, 3))
        m = random_m(rng, n)
        m_list = m.tolist()  # as the policy passes it: both forms (query's docstring)
        index = ScaledNearestNeighbour(points)
        queries = rng.uniform(0.0, 1.0, size=(2000, 3))
        tree = per_query_us(lambda z, index=index, m=m, m_list=m_list: index.query(z, m, m_list),
                            queries, repeats)
        brute_queries = queries[: max(10, 2_000_000 // n)]
        brute = per_query_us(lambda z, points=points, m=m: brute_force_nearest(z, points, m),
                             brute_queries, repeats)
        print(f"  {n:>9} {tree:>9.1f} {brute:>10.1f} {brute / tree:>6.0f}x")


def random_memory(n: int, lookup: str = "grouped", seed: int = 1) -> Memory:
    """n datapoints spread like the learner's observations, in demonstrations of 75 steps."""
    rng = np.random.default_rng(seed)
    scale = np.array([1.5, 0.05, 0.05, 2.5, 0.05, 0.05])
    demonstrations = []
    for trajectory_id, start in enumerate(range(0, n, 75), 1):
        k = min(75, n - start)
        demonstrations.append((trajectory_id, Trajectory(rng.normal(size=(k, 6)) * scale,
                                                         rng.normal(size=(k, 2)) * 0.05)))
    memory = Memory.from_demonstrations(demonstrations, lookup)
    return memory.with_m(np.vstack([random_m(rng, n) for _ in memory.groups]).T)


def bench_policy(repeats: int) -> None:
    n = 10_000
    rng = np.random.default_rng(2)
    observations = rng.normal(size=(2000, 6)) * [1.5, 0.05, 0.05, 2.5, 0.05, 0.05]
    previous = Command(0.5, 0.1)
    for lookup in ("grouped", "joint"):
        policy = NearestNeighbourPolicy(random_memory(n, lookup))
        us = per_query_us(lambda o, policy=policy: policy.act(o, previous), observations, repeats)
        print(f"NearestNeighbourPolicy.act, {lookup}, {n} datapoints: {us:.1f} us per step")


class LatencyProbe:
    """The learner's world, reduced to what latency needs: odometry and ball out, commands in."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_learner_probe", context=self.context)
        self.odom = self.node.create_publisher(Odometry, "odom", INPUT_QOS)
        self.ball = self.node.create_publisher(PoseStamped, "ball", INPUT_QOS)
        self.received: dict[int, int] = {}  # command stamp -> perf_counter_ns at reception
        self.statuses: list[MemoryStatus] = []
        self.node.create_subscription(TwistStamped, "cmd_vel", self._on_command, QoSProfile(depth=100))
        self.node.create_subscription(MemoryStatus, "lfd/memory", self.statuses.append, STATUS_QOS)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odometry_msg, self.ball_msg = Odometry(), PoseStamped()
        self.odometry_msg.header.frame_id = self.ball_msg.header.frame_id = "odom"
        self.odometry_msg.child_frame_id = "base_link"
        self.odometry_msg.pose.pose.orientation.w = self.ball_msg.pose.orientation.w = 1.0

    def _on_command(self, msg: TwistStamped) -> None:
        self.received[to_ns(msg.header.stamp)] = time.perf_counter_ns()

    def spin_until(self, condition: Callable[[], object], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def step(self, i: int) -> float | None:
        """One step stamped now; the latency in ms (None if no command came within a second)."""
        stamp = self.node.get_clock().now().nanoseconds
        t = 0.01 * i
        self.odometry_msg.header.stamp = self.ball_msg.header.stamp = to_time(stamp)
        self.odometry_msg.pose.pose.position.x = 0.5 * np.sin(t)
        self.ball_msg.pose.position.x, self.ball_msg.pose.position.y = 3.0 - 0.5 * np.cos(t), 1.0
        self.odom.publish(self.odometry_msg)
        sent = time.perf_counter_ns()
        self.ball.publish(self.ball_msg)
        if not self.spin_until(lambda: stamp in self.received, 1.0):
            return None
        return (self.received.pop(stamp) - sent) / 1e6

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def process_cpu_s(pid: int) -> float:
    """CPU time (user + system, all threads) a process has used: /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_dds_latency(repeats: int, steps: int) -> None:
    with tempfile.TemporaryDirectory() as directory:
        memory_file = Path(directory) / "memory.npz"
        save_memory(random_memory(10_000), memory_file)
        parameters = {"memory_file": str(memory_file), "stamped_cmd": True, "follow_episodes": False,
                      "input_sync": "exact"}
        learner = node_process("lfd_learner", "learner", log_dir=Path(directory), arguments=ros_arguments(
            [REPO / "config" / "lfd.yaml"], parameters, node_name="learner")).start()
        probe = LatencyProbe()
        try:
            ready = probe.spin_until(lambda: probe.statuses and probe.odom.get_subscription_count()
                                     and probe.ball.get_subscription_count(), 30.0)
            if not ready:
                print("DDS latency: the learner did not come up")
                return
            for i in range(200):  # warm-up: discovery completes, caches fill
                probe.step(i)
            p50s, p99s = [], []
            print(f"odometry+ball -> cmd_vel through DDS, memory of 10000 datapoints, {steps} steps "
                  f"per repeat, ms:")
            for repeat in range(repeats):
                cpu_before = process_cpu_s(learner.pid)
                latencies = [probe.step(i) for i in range(steps)]
                cpu_us = (process_cpu_s(learner.pid) - cpu_before) / steps * 1e6
                got = np.array([x for x in latencies if x is not None])
                p50, p99 = np.percentile(got, 50), np.percentile(got, 99)
                p50s.append(p50)
                p99s.append(p99)
                print(f"  repeat {repeat}: p50 {p50:.3f}  p99 {p99:.3f}  max {got.max():.3f}  "
                      f"lost {len(latencies) - len(got)}  learner CPU {cpu_us:.0f} us/step")
            print(f"  median over repeats: p50 {statistics.median(p50s):.3f} ms, "
                  f"p99 {statistics.median(p99s):.3f} ms")
        finally:
            probe.close()
            learner.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--parts", nargs="+", choices=("nn", "policy", "dds"),
                        default=["nn", "policy", "dds"])
    args = parser.parse_args()
    if "nn" in args.parts:
        bench_nearest_neighbour(args.repeats)
    if "policy" in args.parts:
        bench_policy(args.repeats)
    if "dds" in args.parts:
        bench_dds_latency(min(args.repeats, 3), args.steps)


if __name__ == "__main__":
    main()
