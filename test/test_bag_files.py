"""lfd_bag's bags as readers nobody here wrote see them: rosbags, mcap + mcap_ros2, Foxglove.

No ROS graph: bags are written with BagWriter from real messages (serialized by rclpy), then
every field is compared with what each reader decodes from the bag's own definitions.
"""

from __future__ import annotations

import array
import dataclasses
import json
import math
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist
from lfd_bag.bag_reader import BagReadError, read_messages, read_raw, read_topics
from lfd_bag.bag_writer import BagError, BagWriter
from lfd_bag.offline_cli import main as offline_main
from lfd_bag.schema import (
    INFINITE_NS,
    Durability,
    History,
    Liveliness,
    QosProfile,
    Reliability,
    message_definition,
    msg_text,
    qos_profiles_from_yaml,
    qos_profiles_to_yaml,
    type_hash,
)
from lfd_critic.episode import EpisodeRecord
from lfd_critic.scene import scene
from lfd_critic.scene_node import marker
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_sim.world import Bounds, InitialCondition, Outcome
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

from lfd_msgs.msg import Decision, EpisodeEvent

RELIABLE = QosProfile(
    history=History.UNKNOWN,
    depth=0,
    deadline_ns=INFINITE_NS,
    lifespan_ns=INFINITE_NS,
    liveliness=Liveliness.AUTOMATIC,
    liveliness_lease_duration_ns=INFINITE_NS,
)
LATCHED = dataclasses.replace(RELIABLE, durability=Durability.TRANSIENT_LOCAL)
BEST_EFFORT = dataclasses.replace(RELIABLE, reliability=Reliability.BEST_EFFORT)
TOPICS = {
    "/odom": ("nav_msgs/msg/Odometry", [RELIABLE]),
    "/cmd_vel": ("geometry_msgs/msg/Twist", [RELIABLE, BEST_EFFORT]),
    "/clock": ("rosgraph_msgs/msg/Clock", [BEST_EFFORT]),
    "/decision": ("lfd_msgs/msg/Decision", [RELIABLE]),
    "/episode": ("lfd_msgs/msg/EpisodeEvent", [LATCHED]),
    "/scene": ("visualization_msgs/msg/MarkerArray", [RELIABLE]),
}
START_NS = 1_700_000_000_123_456_789


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample(topic: str, i: int) -> Any:
    """Message i on a topic, every field set to something recognisable."""
    t = START_NS + i * 10_000_000
    if topic == "/odom":
        message = Odometry()
        message.header.stamp, message.header.frame_id = stamp(t), "odom"
        message.child_frame_id = "base_link"
        message.pose.pose.position.x, message.pose.pose.position.y = 1.5 * i, -0.25 * i
        message.pose.pose.orientation.z, message.pose.pose.orientation.w = 0.6, 0.8
        message.pose.covariance = [i + k / 64 for k in range(36)]
        message.twist.twist.linear.x, message.twist.twist.angular.z = 0.3, -0.1 * i
        message.twist.covariance = [-(i + k / 32) for k in range(36)]
        return message
    if topic == "/cmd_vel":
        message = Twist()
        message.linear.x, message.angular.z = 0.5 + i, 1e-9 * i
        return message
    if topic == "/clock":
        return Clock(clock=stamp(t))
    if topic == "/decision":
        message = Decision(episode_id=7, step=i, memory_revision=3 + i)
        message.header.stamp, message.header.frame_id = stamp(t), "odom"
        message.observation = [0.1 * i, 0.2, -0.3, 4.0, 5.5, 6.25]
        message.datapoint = [i, 2**32 - 1, 0]
        message.distance = [0.5 * i, 1e300]
        message.command.linear.x, message.command.angular.z = 0.4, -0.7
        return message
    if topic == "/scene":
        return scene_sample(i, t)
    message = EpisodeEvent(event=EpisodeEvent.END, episode_id=7 + i, phase="critique")
    message.initial_condition.set, message.initial_condition.index = "critiq", 4 + i
    message.initial_condition.ball_vx, message.initial_condition.robot_theta = -0.5, 3.0
    message.outcome = EpisodeEvent.OUTCOME_OUT_OF_BOUNDS
    message.start_stamp, message.end_stamp, message.steps = stamp(START_NS), stamp(t), 250 + i
    return message


def scene_sample(i: int, t: int) -> MarkerArray:
    """The scene node's markers (scene_node.marker of scene.scene): trails, heading, circle, bounds
    and a critiqued path coloured per segment; the fields it leaves alone set too."""
    steps = 3 + i
    stamps = [t + k * 40_000_000 for k in range(steps + 1)]
    decisions = tuple(Step(stamps[k], k, np.zeros(6), Command(0.0, 0.0), (k,), (0.5,)) for k in range(steps))
    record = EpisodeRecord(
        episode_id=7, phase="critique", initial=InitialCondition(2.0, 1.0, -0.5, 0.0),
        outcome=Outcome.SUCCESS, start_ns=stamps[0], end_ns=stamps[-1], steps=steps,
        stamps_ns=np.array(stamps), robot=np.array([[0.1 * k, 0.05 * k, 0.2] for k in range(steps + 1)]),
        ball=np.array([[2.0 - 0.1 * k, 1.0] for k in range(steps + 1)]), decisions=decisions)
    labels = np.array([0.0, 1.0] + [math.nan] * (steps - 2))
    shapes = scene(Bounds(0.0, 5.0, -5.0, 5.0), 0.3, [(0.1 * k, 0.0, 0.1 * k) for k in range(i + 2)],
                   [(2.0 - 0.1 * k, 1.0) for k in range(i + 2)], (record, labels))
    markers = [marker(shape, k, "odom", t) for k, shape in enumerate(shapes)]
    markers[0].text, markers[0].lifetime.sec, markers[0].frame_locked = f"scene {i}", 2, True
    markers[1].mesh_resource, markers[1].texture.format = "package://lfd/robot.dae", "png"
    markers[1].texture.data = [137, 80, 78, 71, i]
    return MarkerArray(markers=markers)


def samples(count: int) -> list[tuple[str, Any, int, int]]:
    """(topic, message, log time, publish time): `count` per topic, interleaved in time."""
    return [
        (topic, sample(topic, i), START_NS + i * 10_000_000 + k, START_NS + i * 10_000_000 - 5)
        for i in range(count)
        for k, topic in enumerate(TOPICS)
    ]


def write_bag(path: Path, messages: list[tuple[str, Any, int, int]], **options: Any) -> Path:
    with BagWriter(path, **options) as writer:
        for topic, (type_name, profiles) in TOPICS.items():
            writer.add_topic(topic, type_name, profiles)
        for topic, message, log_time, publish_time in messages:
            writer.write(topic, serialize_message(message), log_time, publish_time)
    return path


def plain(value: Any) -> Any:
    """A message of rclpy, rosbags, mcap_ros2 or JSON as nested dicts and lists."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):  # rosbags; constants (upper case) are fields there
        fields = dataclasses.fields(value)
        names = [f.name for f in fields if f.name != "__msgtype__" and not f.name.isupper()]
        return {name: plain(getattr(value, name)) for name in names}
    if isinstance(value, SimpleNamespace):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, dict):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, array.array, np.ndarray, bytes)):  # mcap_ros2: uint8[] as bytes
        return [plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def expected(messages: list[tuple[str, Any, int, int]]) -> list[tuple[str, Any, int, int]]:
    return [(topic, plain(message), log, publish) for topic, message, log, publish in messages]


@pytest.fixture
def bag(tmp_path: Path) -> tuple[Path, list[tuple[str, Any, int, int]]]:
    messages = samples(4)
    return write_bag(tmp_path / "bag", messages, chunk_size=2000), messages


def test_rosbags_reads_every_field(bag: tuple[Path, list]) -> None:
    path, messages = bag
    with AnyReader([path]) as reader:  # its types come from the bag's own definitions
        assert {c.topic: c.msgtype for c in reader.connections} == {
            topic: type_name for topic, (type_name, _) in TOPICS.items()
        }
        read = [
            (connection.topic, plain(reader.deserialize(data, connection.msgtype)), log_time)
            for connection, log_time, data in reader.messages()
        ]  # rosbags gives the log time only
    assert read == [(topic, message, log) for topic, message, log, _ in expected(messages)]


def test_mcap_ros2_reads_every_field(bag: tuple[Path, list]) -> None:
    path, messages = bag
    with (path / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        read = [
            (channel.topic, plain(decoded), message.log_time, message.publish_time)
            for _, channel, message, decoded in reader.iter_decoded_messages()
        ]
    assert read == expected(messages)


def test_own_reader_reads_every_field_of_directory_and_bare_file(bag: tuple[Path, list]) -> None:
    path, messages = bag
    for source in (path, path / "bag_0.mcap"):
        read = [
            (m.topic, plain(m.message), m.log_time_ns, m.publish_time_ns)
            for m in read_messages(source)
        ]
        assert read == expected(messages)
    assert [m.topic for m in read_raw(path, ["/episode"])] == ["/episode"] * 4
    assert [(t.name, t.type_name, t.offered_qos_profiles) for t in read_topics(path)] == [
        (topic, type_name, profiles) for topic, (type_name, profiles) in TOPICS.items()
    ]


def test_zstd_chunks_are_read_by_both(tmp_path: Path) -> None:
    messages = samples(3)
    path = write_bag(tmp_path / "bag", messages, compression="zstd")
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == len(messages)
    with (path / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        assert {chunk.compression for chunk in reader.get_summary().chunk_indexes} == {"zstd"}
        assert sum(1 for _ in reader.iter_messages()) == len(messages)


def test_metadata_is_rosbag2_jazzy_version_9(bag: tuple[Path, list]) -> None:
    path, messages = bag
    document = yaml.safe_load((path / "metadata.yaml").read_text())
    assert list(document) == ["rosbag2_bagfile_information"]
    info = document["rosbag2_bagfile_information"]
    assert set(info) == {
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    }
    log_times = [log for _, _, log, _ in messages]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["message_count"] == len(messages)
    assert info["starting_time"] == {"nanoseconds_since_epoch": min(log_times)}
    assert info["duration"] == {"nanoseconds": max(log_times) - min(log_times)}
    assert (info["compression_format"], info["compression_mode"]) == ("", "")
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["files"] == [
        {
            "path": "bag_0.mcap",
            "starting_time": info["starting_time"],
            "duration": info["duration"],
            "message_count": len(messages),
        }
    ]
    assert info["custom_data"] == {}
    for entry in info["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        type_name, profiles = TOPICS[topic["name"]]
        assert entry["message_count"] == 4
        assert topic["type"] == type_name
        assert topic["serialization_format"] == "cdr"
        assert topic["type_description_hash"] == type_hash(type_name)
        assert topic["type_description_hash"].startswith("RIHS01_")
        assert isinstance(topic["offered_qos_profiles"], list)
        assert topic["offered_qos_profiles"] == [p.to_dict() for p in profiles]
    assert "&id" not in (path / "metadata.yaml").read_text()  # no YAML aliases


def test_mcap_records_are_rosbag2s(bag: tuple[Path, list]) -> None:
    path, _ = bag
    with (path / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schemas = {schema.id: schema for schema in summary.schemas.values()}
        for channel in summary.channels.values():
            type_name, profiles = TOPICS[channel.topic]
            schema = schemas[channel.schema_id]
            assert (schema.name, schema.encoding) == (type_name, "ros2msg")
            assert schema.data.decode() == message_definition(type_name)
            assert channel.message_encoding == "cdr"
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert qos_profiles_from_yaml(channel.metadata["offered_qos_profiles"]) == profiles
            assert channel.metadata["topic_type_hash"] == type_hash(type_name)
        (rosbag2,) = list(reader.iter_metadata())
        assert rosbag2.name == "rosbag2"
        serialized = yaml.safe_load(rosbag2.metadata["serialized_metadata"])
        assert serialized["version"] == 9
        assert serialized["message_count"] == 24


def test_odometry_schema_has_rosbag2s_layout() -> None:
    # rosbag2_cpp's LocalMessageDefinitionSource: depth first, sorted at each level, each type
    # once, named as the .msg files name them.
    order = [
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    text = msg_text("nav_msgs/msg/Odometry") + "".join(
        "\n" + "=" * 80 + "\n" + f"MSG: {name}\n" + msg_text(name) for name in order
    )
    assert message_definition("nav_msgs/msg/Odometry") == text
    assert text.startswith("# This represents an estimate of a position and velocity")
    assert "\n\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text


def test_schema_equals_rosbag2s_own_unit_test(tmp_path: Path, monkeypatch: Any) -> None:
    # rosbag2 (jazzy) rosbag2_cpp/test/.../test_local_message_definition_source.cpp,
    # can_find_msg_deps, with its rosbag2_test_msgdefs files.
    package = "rosbag2_test_msgdefs"
    (tmp_path / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (tmp_path / "share/ament_index/resource_index/packages" / package).touch()
    (tmp_path / "share" / package / "msg").mkdir(parents=True)
    (tmp_path / "share" / package / "msg/BasicMsg.msg").write_text("float32 c\n")
    (tmp_path / "share" / package / "msg/ComplexMsg.msg").write_text(f"{package}/BasicMsg b\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    assert message_definition(f"{package}/ComplexMsg") == (
        "rosbag2_test_msgdefs/BasicMsg b\n"
        "\n"
        "================================================================================\n"
        "MSG: rosbag2_test_msgdefs/BasicMsg\n"
        "float32 c\n"
    )


def test_qos_profiles_are_encoded_as_rosbag2_jazzy_does() -> None:
    text = qos_profiles_to_yaml([RELIABLE])
    assert text == (
        "- history: unknown\n"
        "  depth: 0\n"
        "  reliability: reliable\n"
        "  durability: volatile\n"
        "  deadline:\n"
        "    sec: 9223372036\n"
        "    nsec: 854775807\n"
        "  lifespan:\n"
        "    sec: 9223372036\n"
        "    nsec: 854775807\n"
        "  liveliness: automatic\n"
        "  liveliness_lease_duration:\n"
        "    sec: 9223372036\n"
        "    nsec: 854775807\n"
        "  avoid_ros_namespace_conventions: false"
    )
    assert qos_profiles_from_yaml(text) == [RELIABLE]
    version_8 = text.replace("unknown", "3").replace("reliable", "1").replace("volatile", "2")
    assert qos_profiles_from_yaml(version_8.replace("automatic", "1")) == [RELIABLE]
    assert qos_profiles_to_yaml([]) == "[]"


def test_an_existing_bag_is_never_overwritten(bag: tuple[Path, list]) -> None:
    path, _ = bag
    before = (path / "bag_0.mcap").read_bytes()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(path)
    assert (path / "bag_0.mcap").read_bytes() == before


def test_killed_writer_leaves_a_bag_both_readers_open(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    # A process that writes 12 messages, flushes, writes 3 more and dies by SIGKILL.
    script = f"""
import os, signal
from pathlib import Path
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from lfd_bag.bag_writer import BagWriter
from lfd_bag.schema import QosProfile
writer = BagWriter(Path({str(path)!r}))
writer.add_topic("/odom", "nav_msgs/msg/Odometry", [QosProfile()])
for i in range(15):
    odometry = Odometry()
    odometry.header.stamp.sec = i
    writer.write("/odom", serialize_message(odometry), 1000 + i, 1000 + i)
    if i == 11:
        writer.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""
    process = subprocess.run([sys.executable, "-c", script], check=False, timeout=30)
    assert process.returncode == -signal.SIGKILL
    with AnyReader([path]) as reader:
        stamps = [
            reader.deserialize(data, connection.msgtype).header.stamp.sec
            for connection, _, data in reader.messages()
        ]
    assert stamps == list(range(12))
    with (path / "bag_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is None  # unfinished: no summary, a provisional end
        decoded = [message.header.stamp.sec for *_, message in reader.iter_decoded_messages()]
    assert decoded == list(range(12))
    assert [m.message.header.stamp.sec for m in read_messages(path)] == list(range(12))
    assert [t.name for t in read_topics(path)] == ["/odom"]
    assert (
        yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
            "message_count"
        ]
        == 12
    )


_LAGGING_WRITER = """
import os, signal, sys
from pathlib import Path
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from lfd_bag.bag_writer import BagWriter
from lfd_bag.schema import QosProfile
writer = BagWriter(Path(sys.argv[1]), chunk_size=2000)
writer.add_topic("/odom", "nav_msgs/msg/Odometry", [QosProfile()])
for i in range(60):
    if i == 20:
        writer.add_topic("/late", "nav_msgs/msg/Odometry", [QosProfile()])
    odometry = Odometry()
    odometry.header.stamp.sec = i
    writer.write("/late" if i >= 20 and i % 2 else "/odom", serialize_message(odometry), 1000 + i, i)
    if i == 11:
        writer.flush()
if sys.argv[2] == "kill":
    os.kill(os.getpid(), signal.SIGKILL)
writer.close()
"""


def test_reindex_rebuilds_the_metadata_a_killed_recorder_left_behind(tmp_path: Path) -> None:
    """Issue 13: after a kill, metadata.yaml listed fewer messages than the MCAP held (848 of
    854, once 0 of 49), and rosbags reads the topics it lists. Chunks written after the last
    flush, and a topic added since, are in the MCAP, not in metadata.yaml, until `offline
    reindex`."""
    killed, closed = tmp_path / "killed", tmp_path / "closed"
    for path, end in ((killed, "kill"), (closed, "close")):
        subprocess.run([sys.executable, "-c", _LAGGING_WRITER, str(path), end], check=False,
                       timeout=30)

    def rosbags_stamps(path: Path) -> list[int]:
        with AnyReader([path]) as reader:
            return sorted(reader.deserialize(data, c.msgtype).header.stamp.sec
                          for c, _, data in reader.messages())

    def metadata(path: Path) -> dict:
        return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]

    in_mcap = [m.message.header.stamp.sec for m in read_messages(killed / "killed_0.mcap")]
    assert len(in_mcap) > 12 and metadata(killed)["message_count"] == 12
    odom = [i for i in in_mcap if i < 20 or i % 2 == 0]
    assert rosbags_stamps(killed) == odom  # rosbags reads the topics metadata.yaml lists
    assert offline_main(["reindex", str(killed)]) == 0
    assert rosbags_stamps(killed) == sorted(in_mcap)
    reindexed = metadata(killed)
    assert reindexed["message_count"] == len(in_mcap)
    assert [t["topic_metadata"]["name"] for t in reindexed["topics_with_message_count"]] == [
        "/odom", "/late"]
    # Of a bag closed after all 60 messages, reindexing gives the metadata its writer wrote.
    written = metadata(closed)
    assert offline_main(["reindex", str(closed)]) == 0
    assert metadata(closed) == written
    assert offline_main(["reindex", str(tmp_path / "none")]) == 1


def test_a_fresh_bag_is_already_readable(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "bag")
    writer.add_topic("/odom", "nav_msgs/msg/Odometry", [QosProfile()])
    with AnyReader([tmp_path / "bag"]) as reader:
        assert list(reader.messages()) == []
    assert list(read_raw(tmp_path / "bag")) == []
    writer.close()


def test_reading_what_is_not_a_bag_fails_clearly(tmp_path: Path) -> None:
    with pytest.raises(BagReadError, match="metadata.yaml"):
        list(read_raw(tmp_path))
    (tmp_path / "not.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(BagReadError, match="not a readable MCAP file"):
        list(read_raw(tmp_path / "not.mcap"))


FOXGLOVE_READER = """
const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");

async function main() {
  const handle = await fs.open(process.argv[2], "r");
  const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(handle) });
  const decoders = new Map();
  const messages = [];
  for await (const record of reader.readMessages()) {
    const channel = reader.channelsById.get(record.channelId);
    const schema = reader.schemasById.get(channel.schemaId);
    if (!decoders.has(channel.id)) {
      const definition = parse(new TextDecoder().decode(schema.data), { ros2: true });
      decoders.set(channel.id, new MessageReader(definition));
    }
    const message = decoders.get(channel.id).readMessage(record.data);
    messages.push([channel.topic, message, record.logTime, record.publishTime]);
  }
  await handle.close();
  const plain = (key, value) => {
    if (typeof value === "bigint") return value.toString();
    return ArrayBuffer.isView(value) ? Array.from(value) : value;
  };
  process.stdout.write(JSON.stringify({ profile: reader.header.profile, messages }, plain));
}
main().catch((error) => { console.error(error); process.exit(1); });
"""
FOXGLOVE_PACKAGES = [
    "@mcap/core",
    "@mcap/nodejs",
    "@foxglove/rosmsg",
    "@foxglove/rosmsg2-serialization",
]


@pytest.fixture(scope="session")
def foxglove_reader(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A node script reading MCAP with Foxglove's libraries, npm-installed for this session."""
    if shutil.which("npm") is None or shutil.which("node") is None:
        pytest.skip("npm or node is not installed")
    directory = tmp_path_factory.mktemp("foxglove")
    (directory / "package.json").write_text('{"private": true}\n')
    install = ["npm", "install", "--no-audit", "--no-fund", "--loglevel=error", *FOXGLOVE_PACKAGES]
    try:
        subprocess.run(install, cwd=directory, capture_output=True, timeout=30, check=True)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as error:
        pytest.skip(f"npm could not install {FOXGLOVE_PACKAGES} quickly: {error}")
    script = directory / "read_mcap.cjs"
    script.write_text(FOXGLOVE_READER)
    return script


def test_foxglove_reads_every_field(bag: tuple[Path, list], foxglove_reader: Path) -> None:
    path, messages = bag
    output = subprocess.run(
        ["node", str(foxglove_reader), str(path / "bag_0.mcap")],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    document = json.loads(output.stdout)
    assert document["profile"] == "ros2"
    read = [
        (topic, plain(message), int(log), int(publish))
        for topic, message, log, publish in document["messages"]
    ]
    assert read == expected(messages)
