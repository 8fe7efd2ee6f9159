"""A sequence of rosbag2 (MCAP) bags split by size or duration; no rclpy, used by ctramp-record.

The first bag is ``<base>``; each split starts a new bag directory ``<base>_<k>`` (k = 1, 2, ...),
each a complete rosbag2 with its own metadata.yaml (rosbags' writer holds one file per bag, so a
split is a new directory rather than a second file in the same one). Each bag re-declares every
topic seen so far, so every bag opens on its own.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys.store import Typestore

ROSBAG2_VERSION = 9


@dataclass(frozen=True)
class SplitConfig:
    max_bag_size_bytes: int = 0      # 0 = no size limit; payload bytes per bag before a split
    max_bag_duration_s: float = 0.0  # 0 = no duration limit; message-time span per bag

    def validate(self) -> None:
        if self.max_bag_size_bytes < 0:
            raise ValueError(f"max_bag_size must be >= 0 bytes, got {self.max_bag_size_bytes}")
        if self.max_bag_duration_s < 0:
            raise ValueError(f"max_bag_duration must be >= 0 s, got {self.max_bag_duration_s}")


def bag_path(base: Path, index: int) -> Path:
    return base if index == 0 else base.with_name(f"{base.name}_{index}")


def bag_sequence_paths(base: Path | str) -> list[Path]:
    """The bags a recording with output ``base`` wrote, in order (stops at the first gap)."""
    base, out, k = Path(base), [], 0
    while (p := bag_path(base, k)).is_dir():
        out.append(p)
        k += 1
    return out


class BagSequence:
    """Writes serialized (CDR) messages into a sequence of bags."""

    def __init__(self, base: Path | str, typestore: Typestore, split: SplitConfig = SplitConfig(),
                 compress: bool = False) -> None:
        split.validate()
        self.base = Path(base)
        if bag_path(self.base, 0).exists():
            raise FileExistsError(f"output bag {self.base} exists already, not overwriting")
        self.typestore = typestore
        self.split = split
        self.compress = compress
        self.paths: list[Path] = []
        self.topics: dict[str, tuple[str, list[Qos]]] = {}
        self.counts: dict[str, int] = {}
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._bytes = 0
        self._first_ns: int | None = None
        self._open_next()  # like ros2 bag record: the bag exists from the start

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def _open_next(self) -> None:
        path = bag_path(self.base, len(self.paths))
        writer = Writer(path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if self.compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        self._writer, self._connections = writer, {}
        self._bytes, self._first_ns = 0, None
        self.paths.append(path)
        for topic, (msgtype, qos) in self.topics.items():
            self._add_connection(topic, msgtype, qos)

    def _add_connection(self, topic: str, msgtype: str, qos: list[Qos]) -> None:
        assert self._writer is not None
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=qos)

    def add_topic(self, topic: str, msgtype: str, offered_qos: list[Qos] | None = None) -> None:
        """Declare a topic (its type must be registered in the typestore)."""
        if topic in self.topics:
            return
        self.topics[topic] = (msgtype, list(offered_qos or []))
        self.counts[topic] = 0
        if self._writer is None:
            raise RuntimeError("bag sequence is closed")
        self._add_connection(topic, msgtype, self.topics[topic][1])

    def _needs_split(self, timestamp_ns: int, size: int) -> bool:
        if self._first_ns is None:
            return False  # never split before a bag holds a message
        s = self.split
        if s.max_bag_size_bytes and self._bytes + size > s.max_bag_size_bytes:
            return True
        return bool(s.max_bag_duration_s and
                    timestamp_ns - self._first_ns >= s.max_bag_duration_s * 1e9)

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        if self._writer is None or topic not in self._connections:
            raise KeyError(f"topic {topic} was not added")
        if self._needs_split(timestamp_ns, len(data)):
            self._writer.close()
            self._open_next()
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self._bytes += len(data)
        self._first_ns = timestamp_ns if self._first_ns is None else self._first_ns
        self.counts[topic] += 1

    def close(self) -> None:
        """Close the current bag (writes its metadata.yaml); idempotent."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()
