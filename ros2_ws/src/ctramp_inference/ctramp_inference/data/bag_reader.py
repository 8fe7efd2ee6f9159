"""Read one environment bag (docs/dataset_format.md) into numpy, with rosbags only.

The bag's embedded message definitions are used (AnyReader), so no ctramp_msgs build and no
typestore of ours is needed. Anything unreadable - truncated MCAP, missing topics, arrays of
the wrong length - is a BagError naming the bag.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ctramp_common.constants import OBSTACLE_MIN_HEIGHT_M

GT_TOPIC = "/world/ground_truth"
OBSTACLE_TOPIC = "/world/obstacles"
_MAP_RE = re.compile(r"^/(robot\d+)/elevation_map$")
_TRAJ_RE = re.compile(r"^/(robot\d+)/trajectory$")


class BagError(Exception):
    """An environment bag that cannot be used; str() names the bag and the reason."""


@dataclass
class RobotRecord:
    map_stamps_ns: list[int] = field(default_factory=list)
    maps: list[np.ndarray] = field(default_factory=list)          # (H, W) float32, NaN unknown
    traj_stamps_ns: list[int] = field(default_factory=list)
    trajs: list[np.ndarray] = field(default_factory=list)         # (n, 2) float32 xy

    def snapshot_pairs(self, tolerance_ns: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(stamp ns, map, trajectory) for every map snapshot with a trajectory within tolerance."""
        out = []
        if not self.trajs:
            return out
        tstamps = np.asarray(self.traj_stamps_ns, np.int64)
        for stamp, hmap in zip(self.map_stamps_ns, self.maps):
            k = int(np.argmin(np.abs(tstamps - stamp)))
            if abs(int(tstamps[k]) - stamp) <= tolerance_ns:
                out.append((stamp, hmap, self.trajs[k]))
        return out


@dataclass
class EnvRecord:
    name: str
    seed: int
    gt_height: np.ndarray          # (H, W) float32
    gt_obstacle: np.ndarray        # (H, W) bool
    resolution_m: float
    size_m: float
    robots: dict[str, RobotRecord]
    generator_version: str = ""


def seed_from_name(path: Path) -> int | None:
    m = re.fullmatch(r"env_(\d+)", path.name)
    return int(m.group(1)) if m else None


def _grid(msg, name: str) -> np.ndarray:
    data = np.asarray(msg.data, dtype=np.float32)
    if data.size != int(msg.width) * int(msg.height) or data.size == 0:
        raise BagError(f"{name}: HeightMap with {data.size} values for {msg.width} x {msg.height} cells")
    return data.reshape(int(msg.height), int(msg.width))


def ground_truth_obstacles(heights: np.ndarray, resolution_m: float, window_m: float = 8.0) -> np.ndarray:
    """Fallback when a bag has no /world/obstacles: height above the grey-opened ground > 0.6 m."""
    k = max(3, int(round(window_m / resolution_m)) | 1)
    kernel = np.ones((k, k), np.uint8)
    h = np.ascontiguousarray(heights, np.float32)
    ground = np.minimum(cv2.dilate(cv2.erode(h, kernel, borderType=cv2.BORDER_REPLICATE), kernel,
                                   borderType=cv2.BORDER_REPLICATE), h)
    return (h - ground) > OBSTACLE_MIN_HEIGHT_M


def read_env_bag(path: Path | str) -> EnvRecord:
    """Decode one env_<seed>/ bag. Raises BagError (with the bag's name) on any problem."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    name = path.name
    seed = seed_from_name(path)
    done_file = path / "DONE"
    version = ""
    if done_file.is_file():
        try:
            done = json.loads(done_file.read_text())
            seed = int(done.get("seed", seed))
            version = str(done.get("generator_version", ""))
        except (ValueError, OSError) as exc:
            raise BagError(f"{name}: unreadable DONE file ({exc})") from None
    if seed is None:
        raise BagError(f"{name}: cannot tell the seed (directory is not env_<seed>)")
    gt, obstacle, res = None, None, None
    robots: dict[str, RobotRecord] = {}
    try:
        with AnyReader([path]) as reader:
            wanted = [c for c in reader.connections
                      if c.topic in (GT_TOPIC, OBSTACLE_TOPIC) or _MAP_RE.match(c.topic) or _TRAJ_RE.match(c.topic)]
            for conn, t_ns, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                topic = conn.topic
                if topic == GT_TOPIC:
                    gt, res = _grid(msg, name), float(msg.resolution)
                elif topic == OBSTACLE_TOPIC:
                    obstacle = (np.asarray(msg.data, np.int8).reshape(int(msg.info.height), int(msg.info.width))
                                >= 50)
                elif m := _MAP_RE.match(topic):
                    rec = robots.setdefault(m.group(1), RobotRecord())
                    rec.map_stamps_ns.append(int(t_ns))
                    rec.maps.append(_grid(msg, name))
                elif m := _TRAJ_RE.match(topic):
                    rec = robots.setdefault(m.group(1), RobotRecord())
                    x = np.asarray(msg.x, np.float32)
                    y = np.asarray(msg.y, np.float32)
                    if x.shape != y.shape:
                        raise BagError(f"{name}: trajectory with {x.size} x and {y.size} y values")
                    rec.traj_stamps_ns.append(int(t_ns))
                    rec.trajs.append(np.stack([x, y], axis=1))
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several types for truncated / corrupt storage
        raise BagError(f"{name}: unreadable bag ({type(exc).__name__}: {exc})") from None
    if gt is None:
        raise BagError(f"{name}: no {GT_TOPIC} message")
    if obstacle is None or obstacle.shape != gt.shape:
        obstacle = ground_truth_obstacles(gt, res)
    robots = {k: v for k, v in sorted(robots.items(), key=lambda kv: int(kv[0][5:])) if v.maps}
    for rid, rec in robots.items():
        if any(m.shape != gt.shape for m in rec.maps):
            raise BagError(f"{name}: {rid} elevation map shape differs from the ground truth {gt.shape}")
    return EnvRecord(name=name, seed=int(seed), gt_height=gt, gt_obstacle=obstacle, resolution_m=res,
                     size_m=res * gt.shape[1], robots=robots, generator_version=version)
