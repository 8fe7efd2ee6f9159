"""Copy what a truncated MCAP file holds into a complete one, with the mcap library; no rclpy.

A recorder killed with SIGKILL leaves its open ``.mcap`` without summary section or footer, and
the chunk it was writing (if any) cut short. Everything before the cut is whole: an MCAP writer
appends a chunk in one write, after its schemas, channels and messages are final. So the mcap
stream reader yields every complete record in order, and the truncated tail ends the stream with
a short read (``EndOfFile`` or ``struct.error``). ``copy_readable`` writes those records through
mcap's ``Writer`` into a new file that has chunk and message indexes, statistics, a summary and a
footer, which any MCAP reader (rosbags, the mcap CLI, Foxglove) opens.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Iterator

import zstandard
from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.records import Attachment, Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType, Writer

# What a cut or damaged record raises while it is parsed or decompressed.
READ_ERRORS = (McapError, struct.error, ValueError, RuntimeError, zstandard.ZstdError)
COMPRESSION = {"": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


class NotMcapError(ValueError):
    """The file is not MCAP, or it ends before its header record is complete."""


@dataclass
class TopicRecord:
    """One channel of the copy, with what rosbag2's metadata.yaml needs to describe it."""
    topic: str
    msgtype: str               # the schema's name ('' for a channel without schema)
    message_encoding: str      # 'cdr' for ROS 2
    metadata: dict[str, str]   # the channel's metadata: rosbag2 keeps offered_qos_profiles here
    schema_encoding: str       # 'ros2msg' or 'ros2idl'
    schema_data: bytes
    message_count: int = 0


@dataclass
class CopyResult:
    source: Path
    profile: str
    size_bytes: int
    kept_bytes: int            # source bytes up to the end of its last complete record
    complete: bool             # the source had its footer: nothing was lost, the copy is not needed
    stop_reason: str = ""      # why reading stopped before the footer
    topics: list[TopicRecord] = field(default_factory=list)
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None


class _Copier:
    """Registers schemas and channels once each (a complete file repeats them in its summary) and
    copies messages under the new channel ids."""

    def __init__(self, dst: BinaryIO, header: Header, result: CopyResult) -> None:
        self._dst, self._header, self.result = dst, header, result
        self._writer: Writer | None = None
        self._schemas: dict[int, tuple[int, Schema]] = {}        # source id -> (new id, record)
        self._channels: dict[int, tuple[int, TopicRecord]] = {}  # source id -> (new id, topic)

    def _open(self, compression: str) -> Writer:
        if self._writer is None:
            self._writer = Writer(self._dst, compression=COMPRESSION.get(compression, CompressionType.ZSTD))
            library = f"{self._header.library}; recovered by ctramp-bag-reindex ({LIBRARY_IDENTIFIER})"
            self._writer.start(profile=self._header.profile, library=library)
        return self._writer

    def add(self, record: McapRecord) -> None:
        if isinstance(record, Chunk):
            self._open(record.compression)
            for inner in breakup_chunk(record, validate_crc=True):
                self.add(inner)
        elif isinstance(record, Schema) and record.id not in self._schemas:
            new_id = self._open("").register_schema(record.name, record.encoding, record.data)
            self._schemas[record.id] = (new_id, record)
        elif isinstance(record, Channel) and record.id not in self._channels:
            self._add_channel(record)
        elif isinstance(record, Message) and record.channel_id in self._channels:
            new_id, topic = self._channels[record.channel_id]
            self._open("").add_message(new_id, record.log_time, record.data, record.publish_time,
                                       record.sequence)
            topic.message_count += 1
            r = self.result
            r.message_count += 1
            r.start_ns = record.log_time if r.start_ns is None else min(r.start_ns, record.log_time)
            r.end_ns = record.log_time if r.end_ns is None else max(r.end_ns, record.log_time)
        elif isinstance(record, Attachment):
            self._open("").add_attachment(record.create_time, record.log_time, record.name,
                                          record.media_type, record.data)
        elif isinstance(record, Metadata):
            self._open("").add_metadata(record.name, record.metadata)

    def _add_channel(self, record: Channel) -> None:
        schema_id, schema = self._schemas.get(record.schema_id, (0, None))
        new_id = self._open("").register_channel(record.topic, record.message_encoding, schema_id,
                                                 record.metadata)
        topic = TopicRecord(record.topic, schema.name if schema else "", record.message_encoding,
                            dict(record.metadata), schema.encoding if schema else "",
                            schema.data if schema else b"")
        self._channels[record.id] = (new_id, topic)
        self.result.topics.append(topic)

    def finish(self) -> None:
        self._open("").finish()


def _header(records: Iterator[McapRecord], path: Path) -> Header:
    try:
        first = next(records, None)
    except READ_ERRORS as exc:
        size = path.stat().st_size
        with path.open("rb") as f:
            start = f.read(len(MCAP0_MAGIC))
        if size == 0:
            raise NotMcapError(f"{path}: empty file (0 bytes), nothing was written to it") from None
        if isinstance(exc, InvalidMagic) or not MCAP0_MAGIC.startswith(start):
            raise NotMcapError(f"{path}: not an MCAP file (it does not start with the MCAP magic)") from None
        raise NotMcapError(f"{path}: cut inside its MCAP header ({size} bytes), "
                           "nothing to recover") from None
    if not isinstance(first, Header):
        raise NotMcapError(f"{path}: not an MCAP file: its first record is "
                           f"{type(first).__name__}, not a Header")
    return first


def copy_readable(src: Path, dst: Path, profile: str | None = None) -> CopyResult:
    """Copy every complete record of ``src`` into a new complete MCAP file ``dst``.

    Raises NotMcapError when ``src`` has no complete MCAP header, or a header of another profile
    than ``profile`` (when given); ``dst`` is then not created.
    """
    size = src.stat().st_size
    with src.open("rb") as f:
        # The limit keeps a cut record's length field from asking for more than the file holds.
        records = StreamReader(f, emit_chunks=True, record_size_limit=max(size, 1)).records
        header = _header(records, src)
        if profile is not None and header.profile != profile:
            raise NotMcapError(f"{src}: an MCAP file of profile {header.profile!r}, not {profile!r}")
        result = CopyResult(src, header.profile, size, kept_bytes=f.tell(), complete=False)
        with dst.open("wb") as out:
            copier = _Copier(out, header, result)
            footer = False
            try:
                for record in records:
                    footer = footer or isinstance(record, Footer)
                    copier.add(record)
                    result.kept_bytes = f.tell()
                result.complete = footer
            except (EndOfFile, struct.error, RecordLengthLimitExceeded):  # longer than what is left
                result.stop_reason = (f"the file ends inside the record at byte {result.kept_bytes}"
                                      if result.kept_bytes < size else "the file has no summary or footer")
            except READ_ERRORS as exc:
                result.stop_reason = f"the record at byte {result.kept_bytes} is damaged: {exc}"
            copier.finish()
    return result
