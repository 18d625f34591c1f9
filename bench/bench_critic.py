"""How fast the critic takes in the graph's messages: prints figures, asserts nothing.

1. Executors: how fast each rclpy executor drains a subscription's backlog of nav_msgs/Odometry
   (messages a publisher in another process sent and had acknowledged before the drain began),
   messages per second, median of repeats: the events executor the critic's own callbacks run
   on, the SingleThreadedExecutor, and the MultiThreadedExecutor (4 threads) that would have
   served the blocking learner call instead (lfd_critic/critic_node.py explains the choice).
2. The critic node (the installed executable): synthetic episodes (START, K + 1 odometry and
   ball states, K + 1 decisions, END) published as fast as this process can; the time until the
   critic reports the last one complete, as steps per second and messages per second. A lockstep
   graph of simulator, teacher and learner runs at a few hundred steps per second here
   (bench/bench_sim.py), three messages per step for the critic.

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_critic.py [--messages 4000] [--episodes 20] [--steps 100] [--repeats 3]

It uses ROS_DOMAIN_ID (default 112) and localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseStamped
from lfd_experiment.graph import node_process, ros_arguments
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.messages import decision_msg, to_time
from lfd_learner.nodes import EVENT_QOS
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from lfd_msgs.msg import Decision, EpisodeEvent
from lfd_msgs.srv import GetEpisode

TOPIC = "/bench/odom"
DEPTH = 5000  # Fast DDS keeps at most this many samples per reader by default
EXECUTORS: dict[str, Callable[[rclpy.Context], Executor]] = {
    "events": lambda context: EventsExecutor(context=context),
    "single-threaded": lambda context: SingleThreadedExecutor(context=context),
    "multi-threaded (4)": lambda context: MultiThreadedExecutor(num_threads=4, context=context),
}


def publish(count: int) -> None:
    """The publisher process: wait for the subscriber, send count messages, wait for the acks."""
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    publisher = node.create_publisher(Odometry, TOPIC, QoSProfile(depth=DEPTH))
    while publisher.get_subscription_count() == 0:
        time.sleep(0.01)
    time.sleep(0.5)  # let the reliable match complete on both sides
    message = Odometry()
    for number in range(count):
        message.header.stamp.sec = number
        publisher.publish(message)
    publisher.wait_for_all_acked(Duration(seconds=30))
    node.destroy_node()
    rclpy.shutdown()


def drain_rate(kind: str, count: int) -> float:
    """Messages per second one executor takes a backlog of count messages from the queue."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("bench_subscriber", context=context)
    received: list[int] = []
    node.create_subscription(Odometry, TOPIC, lambda m: received.append(m.header.stamp.sec),
                             QoSProfile(depth=DEPTH))
    executor = EXECUTORS[kind](context)
    executor.add_node(node)
    subprocess.run([sys.executable, __file__, "publish", "--messages", str(count)], check=True, timeout=120)
    start = time.perf_counter()
    deadline = time.monotonic() + 60
    while len(received) < count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    elapsed = time.perf_counter() - start
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    if received != list(range(count)):
        print(f"  {kind}: received {len(received)} of {count}")
    return len(received) / elapsed


def bench_executors(count: int, repeats: int) -> None:
    print(f"drain of a backlog of {count} Odometry, messages/s, median of {repeats}:")
    rates = {kind: statistics.median(drain_rate(kind, count) for _ in range(repeats)) for kind in EXECUTORS}
    for kind, rate in rates.items():
        print(f"  {kind:20s} {rate:8.0f}")
    print(f"  events / multi-threaded: {rates['events'] / rates['multi-threaded (4)']:.1f}")


def episode_messages(episode_id: int, steps: int) -> list[tuple[str, object]]:
    """(topic, message) of one synthetic critique episode, in publishing order."""
    start_ns = episode_id * 100_000_000_000
    stamps = [start_ns + k * 40_000_000 for k in range(steps + 1)]
    event = EpisodeEvent(event=EpisodeEvent.START, episode_id=episode_id, phase="critique",
                         start_stamp=to_time(start_ns))
    messages: list[tuple[str, object]] = [("episode", event)]
    for k, stamp in enumerate(stamps):
        odometry = Odometry()
        odometry.header.stamp, odometry.header.frame_id = to_time(stamp), "odom"
        odometry.child_frame_id = "base_link"
        odometry.pose.pose.position.x, odometry.pose.pose.orientation.w = 0.01 * k, 1.0
        ball = PoseStamped()
        ball.header.stamp, ball.header.frame_id = to_time(stamp), "odom"
        ball.pose.position.x = 3.0 - 0.01 * k
        step = Step(stamp, k, [0.0] * 6, Command(1.0, 0.0), (k, k), (0.1, 0.1))
        messages += [("odom", odometry), ("ball", ball), ("decision", decision_msg(step, episode_id, 0))]
    end = EpisodeEvent(event=EpisodeEvent.END, episode_id=episode_id, phase="critique",
                       start_stamp=to_time(start_ns), end_stamp=to_time(stamps[-1]), steps=steps,
                       outcome=EpisodeEvent.OUTCOME_SUCCESS)
    return [*messages, ("episode", end)]


def critic_rate(episodes: int, steps: int, first_id: int, log_dir: Path) -> float:
    """Steps per second the critic node assembled complete records of a burst of episodes at."""
    critic = node_process("lfd_critic", "critic", log_dir=log_dir, arguments=ros_arguments(
        parameters={"critique_log": str(log_dir / "critiques.jsonl"),
                    "episode_dir": str(log_dir / f"episodes-{first_id}")}, node_name="critic")).start()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("bench_world", context=context)
    deep = QoSProfile(depth=DEPTH)
    publishers = {"episode": node.create_publisher(EpisodeEvent, "lfd/episode", EVENT_QOS),
                  "odom": node.create_publisher(Odometry, "odom", deep),
                  "ball": node.create_publisher(PoseStamped, "ball", deep),
                  "decision": node.create_publisher(Decision, "lfd/decision", deep)}
    client = node.create_client(GetEpisode, "/critic/get_episode")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        if not client.wait_for_service(timeout_sec=30):
            raise SystemExit(f"no critic; its log is {critic.log_path}")
        while not all(p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.01)
        time.sleep(0.5)
        burst = [m for e in range(first_id, first_id + episodes) for m in episode_messages(e, steps)]
        start = time.perf_counter()
        for topic, message in burst:
            publishers[topic].publish(message)
        last = first_id + episodes - 1
        while True:
            future = client.call_async(GetEpisode.Request(episode_id=last))
            executor.spin_until_future_complete(future, timeout_sec=30)
            if future.result().success:
                return episodes * steps / (time.perf_counter() - start)
            time.sleep(0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        critic.stop()


def bench_critic(episodes: int, steps: int, repeats: int) -> None:
    print(f"critic node, a burst of {episodes} episodes of {steps} steps, median of {repeats}:")
    with tempfile.TemporaryDirectory() as directory:
        rates = [critic_rate(episodes, steps, 1 + repeat * episodes, Path(directory))
                 for repeat in range(repeats)]
    rate = statistics.median(rates)
    print(f"  {rate:8.0f} steps/s ({3 * rate:.0f} messages/s); runs: {', '.join(f'{r:.0f}' for r in rates)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", choices=["bench", "publish"], default="bench")
    parser.add_argument("--messages", type=int, default=4000, help=f"backlog to drain (at most {DEPTH})")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    options = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "112")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if options.mode == "publish":
        publish(options.messages)
        return
    bench_executors(min(options.messages, DEPTH), options.repeats)
    bench_critic(options.episodes, options.steps, options.repeats)


if __name__ == "__main__":
    main()
