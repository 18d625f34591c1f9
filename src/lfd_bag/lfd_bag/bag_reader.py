"""Reading rosbag2 MCAP bags offline, without a ROS graph.

A bag is a rosbag2 directory (its files listed in ``metadata.yaml``) or a bare ``.mcap`` file.
Messages come in log-time order; `read_messages` deserializes them into the generated Python
types (imported by name, so the type's package must be installed), `read_raw` leaves them CDR.
A bag whose recorder was killed reads up to its last flush (see `lfd_bag.bag_writer`).

Chunk CRCs are checked where the writer stored them (ours and rosbag2's do): a damaged bag
fails with BagReadError instead of handing out altered messages.
"""

from __future__ import annotations

import heapq
import importlib
import struct
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from rclpy.serialization import deserialize_message
from zstandard import ZstdError

from lfd_bag.errors import LfdBagError
from lfd_bag.schema import QosProfile, SchemaError, qos_profiles_from_yaml, split_type_name


class BagReadError(LfdBagError):
    """A bag could not be read: missing, not rosbag2 MCAP, or a type is not installed."""


class RawMessage(NamedTuple):
    """One message as stored: CDR bytes."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


class BagMessage(NamedTuple):
    """One message, deserialized into its generated Python type."""

    topic: str
    type_name: str
    message: Any
    log_time_ns: int
    publish_time_ns: int


class TopicInfo(NamedTuple):
    """What a bag says about one of its topics."""

    name: str
    type_name: str
    offered_qos_profiles: list[QosProfile]
    type_hash: str


def mcap_files(bag_path: Path) -> list[Path]:
    """The MCAP files of a bag: those metadata.yaml lists for a directory, or the bare .mcap.

    Raises:
        BagReadError: there is no such bag.
    """
    bag_path = Path(bag_path)
    if bag_path.is_file():
        return [bag_path]
    metadata_path = bag_path / "metadata.yaml"
    if not metadata_path.is_file():
        raise BagReadError(f"{bag_path} is neither an MCAP file nor a bag with a metadata.yaml")
    try:
        info = yaml.safe_load(metadata_path.read_text(encoding="utf-8"))[
            "rosbag2_bagfile_information"
        ]
        storage, names = info["storage_identifier"], info["relative_file_paths"]
        if not (isinstance(names, list) and all(isinstance(name, str) for name in names)):
            raise TypeError(f"relative_file_paths is {names!r}, not a list of file names")
    except (yaml.YAMLError, KeyError, TypeError) as error:
        raise BagReadError(f"{metadata_path} is not rosbag2 metadata: {error!r}") from None
    if storage != "mcap":
        raise BagReadError(f"{bag_path} is stored as {storage!r}; only mcap is read")
    files = [bag_path / Path(name).name for name in names]
    if missing := [str(path) for path in files if not path.is_file()]:
        raise BagReadError(f"files of {bag_path} are missing: {missing}")
    return files


def read_topics(bag_path: Path) -> list[TopicInfo]:
    """The topics of a bag, from its MCAP channels, in the order they were added.

    Raises:
        BagReadError: the bag cannot be read.
    """
    topics: dict[str, TopicInfo] = {}
    for path in mcap_files(bag_path):
        with _mcap_stream(path) as stream:
            summary = make_reader(stream).get_summary()
            if summary is not None:
                schemas, channels = summary.schemas, list(summary.channels.values())
            else:  # an unfinished file: schemas and channels are in its data section only
                stream.seek(0)
                schemas, channels = {}, []
                for record in StreamReader(stream).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels.append(record)
        for channel in channels:
            if channel.topic not in topics:
                topics[channel.topic] = _topic_info(path, channel, schemas)
    return list(topics.values())


def read_raw(bag_path: Path, topics: Collection[str] | None = None) -> Iterator[RawMessage]:
    """The messages of a bag (only those on `topics` if given), CDR, in log-time order.

    Raises:
        BagReadError: (while iterating) the bag cannot be read.
    """
    files = [_raw_messages(path, topics) for path in mcap_files(bag_path)]
    yield from heapq.merge(*files, key=lambda message: message.log_time_ns)


def read_messages(bag_path: Path, topics: Collection[str] | None = None) -> Iterator[BagMessage]:
    """The messages of a bag (only those on `topics` if given), deserialized, in log-time order.

    Raises:
        BagReadError: (while iterating) the bag cannot be read or a type is not installed.
    """
    types: dict[str, type] = {}
    for raw in read_raw(bag_path, topics):
        if raw.type_name not in types:
            types[raw.type_name] = message_type(raw.type_name)
        message = deserialize_message(raw.data, types[raw.type_name])
        yield BagMessage(raw.topic, raw.type_name, message, raw.log_time_ns, raw.publish_time_ns)


def message_type(type_name: str) -> type:
    """The generated Python class of `pkg/msg/Type`, e.g. ``nav_msgs.msg.Odometry``.

    Raises:
        BagReadError: the type is not installed.
    """
    try:
        package, name = split_type_name(type_name)
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (SchemaError, ImportError, AttributeError) as error:
        raise BagReadError(f"message type {type_name} is not installed: {error}") from None


@contextmanager
def _mcap_stream(path: Path) -> Iterator[IO[bytes]]:
    """The open file of a ROS 2 MCAP file; MCAP errors while it is used become BagReadError."""
    try:
        with path.open("rb") as stream:
            if make_reader(stream).get_header().profile != "ros2":
                raise BagReadError(f"{path} is not a ROS 2 MCAP file (its profile is not ros2)")
            stream.seek(0)
            yield stream
    except OSError as error:
        raise BagReadError(f"cannot read {path}: {error}") from None
    except (McapError, CRCValidationError, struct.error, ZstdError) as error:
        # What mcap's readers raise for a damaged file: their own errors, a failed CRC, a
        # record cut short (struct), a chunk that does not decompress (zstd).
        detail = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        raise BagReadError(f"{path} is not a readable MCAP file: {detail}") from None


def _raw_messages(path: Path, topics: Collection[str] | None) -> Iterator[RawMessage]:
    with _mcap_stream(path) as stream:
        wanted = None if topics is None else list(topics)
        reader = make_reader(stream, validate_crcs=True)
        if reader.get_summary() is None:
            # An unfinished file: mcap's indexed reader falls back to a linear scan that does
            # not check CRCs; scan it with one that does.
            stream.seek(0)
            reader = NonSeekingReader(stream, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(topics=wanted):
            if schema is None or channel.message_encoding != "cdr":
                raise BagReadError(f"{path}: topic {channel.topic} is not CDR of a ROS 2 type")
            yield RawMessage(
                channel.topic, schema.name, message.data, message.log_time, message.publish_time
            )


def _topic_info(path: Path, channel: Channel, schemas: dict[int, Schema]) -> TopicInfo:
    if channel.schema_id not in schemas:
        raise BagReadError(f"{path}: topic {channel.topic} has no schema (no ROS 2 type)")
    try:
        profiles = qos_profiles_from_yaml(channel.metadata.get("offered_qos_profiles", ""))
    except SchemaError as error:
        raise BagReadError(f"{path}: topic {channel.topic}: {error}") from None
    return TopicInfo(
        channel.topic,
        schemas[channel.schema_id].name,
        profiles,
        channel.metadata.get("topic_type_hash", ""),
    )
