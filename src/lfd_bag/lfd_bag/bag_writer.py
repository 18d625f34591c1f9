"""Writing rosbag2 (Jazzy) bags: a directory with ``metadata.yaml`` and one MCAP file.

The bag stays readable if the writing process is killed (SIGKILL, power cut aside). What the
readers do with an MCAP file whose writer died, found by trying (mcap 1.6.0, rosbags 0.11.9):

- without a Footer and end magic, neither opens it: mcap's reader seeks to the footer at the end
  (``RecordLengthLimitExceeded`` or ``EndOfFile``), rosbags says "File end magic is invalid";
- with a DataEnd, a Footer whose summary_start is 0 and the end magic after the last complete
  record, both open it and read every message up to there (mcap's reader falls back to a linear
  scan, rosbags to its metadata scan);
- rosbags' linear scan also needs the messages in log-time order across the whole file.

So the file always ends in such a provisional end: records are buffered in memory, and each
chunk is written with a new provisional end in one ``pwrite`` over the previous one. A
``close()`` writes the real summary (chunk indexes, statistics) instead.

The trade-off is the flush interval: what has not been written is lost on a kill, and each
write ends a chunk (compressed separately, indexed once). `BagWriter` writes a chunk whenever
it reaches ``chunk_size``, and at every `BagWriter.flush`, which a recorder calls on a timer so
that at most that period is lost. A kill during the ``pwrite`` itself (microseconds per chunk)
can still tear the file. ``metadata.yaml`` is replaced atomically at each flush (not at each
chunk: it costs 50 times a small chunk to write) and lists what the MCAP file held then; after
a kill it can lag the MCAP by the chunks since, which `reindex` (``offline reindex``) puts right.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from enum import StrEnum
from importlib.metadata import version
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import yaml
from lfd_learner.atomic_file import remove_orphans, write_atomically
from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import CompressionType, Writer

from lfd_bag.bag_reader import read_raw, read_topics
from lfd_bag.errors import LfdBagError
from lfd_bag.schema import QosProfile, message_definition, qos_profiles_to_yaml, split_type_name
from lfd_bag.schema import type_hash as installed_type_hash

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
DEFAULT_CHUNK_SIZE = 768 * 1024
"""Uncompressed bytes of messages per chunk; rosbag2's MCAP default (mcap C++ chunkSize)."""

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_LIBRARY = f"lfd_bag; python mcap {version('mcap')}"


class BagError(LfdBagError):
    """A bag could not be written: it exists already, or a topic or message is not valid."""


class Compression(StrEnum):
    """Compression of the MCAP chunks. rosbag2 writes uncompressed chunks unless told otherwise."""

    NONE = "none"
    ZSTD = "zstd"


_MCAP_COMPRESSION = {Compression.NONE: CompressionType.NONE, Compression.ZSTD: CompressionType.ZSTD}


def _provisional_end() -> bytes:
    records = RecordBuilder()
    DataEnd(data_section_crc=0).write(records)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(records)
    return records.end() + _MCAP_MAGIC


class _AlwaysEndedFile:
    """The output stream of mcap's Writer: a file that between flushes ends in a valid MCAP end.

    Writes are buffered until `flush`, which writes them at the end of the data so far followed by
    a provisional end (DataEnd, Footer without summary, magic), in one pwrite over the previous
    provisional end.
    """

    _PROVISIONAL_END = _provisional_end()

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._buffer = bytearray()
        self._size = 0

    def write(self, data: bytes) -> int:
        self._buffer += data
        return len(data)

    def tell(self) -> int:
        return self._size + len(self._buffer)

    def flush(self) -> None:
        self._commit(self._PROVISIONAL_END)

    def close(self) -> None:
        """Write what is buffered (the file's real end), without a provisional end."""
        self._commit(b"")
        os.ftruncate(self._fd, self._size)
        os.fsync(self._fd)
        os.close(self._fd)

    def _commit(self, end: bytes) -> None:
        data = memoryview(self._buffer + end)
        offset = self._size
        while data:
            written = os.pwrite(self._fd, data, offset)
            data, offset = data[written:], offset + written
        self._size += len(self._buffer)
        self._buffer.clear()


@dataclass
class _Topic:
    name: str
    type_name: str
    qos_profiles: list[QosProfile]
    type_hash: str
    channel_id: int
    message_count: int = 0


@dataclass
class _Span:
    """The log times and number of messages of a file or bag."""

    start_ns: int | None = None
    end_ns: int = 0
    message_count: int = 0

    def add(self, log_time_ns: int) -> None:
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = max(self.end_ns, log_time_ns)
        self.message_count += 1

    def times(self) -> dict[str, Any]:
        start_ns = self.start_ns if self.start_ns is not None else 0
        return {"starting_time": {"nanoseconds_since_epoch": start_ns},
                "duration": {"nanoseconds": self.end_ns - start_ns}}


def _metadata(topics: list[_Topic], files: dict[str, _Span]) -> dict[str, Any]:
    """The rosbag2 BagMetadata (version 9) of a bag of these files (by name) and topics."""
    whole = _Span(min((f.start_ns for f in files.values() if f.start_ns is not None), default=None),
                  max((f.end_ns for f in files.values()), default=0),
                  sum(f.message_count for f in files.values()))
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        **{key: whole.times()[key] for key in ("duration", "starting_time")},
        "message_count": whole.message_count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": topic.name,
                    "type": topic.type_name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [p.to_dict() for p in topic.qos_profiles],
                    "type_description_hash": topic.type_hash,
                },
                "message_count": topic.message_count,
            }
            for topic in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{"path": name, **span.times(), "message_count": span.message_count}
                  for name, span in files.items()],
        "custom_data": {},
        "ros_distro": ROS_DISTRO,
    }


class BagWriter:
    """A rosbag2 bag being written: ``<path>/metadata.yaml`` and ``<path>/<name>_0.mcap``.

    Use it as a context manager, or call `close`; only a closed bag has a summary (indexes).

    Args:
        path: The bag directory; it must not exist.
        compression: ``"none"`` (rosbag2's default) or ``"zstd"``, per chunk. rosbag2 records
            chunk compression in the MCAP file only, so metadata.yaml says no compression either
            way (its compression fields are for whole-file or per-message compression).
        chunk_size: Message bytes per chunk; a full chunk is written to disk.

    Raises:
        BagError: the path exists, or the compression is unknown.
    """

    def __init__(
        self,
        path: Path,
        *,
        compression: str = Compression.NONE,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
    ) -> None:
        try:
            chunk_compression = Compression(compression)
        except ValueError:
            raise BagError(
                f"unknown compression {compression!r}; use one of {[c.value for c in Compression]}"
            ) from None
        self.path = Path(path)
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f"{self.path} exists already; a bag is never overwritten") from None
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._file = _AlwaysEndedFile(self.mcap_path)
        # Chunks are cut by flush() alone, so that each one reaches the disk with a valid end.
        self._writer = Writer(
            self._file,  # type: ignore[arg-type]  # the Writer needs write, tell and flush only
            chunk_size=sys.maxsize,
            compression=_MCAP_COMPRESSION[chunk_compression],
        )
        self._chunk_size = chunk_size
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._chunk_bytes = 0
        self._chunk_messages = 0
        self._metadata_behind = False  # chunks were written since metadata.yaml was
        self._span = _Span()  # of the messages written
        self._closed = False
        self._writer.start(profile="ros2", library=_LIBRARY)
        self._file.flush()
        self._write_metadata()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def message_count(self) -> int:
        """Messages written so far, flushed or not."""
        return sum(topic.message_count for topic in self._topics.values())

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: list[QosProfile],
        type_hash: str | None = None,
    ) -> None:
        """Add a topic (an MCAP channel, with a schema per type) to write messages on.

        Args:
            name: The topic, e.g. ``/odom``.
            type_name: Its type, ``pkg/msg/Type``; the definition must be installed.
            qos_profiles: The QoS profiles its publishers offer.
            type_hash: The RIHS01 hash; by default that of the installed type.

        Raises:
            BagError: the topic was added already or the type name is not ``pkg/msg/Type``.
            SchemaError: the type's definition or hash is not installed.
        """
        self._check_open()
        if name in self._topics:
            raise BagError(f"topic {name} is in {self.path} already")
        package, type_ = split_type_name(type_name)
        if type_name != f"{package}/msg/{type_}":
            raise BagError(f"type of {name} must be given as {package}/msg/{type_}")
        if type_name not in self._schema_ids:
            self._schema_ids[type_name] = self._writer.register_schema(
                name=type_name,
                encoding="ros2msg",
                data=message_definition(type_name).encode("utf-8"),
            )
        topic_hash = type_hash if type_hash is not None else installed_type_hash(type_name)
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding="cdr",
            schema_id=self._schema_ids[type_name],
            metadata={
                "offered_qos_profiles": qos_profiles_to_yaml(qos_profiles),
                "topic_type_hash": topic_hash,
            },
        )
        self._topics[name] = _Topic(name, type_name, list(qos_profiles), topic_hash, channel_id)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Write one CDR-serialized message; it reaches the disk with the next flush.

        Args:
            topic: A topic added with `add_topic`.
            data: The message, CDR-serialized (as rclpy's raw subscriptions give it).
            log_time_ns: When it was received (the bag's time line), ns.
            publish_time_ns: When it was published, ns.

        Raises:
            BagError: the topic was not added or the bag is closed.
        """
        self._check_open()
        try:
            entry = self._topics[topic]
        except KeyError:
            raise BagError(f"topic {topic} was not added to {self.path}") from None
        self._writer.add_message(
            channel_id=entry.channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns,
        )
        entry.message_count += 1
        self._span.add(log_time_ns)
        self._chunk_messages += 1
        self._chunk_bytes += len(data)
        if self._chunk_bytes >= self._chunk_size:
            self._write_chunk()

    def flush(self) -> None:
        """Write the messages so far to disk as one chunk, then refresh metadata.yaml.

        Nothing happens if no message was written since the last flush.
        """
        self._check_open()
        if self._write_chunk() or self._metadata_behind:
            # A topic's channel record reaches the disk in the first chunk written after
            # add_topic, so only now may metadata.yaml list the topics added since the last flush.
            self._write_metadata()

    def _write_chunk(self) -> bool:
        """The messages since the last chunk to disk as one chunk (False: there were none).
        metadata.yaml is left behind until the next flush(): writing it costs 50 times a small
        chunk (bench/bench_recorder.py), and a recorder writing it at every chunk fell behind."""
        if not self._chunk_messages:
            return False
        self._writer.flush()
        self._chunk_messages = self._chunk_bytes = 0
        self._metadata_behind = True
        return True

    def close(self) -> None:
        """Finish the MCAP file (summary and indexes) and write the final metadata.yaml."""
        if self._closed:
            return
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump(self._metadata())})
        self._writer.finish()
        self._file.close()
        self._closed = True
        self._write_metadata(durable=True)

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self.path} is closed")

    def _metadata(self) -> dict[str, Any]:
        """The rosbag2 BagMetadata (version 9) of what has been written."""
        return _metadata(list(self._topics.values()), {self.mcap_path.name: self._span})

    def _write_metadata(self, durable: bool = False) -> None:
        """Replace metadata.yaml atomically; durable: flushed to disk too, as close() needs."""
        self._metadata_behind = False
        # Flushes are not durable: they run on the recorder's only thread, which an fsync stalls.
        write_atomically(self.path / "metadata.yaml",
                         _dump({"rosbag2_bagfile_information": self._metadata()}), durable=durable)


def reindex(path: Path) -> dict[str, Any]:
    """Rebuild a bag directory's metadata.yaml from its MCAP files, as ``ros2 bag reindex``
    does: after a recorder was killed, metadata.yaml can list fewer messages (or topics) than
    the MCAP holds, and readers that go by it (rosbags) then miss them. Every message is read
    (CRCs checked); the metadata written is the bag's BagMetadata.

    Returns:
        The metadata written (metadata.yaml's rosbag2_bagfile_information).

    Raises:
        BagError: path is not a directory with MCAP files.
        BagReadError: an MCAP file is not readable.
    """
    path = Path(path)
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    if not files:
        raise BagError(f"{path} is not a bag directory with MCAP files")
    topics: dict[str, _Topic] = {}
    spans: dict[str, _Span] = {}
    for file in files:
        for info in read_topics(file):
            topics.setdefault(info.name, _Topic(info.name, info.type_name, info.offered_qos_profiles,
                                                info.type_hash, channel_id=-1))
        span = spans[file.name] = _Span()
        for message in read_raw(file):
            topics[message.topic].message_count += 1
            span.add(message.log_time_ns)
    metadata = _metadata(list(topics.values()), spans)
    write_atomically(path / "metadata.yaml", _dump({"rosbag2_bagfile_information": metadata}))
    remove_orphans(path / "metadata.yaml")  # a killed recorder's unfinished metadata
    return metadata


class _Dumper(yaml.CSafeDumper):
    """Writes repeated values out instead of as YAML aliases, as yaml-cpp does. On libyaml (in
    PyYAML's wheels): a flush's metadata.yaml took 19 CPU ms in pure Python, 3.5 ms with it (the
    same text), every flush_period of a recording."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(document: dict[str, Any]) -> str:
    return yaml.dump(document, Dumper=_Dumper, sort_keys=False, default_flow_style=False)
