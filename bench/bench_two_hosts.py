"""The graph over two hosts, a robot and a workstation (lfd_experiment/hosts.py: network
namespaces joined by a veth pair): prints figures, asserts nothing.

1. Critique round trip: /critic/critique called by a node on the workstation and answered once
   the learner on the robot has applied the critique and saved its memory, across the link;
   against the same with every node on one host. Median of --critiques calls (after a first one
   that discovers the service) on one finished episode.
2. The recorder's loss across the link, at the control rate (25 Hz) and at 10x (250 Hz, every
   node's control_rate): of the messages the robot's publishers sent (what a node next to them
   received), the share missing from the recorder's bag on the workstation, over --episodes
   critique episodes; median of --repeats bags.
3. Discovery after the link comes back: from link up until the workstation receives odometry
   again, after a partition of --short s (within Fast DDS's 20 s participant lease: the hosts
   still know each other) and of --long s (beyond it: they forgot each other and discover
   again); with static peers (the README's choice) and with SUBNET multicast discovery; median
   of --repeats.

Run from the workspace root, as root, after `source install/setup.bash`:

    python bench/bench_two_hosts.py [--critiques 20] [--episodes 3] [--short 5] [--long 25] [--repeats 3]

It uses ROS_DOMAIN_ID (default 111) inside namespaces of its own.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from lfd_bag.bag_reader import read_messages
from lfd_experiment.headless import demonstrated_memory
from lfd_experiment.hosts import SPLIT_ENDPOINTS, HostNode, TwoHosts, start_node, two_hosts
from lfd_learner.memory_file import save_memory
from lfd_learner.messages import to_ns

from lfd_sim import initial_conditions

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
CONDITIONS = REPO / "config" / "initial_conditions.csv"
TIMEOUT = 60.0
SETTLE = 3.5  # s for endpoints seen to match (graph.wait_for_endpoints)
EPISODES = (6, 14, 11, 17, 12, 9, 16, 20)  # I_critiq conditions of 1-3 s executions


class Graph:
    """Simulator and learner on the robot, the critic on the workstation (or the robot, for
    one host); a node of the bench on the robot that keeps every topic, and the person's (the
    caller) on the critic's host keeping only the topics of caller_keeps (HostNode); recorders
    started as needed."""

    def __init__(self, hosts: TwoHosts, directory: Path, one_host: bool, control_rate: float,
                 caller_keeps: tuple[str, ...] = ("episodes",)) -> None:
        self.hosts, self.directory = hosts, directory
        self.rate = {"control_rate": control_rate}
        memory_file = directory / "memory.npz"
        save_memory(demonstrated_memory(PARAMETERS, initial_conditions.load(CONDITIONS)["train"][:40]),
                    memory_file)
        self.critic_host = "robot" if one_host else "workstation"
        start_node(hosts, "simulator", [PARAMETERS], {"stamped_cmd": True, **self.rate,
                                                      "initial_conditions": str(CONDITIONS)})
        start_node(hosts, "learner", [PARAMETERS], {"memory_file": str(memory_file), "stamped_cmd": True,
                                                    **self.rate})
        start_node(hosts, "critic", [PARAMETERS], {"critique_log": str(directory / "critiques.jsonl"),
                                                  "episode_dir": str(directory / "episodes")},
                   host=self.critic_host)
        self.robot: HostNode = hosts.robot.probe("robot_probe")
        self.caller: HostNode = getattr(hosts, self.critic_host).probe("caller", caller_keeps)
        expected = {topic: (publishers, subscribers - {"recorder"})
                    for topic, (publishers, subscribers) in SPLIT_ENDPOINTS.items()}
        self.caller.wait_for_endpoints(expected, TIMEOUT)

    def drive(self, index: int) -> tuple:
        success, message, episode_id = self.caller.reset("critique", "critiq", index, TIMEOUT)
        if not success:
            raise RuntimeError(message)
        end = self.caller.end_of(episode_id, TIMEOUT)
        if end is None:
            raise RuntimeError(f"episode {episode_id} did not end")
        return end

    @contextlib.contextmanager
    def recorder(self, name: str) -> Iterator[Path]:
        """A recorder on the workstation for the block; its finished bag afterwards."""
        bag = self.directory / name
        process = start_node(self.hosts, "recorder", [PARAMETERS], {"output": str(bag)})
        self.caller.wait_for_endpoints(SPLIT_ENDPOINTS, TIMEOUT)
        try:
            yield bag
        finally:
            process.stop()


def round_trip(directory: Path, one_host: bool, critiques: int) -> float:
    with two_hosts(domain_id(), directory) as hosts:
        graph = Graph(hosts, directory, one_host, 25.0)
        episode = graph.drive(EPISODES[0])
        seconds = []
        for _ in range(critiques + 1):
            answer = graph.caller.critique(episode.episode_id, [(0.2, 0.6, 0.0)], TIMEOUT)
            if not answer.success:
                raise RuntimeError(answer.message)
            seconds.append(answer.seconds)
        return statistics.median(seconds[1:])


def sent_by_robot(robot: HostNode, ends: list) -> dict[str, Counter]:
    """What the robot's publishers sent from the first episode's start to the last one's end, as
    the node next to them received it: stamps, and (episode, step) of the decisions."""
    first, last, ids = ends[0].start_ns, ends[-1].end_ns, {end.episode_id for end in ends}

    def stamps(what: str) -> Counter:
        return Counter(s.stamp_ns for s in robot.seen(what) if first <= s.stamp_ns <= last)

    return {"/odom": stamps("odometry"), "/ball": stamps("balls"), "/cmd_vel": stamps("commands"),
            "/lfd/decision": Counter((d.episode_id, d.step) for d in robot.seen("decisions")
                                     if d.episode_id in ids)}


def recorder_loss(directory: Path, control_rate: float, episodes: int, repeats: int) -> dict[str, float]:
    """Median share of the robot's messages the workstation's recorder did not record, per topic;
    and the median count of messages and rate of odometry the robot reached (messages,
    odometry_hz: a loaded machine falls short of 250 Hz)."""
    losses: dict[str, list[float]] = {}
    with two_hosts(domain_id(), directory) as hosts:
        graph = Graph(hosts, directory, False, control_rate)
        for repeat in range(repeats):
            with graph.recorder(f"bag_{control_rate:g}_{repeat}") as bag:
                ends = [graph.drive(EPISODES[(repeat * episodes + i) % len(EPISODES)])
                        for i in range(episodes)]
                for end in ends:  # the robot's node has taken in all they sent
                    if graph.robot.end_of(end.episode_id, TIMEOUT) is None:
                        raise RuntimeError(f"episode {end.episode_id} did not end on the robot")
                sent = sent_by_robot(graph.robot, ends)
                seconds = (ends[-1].end_ns - ends[0].start_ns) / 1e9
                time.sleep(1.0)  # for the last messages to cross
            recorded = {topic: Counter() for topic in sent}
            for m in read_messages(bag, list(sent)):
                key = ((m.message.episode_id, m.message.step) if m.topic == "/lfd/decision"
                       else to_ns(m.message.header.stamp))
                recorded[m.topic][key] += 1
            for topic, counts in sent.items():
                missing = sum((counts - recorded[topic]).values())
                losses.setdefault(topic, []).append(missing / max(1, sum(counts.values())))
            losses.setdefault("messages", []).append(sum(sum(c.values()) for c in sent.values()))
            losses.setdefault("odometry_hz", []).append(sum(sent["/odom"].values()) / seconds)
    return {topic: statistics.median(values) for topic, values in losses.items()}


def rediscovery(directory: Path, discovery: str, partition: float, repeats: int) -> float:
    """Median s from link up to the workstation's first odometry after it."""
    seconds = []
    with two_hosts(domain_id(), directory, discovery) as hosts:
        graph = Graph(hosts, directory, False, 25.0, ("episodes", "odometry"))
        graph.drive(EPISODES[0])  # the simulator publishes odometry from its first episode on
        for _ in range(repeats):
            with hosts.partition() as link:
                time.sleep(partition)
            (link,) = link
            deadline = time.monotonic() + TIMEOUT
            while not (after := [s.received_ns for s in graph.caller.seen("odometry")
                                 if s.received_ns > link.up_monotonic_ns]):
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no odometry {TIMEOUT} s after the link came up")
                time.sleep(0.005)
            seconds.append((min(after) - link.up_monotonic_ns) / 1e9)
            time.sleep(SETTLE)
    return statistics.median(seconds)


def domain_id() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--critiques", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--short", type=float, default=5.0)
    parser.add_argument("--long", type=float, default=25.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "111")
    with tempfile.TemporaryDirectory(prefix="bench_two_hosts_") as tmp:
        root = Path(tmp)
        print(f"1. critique round trip, median of {args.critiques}:")
        split = round_trip(root / "split", False, args.critiques)
        one = round_trip(root / "one", True, args.critiques)
        print(f"   across the link {split * 1e3:.2f} ms, on one host {one * 1e3:.2f} ms "
              f"(ratio {split / one:.2f})")

        print(f"2. the recorder's loss across the link, {args.episodes} episodes, median of {args.repeats}:")
        for rate in (25.0, 250.0):
            loss = recorder_loss(root / f"rate_{rate:g}", rate, args.episodes, args.repeats)
            shares = ", ".join(f"{topic} {100 * share:.2f} %" for topic, share in loss.items()
                               if topic not in ("messages", "odometry_hz"))
            print(f"   {rate:g} Hz ({loss['messages']:.0f} messages, odometry at "
                  f"{loss['odometry_hz']:.0f} Hz reached): {shares}")

        print(f"3. from link up to odometry on the workstation, median of {args.repeats}:")
        for discovery in ("static_peers", "subnet"):
            for partition in (args.short, args.long):
                seconds = rediscovery(root / f"{discovery}_{partition:g}", discovery, partition, args.repeats)
                print(f"   {discovery}, after {partition:g} s down: {seconds:.2f} s")


if __name__ == "__main__":
    main()
