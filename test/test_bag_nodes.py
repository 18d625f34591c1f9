"""The recorder and player executables over real DDS, against a node in the test process.

Bags are checked with readers nobody here wrote (rosbags, mcap + mcap_ros2).
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from lfd_bag.bag_writer import BagWriter
from lfd_bag.schema import Durability, QosProfile, type_hash
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock

from lfd_msgs.msg import EpisodeEvent

ODOM = "/test/odom"
EPISODE = "/test/episode"
UNRELIABLE = "/test/best_effort"
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)


class Graph:
    """A node of the test process and an executor that spins it until something happens."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("bag_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph() -> Iterator[Graph]:
    graph = Graph()
    yield graph
    graph.close()


def odometry(number: int) -> Odometry:
    message = Odometry()
    message.header.stamp.sec = number
    message.header.frame_id = "odom"
    message.pose.pose.position.x = 0.001 * number
    return message


def start(node_processes: list, executable: str, log_dir: Path, **parameters: Any) -> NodeProcess:
    process = node_process(
        "lfd_bag", executable, arguments=ros_arguments(parameters=parameters), log_dir=log_dir
    ).start()
    node_processes.append(process)
    return process


def wait_for_exit(process: NodeProcess, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while (code := process.poll()) is None:
        assert time.monotonic() < deadline, f"{process.name} still runs after {timeout} s"
        time.sleep(0.05)
    return code


def rosbags_messages(bag: Path) -> dict[str, list[Any]]:
    """Every message of a bag by topic, deserialized by rosbags from the bag's definitions."""
    messages: dict[str, list[Any]] = {}
    with AnyReader([bag]) as reader:
        for connection, _, data in reader.messages():
            message = reader.deserialize(data, connection.msgtype)
            messages.setdefault(connection.topic, []).append(message)
    return messages


def flushed_count(bag: Path, topic: str) -> int:
    """How many messages on `topic` the recorder has flushed to disk, by its metadata.yaml."""
    if not (bag / "metadata.yaml").exists():
        return 0
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    return counts.get(topic, 0)


def record_odometry(graph: Graph, bag: Path, count: int, rate: float) -> None:
    """Publish `count` Odometry to the recorder at `rate` and wait until it has flushed them."""
    publisher = graph.node.create_publisher(Odometry, ODOM, RELIABLE)
    assert graph.spin_until(lambda: publisher.get_subscription_count() > 0, 15), "no recorder"
    for number in range(count):
        publisher.publish(odometry(number))
        time.sleep(1 / rate)
    assert graph.spin_until(lambda: flushed_count(bag, ODOM) == count, 30), flushed_count(bag, ODOM)


def test_recorder_records_every_message_in_order(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    latched = graph.node.create_publisher(EpisodeEvent, EPISODE, LATCHED)
    latched.publish(EpisodeEvent(episode_id=41, phase="train"))  # before the recorder exists
    unreliable = graph.node.create_publisher(EpisodeEvent, UNRELIABLE, BEST_EFFORT)
    bag = tmp_path / "bag"
    recorder = start(node_processes, "recorder", tmp_path, output=str(bag))
    assert graph.spin_until(
        lambda: latched.get_subscription_count() > 0 and unreliable.get_subscription_count() > 0,
        15,
    )
    # QoS requested as the publishers offer it: transient local here, best effort there.
    (subscription,) = graph.node.get_subscriptions_info_by_topic(EPISODE)
    assert subscription.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert subscription.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    (subscription,) = graph.node.get_subscriptions_info_by_topic(UNRELIABLE)
    assert subscription.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT

    record_odometry(graph, bag, count=500, rate=1000)
    assert recorder.stop() == 0

    messages = rosbags_messages(bag)
    assert [m.header.stamp.sec for m in messages[ODOM]] == list(range(500))
    assert [(m.episode_id, m.phase) for m in messages[EPISODE]] == [(41, "train")]

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics[ODOM]["message_count"] == 500
    odom = topics[ODOM]["topic_metadata"]
    assert odom["type_description_hash"] == type_hash("nav_msgs/msg/Odometry")
    assert [p["reliability"] for p in odom["offered_qos_profiles"]] == ["reliable"]
    episode = topics[EPISODE]["topic_metadata"]["offered_qos_profiles"]
    assert [p["durability"] for p in episode] == ["transient_local"]
    with (bag / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        log_times = [message.log_time for *_, message in reader.iter_messages(topics=[ODOM])]
        publish_times = [message.publish_time for *_, message in reader.iter_messages([ODOM])]
    assert log_times == sorted(log_times)
    assert all(
        0 < log - publish < 10**9 for log, publish in zip(log_times, publish_times, strict=True)
    )


def test_killed_recorder_leaves_a_bag_both_readers_open(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    recorder = start(
        node_processes, "recorder", tmp_path, output=str(bag), topics=[ODOM], flush_period=0.2
    )
    record_odometry(graph, bag, count=300, rate=1000)
    os.killpg(recorder.pid, signal.SIGKILL)
    assert wait_for_exit(recorder, timeout=5) == -signal.SIGKILL

    assert [m.header.stamp.sec for m in rosbags_messages(bag)[ODOM]] == list(range(300))
    with (bag / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is None  # the recorder never finished the file
        stamps = [message.header.stamp.sec for *_, message in reader.iter_decoded_messages()]
    assert stamps == list(range(300))


def test_recorder_resolves_relative_names_and_warns_of_topics_that_never_appear(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    """`topics:=[test/odom, odometry]` as `ros2 bag record` takes it: test/odom is /test/odom in
    the root namespace; odometry (a typo) never appears, which the log says, with what there is."""
    bag = tmp_path / "bag"
    recorder = start(node_processes, "recorder", tmp_path, output=str(bag),
                     topics=["test/odom", "odometry"], missing_warning=1.0)
    record_odometry(graph, bag, count=20, rate=200)
    log = tmp_path / "recorder.log"
    assert graph.spin_until(lambda: "no publisher of /odometry has appeared" in log.read_text(), 30)
    assert recorder.stop() == 0
    text = log.read_text()
    assert "is the name right? (topics there are: " in text and ODOM in text
    assert "never recorded (no publisher appeared): /odometry" in text
    assert [m.header.stamp.sec for m in rosbags_messages(bag)[ODOM]] == list(range(20))


def test_a_recorder_with_small_chunks_records_as_much_as_a_default_one(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    """Issue 13: a recorder with chunk_size 4096 kept 2,350 of 22,282 messages, silently: it
    rewrote metadata.yaml at every chunk and fell behind. 4000 Odometry at 1 kHz to both (the
    default one keeps up with 10 kHz on an idle machine; the margin is for a loaded one)."""
    bags = {size: tmp_path / f"bag_{size}" for size in (4096, None)}
    for size, bag in bags.items():
        chunk = {"chunk_size": size} if size else {}
        logs = tmp_path / f"logs_{size}"
        logs.mkdir()
        start(node_processes, "recorder", logs, output=str(bag), topics=[ODOM], **chunk)
    publisher = graph.node.create_publisher(Odometry, ODOM, RELIABLE)
    assert graph.spin_until(lambda: publisher.get_subscription_count() == 2, 15), "no recorders"
    time.sleep(0.5)  # both reliable matches complete
    messages = [serialize_message(odometry(number)) for number in range(4000)]
    started = time.perf_counter()
    for number, data in enumerate(messages):
        while number >= (time.perf_counter() - started) * 1000:
            time.sleep(0.0002)
        publisher.publish(data)
    for bag in bags.values():
        assert graph.spin_until(lambda bag=bag: flushed_count(bag, ODOM) == 4000, 30), (
            f"{bag.name}: {flushed_count(bag, ODOM)} of 4000"
        )


def test_a_recorder_that_falls_behind_says_it_may_have_lost_messages(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    """A queue_depth of 2 against a burst: messages are lost, and the log says so (DDS does not)."""
    bag = tmp_path / "bag"
    recorder = start(node_processes, "recorder", tmp_path, output=str(bag), topics=[ODOM],
                     queue_depth=2)
    publisher = graph.node.create_publisher(Odometry, ODOM, QoSProfile(depth=5000))
    assert graph.spin_until(lambda: publisher.get_subscription_count() > 0, 15), "no recorder"
    time.sleep(0.5)
    for number in range(5000):
        publisher.publish(serialize_message(odometry(number)))
    assert graph.spin_until(lambda: flushed_count(bag, ODOM) > 0, 30)
    time.sleep(1.0)
    assert recorder.stop() == 0
    recorded = len(rosbags_messages(bag).get(ODOM, []))
    log = (tmp_path / "recorder.log").read_text()
    assert recorded < 5000, "the burst did not overrun the queue: no loss to report"
    assert "may have been lost" in log and "was full" in log, log


def test_recorder_refuses_to_overwrite_a_bag(node_processes: list, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    recorder = start(node_processes, "recorder", tmp_path, output=str(bag))
    assert wait_for_exit(recorder, timeout=15) != 0
    assert "exists already" in (tmp_path / "recorder.log").read_text()
    assert list(bag.iterdir()) == []


def write_replay_bag(path: Path, count: int, period_ns: int) -> list[int]:
    """A bag of `count` Odometry on ODOM and an EpisodeEvent on EPISODE every 10; log times."""
    start_ns = 1_700_000_000_000_000_000
    log_times = [start_ns + number * period_ns for number in range(count)]
    latched = QosProfile(durability=Durability.TRANSIENT_LOCAL)
    with BagWriter(path) as writer:
        writer.add_topic(ODOM, "nav_msgs/msg/Odometry", [QosProfile()])
        writer.add_topic(EPISODE, "lfd_msgs/msg/EpisodeEvent", [latched])
        for number, log_time in enumerate(log_times):
            writer.write(ODOM, serialize_message(odometry(number)), log_time, log_time - 1000)
            if number % 10 == 0:
                event = serialize_message(EpisodeEvent(episode_id=number))
                writer.write(EPISODE, event, log_time + 1, log_time)
    return log_times


class Received:
    """What the test node receives on the replayed topics, with the receive times."""

    def __init__(self, graph: Graph, clock: bool) -> None:
        self.odom: list[int] = []
        self.odom_times: list[float] = []
        self.episodes: list[int] = []
        self.clock: list[int] = []
        node = graph.node
        node.create_subscription(Odometry, ODOM, self._on_odom, RELIABLE)
        node.create_subscription(
            EpisodeEvent, EPISODE, lambda m: self.episodes.append(m.episode_id), LATCHED
        )
        if clock:
            node.create_subscription(Clock, "/clock", self._on_clock, BEST_EFFORT)

    def _on_odom(self, message: Odometry) -> None:
        self.odom.append(message.header.stamp.sec)
        self.odom_times.append(time.monotonic())

    def _on_clock(self, message: Clock) -> None:
        self.clock.append(message.clock.sec * 1_000_000_000 + message.clock.nanosec)


def test_player_replays_every_message_in_order_with_clock(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    log_times = write_replay_bag(tmp_path / "bag", count=1000, period_ns=1_000_000)
    received = Received(graph, clock=True)
    player = start(
        node_processes,
        "player",
        tmp_path,
        bag=str(tmp_path / "bag"),
        rate=0.0,
        clock=True,
        wait_for_subscribers=1,
    )
    assert graph.spin_until(lambda: len(received.odom) == 1000, timeout=20), len(received.odom)
    graph.spin_until(lambda: player.poll() is not None, timeout=10)
    assert wait_for_exit(player, timeout=1) == 0
    assert received.odom == list(range(1000))
    assert received.episodes == list(range(0, 1000, 10))
    assert received.clock, "no /clock"
    assert received.clock == sorted(received.clock)
    assert set(received.clock) <= set(log_times) | {t + 1 for t in log_times}


def test_player_keeps_the_recorded_timing(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    write_replay_bag(tmp_path / "bag", count=200, period_ns=5_000_000)  # 1 s recorded
    received = Received(graph, clock=False)
    player = start(
        node_processes,
        "player",
        tmp_path,
        bag=str(tmp_path / "bag"),
        rate=2.0,
        topics=[ODOM],
        wait_for_subscribers=1,
    )
    assert graph.spin_until(lambda: len(received.odom) == 200, timeout=20), len(received.odom)
    graph.spin_until(lambda: player.poll() is not None, timeout=10)
    assert wait_for_exit(player, timeout=1) == 0
    assert received.odom == list(range(200))
    assert received.episodes == []
    assert 0.4 < received.odom_times[-1] - received.odom_times[0] < 1.0  # 1 s at rate 2


def test_recorder_on_sim_time_logs_the_players_clock(node_processes: list, tmp_path: Path) -> None:
    log_times = write_replay_bag(tmp_path / "bag", count=200, period_ns=5_000_000)
    recorded = tmp_path / "recorded"
    recorder = start(
        node_processes,
        "recorder",
        tmp_path,
        output=str(recorded),
        topics=[ODOM],
        use_sim_time=True,
    )
    player = start(
        node_processes,
        "player",
        tmp_path,
        bag=str(tmp_path / "bag"),
        topics=[ODOM],
        clock=True,
        wait_for_subscribers=1,
    )
    assert wait_for_exit(player, timeout=20) == 0
    assert recorder.stop() == 0
    with (recorded / "recorded_0.mcap").open("rb") as stream:
        messages = [message for *_, message in make_reader(stream).iter_messages()]
    assert len(messages) == 200
    # Logged at the sim time when the recorder took it: the /clock the player published just
    # before it, or one of the next (the recorder may take it late), or an earlier (best effort).
    recorded_times = [message.log_time for message in messages]
    assert recorded_times == sorted(recorded_times)
    for recorded_time, original in zip(recorded_times, log_times, strict=True):
        assert abs(recorded_time - original) <= 50_000_000


def test_recorder_on_sim_time_flushes_while_the_clock_stands_still(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    """Its flushes (and topic discovery) go by steady time: a simulation that stops its clock
    (lockstep between episodes, a finished run) does not stop them."""
    clock = graph.node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
    publisher = graph.node.create_publisher(Odometry, ODOM, RELIABLE)
    bag = tmp_path / "bag"
    start(node_processes, "recorder", tmp_path, output=str(bag), topics=[ODOM], use_sim_time=True)

    def subscribed() -> bool:
        clock.publish(Clock(clock=Time(sec=5)))  # until the recorder has it
        return publisher.get_subscription_count() > 0

    assert graph.spin_until(subscribed, 15), "no recorder"
    for number in range(50):  # the clock stays at 5 s from here on
        publisher.publish(odometry(number))
    assert graph.spin_until(lambda: flushed_count(bag, ODOM) == 50, 30), flushed_count(bag, ODOM)


def write_sent_order_bag(path: Path, count: int) -> list[int]:
    """Odometry logged in number order but published in reverse: publish times."""
    start_ns = 1_700_000_000_000_000_000
    publish_times = [start_ns + (count - number) * 1_000_000 for number in range(count)]
    with BagWriter(path) as writer:
        writer.add_topic(ODOM, "nav_msgs/msg/Odometry", [QosProfile()])
        for number, publish_ns in enumerate(publish_times):
            log_ns = start_ns + 10**9 + number * 1_000_000
            writer.write(ODOM, serialize_message(odometry(number)), log_ns, publish_ns)
    return publish_times


def test_player_in_sent_order_replays_by_publish_time(
    graph: Graph, node_processes: list, tmp_path: Path
) -> None:
    publish_times = write_sent_order_bag(tmp_path / "bag", count=100)
    received = Received(graph, clock=True)
    player = start(node_processes, "player", tmp_path, bag=str(tmp_path / "bag"),
                   message_order="sent", clock=True, rate=0.0, wait_for_subscribers=1)
    assert graph.spin_until(lambda: len(received.odom) == 100, timeout=20), len(received.odom)
    graph.spin_until(lambda: player.poll() is not None, timeout=10)
    assert wait_for_exit(player, timeout=1) == 0
    assert received.odom == list(reversed(range(100)))
    assert received.clock == sorted(received.clock)
    assert set(received.clock) <= set(publish_times)


@pytest.mark.parametrize(("parameters", "reason"), [
    ({}, "parameter bag"),
    ({"message_order": "random"}, "parameter message_order: must be one of received, sent"),
    ({"topics": ["/not/recorded"]}, "has no topics ['/not/recorded']"),
    ({"rate": -1.0}, "parameter rate: must be >= 0"),
])
def test_player_refuses_what_it_cannot_replay(
    node_processes: list, tmp_path: Path, parameters: dict[str, Any], reason: str
) -> None:
    write_replay_bag(tmp_path / "bag", count=10, period_ns=1_000_000)
    if parameters:
        parameters = {"bag": str(tmp_path / "bag"), **parameters}
    player = start(node_processes, "player", tmp_path, **parameters)
    assert wait_for_exit(player, timeout=20) != 0
    assert reason in (tmp_path / "player.log").read_text()
