"""ctramp-bag-reindex: a stand-in for ``ros2 bag reindex``: rebuilds a rosbag2 MCAP bag's
metadata.yaml, and the .mcap's summary when its recorder was killed.

    ctramp-bag-reindex runs/run1                 # the recording and its splits run1_1, run1_2, ...
    ctramp-bag-reindex runs/run1_3               # one split (a bag directory)
    ctramp-bag-reindex runs/run1_3/run1_3.mcap   # the bag directory that holds this file

A recorder killed with SIGKILL leaves the split it was writing without metadata.yaml and its
.mcap without summary or footer. For each bag of the sequence that lacks metadata.yaml (every
bag with --force), each .mcap in it is read with the mcap stream reader up to the end of its
last complete record. A truncated file is rewritten whole (schemas, channels and the messages of
every complete chunk, with indexes and summary) and atomically replaces the original, which is
kept beside it as ``<name>.mcap.truncated`` (--no-backup drops it). Then metadata.yaml is written
as rosbags writes it (rosbag2 format version 9, offered QoS profiles from the MCAP channels).
Run it once the recorder has stopped (it takes no lock). No rclpy. Exits 0 when every bag is
readable; 2 when the path holds no .mcap file, or when a file is not MCAP or is cut inside its
header (the file is named; the other bags are still reindexed).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
from pathlib import Path

import yaml
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

from ctramp_tools.bag_sequence import ROSBAG2_VERSION, bag_sequence_paths
from ctramp_tools.mcap_recovery import CopyResult, NotMcapError, TopicRecord, copy_readable

BACKUP_SUFFIX = ".truncated"
NO_MESSAGES_START_NS = 2**63 - 1   # what rosbags writes as the start of a bag without messages
IDL_SEPARATOR = "=" * 80 + "\n"


def bag_directories(path: Path) -> list[Path]:
    """The bags a path names: a .mcap file's directory, or a bag and its ``_1``, ``_2`` splits."""
    if path.is_file():
        return [path.parent]
    return bag_sequence_paths(path)


def mcap_files(bag: Path) -> list[Path]:
    """The bag's .mcap files in split order (``x_2.mcap`` before ``x_10.mcap``)."""
    def key(p: Path) -> list[object]:
        return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name)]
    return sorted(bag.glob("*.mcap"), key=key)


def type_hash(topic: TopicRecord) -> str:
    """RIHS01 hash of the topic's type from the definition the file carries, computed as rosbags'
    AnyReader does when it checks a bag ('' when the definition cannot be parsed)."""
    try:
        text = topic.schema_data.decode()
        if topic.schema_encoding == "ros2msg":
            types = get_types_from_msg(text, topic.msgtype)
        elif topic.schema_encoding == "ros2idl":
            # one IDL, or several, each after a line of '=' and an "IDL: <name>" line
            blocks = text.split(IDL_SEPARATOR)[1:] if text.startswith(IDL_SEPARATOR) else [text]
            types = {}
            for block in blocks:
                idl = block.split("\n", 1)[1] if block.startswith("IDL: ") else block
                types.update(get_types_from_idl(idl))
        else:
            return ""
        store = get_typestore(Stores.EMPTY)
        store.register(types)
        return store.hash_rihs01(topic.msgtype)
    except (TypesysError, UnicodeDecodeError, KeyError, ValueError, IndexError):
        return ""


def offered_qos(topic: TopicRecord) -> list[dict]:
    """The channel's offered QoS profiles in rosbag2 v9 form (the channel holds v8 or v9 text)."""
    return dump_qos_v9(parse_qos(topic.metadata.get("offered_qos_profiles", "")))


def rosbag2_metadata(results: list[CopyResult]) -> dict:
    """metadata.yaml's content, with the keys and values rosbags' writer gives them."""
    topics: dict[tuple, dict] = {}
    for r in results:
        for t in r.topics:
            meta = {"name": t.topic, "type": t.msgtype, "serialization_format": t.message_encoding,
                    "offered_qos_profiles": offered_qos(t), "type_description_hash": type_hash(t)}
            key = (t.topic, t.msgtype, t.message_encoding, repr(meta["offered_qos_profiles"]))
            entry = topics.setdefault(key, {"topic_metadata": meta, "message_count": 0})
            entry["message_count"] += t.message_count

    def span(rs: list[CopyResult]) -> tuple[int, int]:
        starts = [r.start_ns for r in rs if r.start_ns is not None]
        ends = [r.end_ns for r in rs if r.end_ns is not None]
        return (min(starts), max(ends) - min(starts)) if starts else (NO_MESSAGES_START_NS, 0)

    start, duration = span(results)
    files = []
    for r in results:
        f_start, f_duration = span([r])
        files.append({"path": r.source.name, "starting_time": {"nanoseconds_since_epoch": f_start},
                      "duration": {"nanoseconds": f_duration}, "message_count": r.message_count})
    return {"rosbag2_bagfile_information": {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "relative_file_paths": [r.source.name for r in results],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(r.message_count for r in results),
        "topics_with_message_count": list(topics.values()),
        "compression_format": "",   # chunk compression lives inside the MCAP, as rosbags writes it
        "compression_mode": "",
        "files": files,
        "custom_data": None,
        "ros_distro": "rosbags",
    }}


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_atomically(original: Path, new: Path, backup: Path | None) -> None:
    """Move ``new`` over ``original``; the original's bytes stay at ``backup`` (a hard link where
    the file system has them, so no copy). At every moment ``original`` names a whole file."""
    _fsync(new)
    if backup is not None:
        backup.unlink(missing_ok=True)
        try:
            os.link(original, backup)
        except OSError:
            shutil.copy2(original, backup)
    os.replace(new, original)
    _fsync(original.parent)


def write_metadata(bag: Path, metadata: dict) -> None:
    tmp = bag / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump(metadata, default_flow_style=False), encoding="utf8")
    _fsync(tmp)
    os.replace(tmp, bag / "metadata.yaml")


def reindex_bag(bag: Path, keep_backup: bool = True) -> list[CopyResult]:
    """Make one bag directory readable: recover each truncated .mcap, then write metadata.yaml.

    Raises NotMcapError (naming the file) before writing metadata.yaml when a file is not MCAP.
    """
    results = []
    for path in mcap_files(bag):
        tmp = path.with_name(path.name + ".reindex-tmp")
        try:
            result = copy_readable(path, tmp, profile="ros2")   # rosbag2's MCAP profile
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        if result.complete:
            tmp.unlink()
        else:
            replace_atomically(path, tmp, path.with_name(path.name + BACKUP_SUFFIX) if keep_backup else None)
        results.append(result)
    write_metadata(bag, rosbag2_metadata(results))
    return results


def describe(bag: Path, results: list[CopyResult], keep_backup: bool) -> str:
    lines = []
    for r in results:
        topics = len({t.topic for t in r.topics})
        what = (f"{r.message_count} message{'s' * (r.message_count != 1)} on {topics} "
                f"topic{'s' * (topics != 1)} in {r.source.name}")
        if r.complete:
            lines.append(f"{bag}: {what} (complete)")
            continue
        lost = r.size_bytes - r.kept_bytes
        dropped = f", dropped its last {lost} of {r.size_bytes} bytes" if lost else ""
        kept = f"; the original is {r.source.name}{BACKUP_SUFFIX}" if keep_backup else ""
        lines.append(f"{bag}: recovered {what}{dropped} ({r.stop_reason}){kept}")
    return "\n".join(lines + [f"{bag}: wrote metadata.yaml"])


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-bag-reindex", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("path", type=Path, help="bag directory, recording base (with its _1, _2 splits) or .mcap file")
    p.add_argument("--force", action="store_true",
                   help="rebuild metadata.yaml of bags that have one, too")
    p.add_argument("--no-backup", action="store_true",
                   help=f"do not keep a truncated original as <name>.mcap{BACKUP_SUFFIX}")
    return p


def err(msg: str) -> None:
    print(f"ctramp-bag-reindex: error: {msg}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not args.path.exists():
        err(f"no such bag {args.path}")
        return 2
    bags = [b for b in bag_directories(args.path) if mcap_files(b)]
    if not bags:
        err(f"nothing to reindex: {args.path} holds no .mcap file (give a bag directory, "
            "a recording base with _1, _2 splits, or an .mcap file)")
        return 2
    status = 0
    for bag in bags:
        if (bag / "metadata.yaml").is_file() and not args.force:
            print(f"{bag}: has metadata.yaml, nothing to do (--force rebuilds it)")
            continue
        try:
            results = reindex_bag(bag, keep_backup=not args.no_backup)
        except NotMcapError as exc:
            err(f"{exc}; {bag} is left without metadata.yaml")
            status = 2
            continue
        print(describe(bag, results, not args.no_backup), flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
