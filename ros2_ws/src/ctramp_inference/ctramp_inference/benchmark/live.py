"""Metrics over time for the live experiment, from a recorded bag or from in-memory snapshots.

A bag (rosbag2, read with rosbags' AnyReader; ctramp_msgs registered from the .msg files) holds
``/world/ground_truth``, ``/robotN/elevation_map`` and ``/robotN/predicted_heightmap`` (all
ctramp_msgs/HeightMap). For every predicted map of robot N, the input is robot N's newest
elevation map at or before it (bag time); information gain and accuracy follow
ctramp_inference.metrics (predicted cells = finite in the prediction, unknown in the elevation map).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import cv2
import numpy as np

from ctramp_inference import metrics as M

GT_TOPIC = "/world/ground_truth"
_ROBOT_TOPIC = re.compile(r"^/(robot\d+)/(elevation_map|predicted_heightmap)$")
_PEER_TOPIC = re.compile(r"^/(robot\d+)/peer_trajectories$")


@dataclass
class Snapshot:
    t_s: float
    height: np.ndarray                       # (C, C) float32, NaN unknown
    confidence: Optional[np.ndarray] = None  # (C, C) or None


@dataclass
class LiveRecording:
    gt_height: np.ndarray
    resolution_m: float
    elevation: dict[str, list[Snapshot]] = field(default_factory=dict)
    predicted: dict[str, list[Snapshot]] = field(default_factory=dict)
    first_contact_s: dict[str, float] = field(default_factory=dict)  # first peer trajectory received


@dataclass
class LiveSeries:
    t_s: np.ndarray
    information_gain: np.ndarray
    accuracy: np.ndarray
    accuracy_predicted: np.ndarray
    coverage: np.ndarray                     # H_N / E_N of the robot's own map
    terrain_mae_m: np.ndarray
    first_contact_s: float = float("nan")


@dataclass
class _PredictedMap:
    """Duck-typed Prediction built from a published predicted heightmap."""

    height: np.ndarray
    confidence: Optional[np.ndarray]
    predicted_mask: Optional[np.ndarray] = None
    obstacle_prob: Optional[np.ndarray] = None


def typestore_with_ctramp_msgs() -> Any:
    """ROS2_JAZZY typestore with ctramp_msgs (ctramp_sim's helper when present, else the .msg files)."""
    try:
        from ctramp_common.bag_types import ctramp_typestore
        return ctramp_typestore()
    except ModuleNotFoundError:
        pass
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    msg_dir = Path(__file__).resolve().parents[3] / "ctramp_msgs" / "msg"
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for f in sorted(msg_dir.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"ctramp_msgs/msg/{f.stem}"))
    if not types:
        raise FileNotFoundError(f"no ctramp_msgs .msg files in {msg_dir}")
    store.register(types)
    return store


def heightmap_arrays(msg: Any) -> tuple[np.ndarray, Optional[np.ndarray], float]:
    """ctramp_msgs/HeightMap -> (height[j, i], confidence or None, resolution_m)."""
    shape = (int(msg.height), int(msg.width))
    h = np.asarray(msg.data, dtype=np.float32).reshape(shape)
    conf = np.asarray(msg.confidence, dtype=np.float32)
    return h, (conf.reshape(shape) if conf.size == h.size else None), float(msg.resolution)


def read_live_bag(path: Path) -> LiveRecording:
    from rosbags.highlevel import AnyReader
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    store = typestore_with_ctramp_msgs()
    gt, res = None, None
    elevation: dict[str, list[Snapshot]] = {}
    predicted: dict[str, list[Snapshot]] = {}
    contact: dict[str, float] = {}
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections
                 if c.topic == GT_TOPIC or _ROBOT_TOPIC.match(c.topic) or _PEER_TOPIC.match(c.topic)]
        t0 = None
        for conn, t_ns, raw in reader.messages(connections=conns):
            t0 = t_ns if t0 is None else t0
            peer = _PEER_TOPIC.match(conn.topic)
            if peer:
                contact.setdefault(peer.group(1), (t_ns - t0) * 1e-9)
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            h, conf, r = heightmap_arrays(msg)
            if conn.topic == GT_TOPIC:
                gt, res = h, r
                continue
            robot, kind = _ROBOT_TOPIC.match(conn.topic).groups()
            target = elevation if kind == "elevation_map" else predicted
            target.setdefault(robot, []).append(Snapshot((t_ns - t0) * 1e-9, h, conf))
    if gt is None:
        raise ValueError(f"no {GT_TOPIC} message in {path}")
    return LiveRecording(gt, res, elevation, predicted, contact)


def _to_shape(a: np.ndarray, shape: tuple[int, int], nearest: bool) -> np.ndarray:
    if a.shape == shape:
        return a
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
    return cv2.resize(a.astype(np.float32), (shape[1], shape[0]), interpolation=interp)


def live_metrics(rec: LiveRecording) -> dict[str, LiveSeries]:
    """Per robot, at every elevation-map snapshot: the robot's working map (thesis step 5: its
    own observations, plus the newest prediction in the cells it has not observed) against the
    ground truth. Before the first prediction the working map is the robot's own map (IG = 0),
    so the series shows the robot before and after it meets its peer."""
    out: dict[str, LiveSeries] = {}
    for robot in sorted(set(rec.elevation) | set(rec.predicted)):
        elev = sorted(rec.elevation.get(robot, []), key=lambda s: s.t_s)
        preds = sorted(rec.predicted.get(robot, []), key=lambda s: s.t_s)
        ptimes = np.array([p.t_s for p in preds])
        rows = []
        for e in elev:
            k = int(np.searchsorted(ptimes, e.t_s, side="right")) - 1
            shape = preds[k].height.shape if k >= 0 else e.height.shape
            inp = _to_shape(e.height, shape, nearest=True)
            if k >= 0:
                known = ~np.isnan(inp)
                pred = _PredictedMap(np.where(known, inp, preds[k].height).astype(np.float32),
                                     None if preds[k].confidence is None else
                                     np.where(known, 1.0, preds[k].confidence).astype(np.float32))
            else:
                pred = _PredictedMap(inp, None)
            gt = _to_shape(rec.gt_height, shape, nearest=False)
            res = rec.resolution_m * rec.gt_height.shape[1] / shape[1]
            m = M.compute_metrics(inp, pred, gt, resolution_m=res)
            rows.append((e.t_s, m.information_gain, m.accuracy, m.accuracy_predicted,
                         m.n_observed / m.n_total, m.terrain_mae_m))
        a = np.array(rows, dtype=np.float64).reshape(-1, 6)
        out[robot] = LiveSeries(*(a[:, c] for c in range(6)),
                                first_contact_s=rec.first_contact_s.get(robot, float("nan")))
    return out


def plot_live(path: Path, series: dict[str, LiveSeries]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for robot, s in series.items():
        axes[0].plot(s.t_s, s.information_gain, label=f"{robot} info gain")
        axes[0].plot(s.t_s, s.coverage, "--", label=f"{robot} own coverage")
        axes[1].plot(s.t_s, s.accuracy, label=f"{robot} A")
        axes[1].plot(s.t_s, s.accuracy_predicted, ":", label=f"{robot} A (pred. cells)")
        if np.isfinite(s.first_contact_s):
            for ax in axes:
                ax.axvline(s.first_contact_s, color="grey", lw=0.8, ls="-.")
    axes[0].set_ylabel("fraction of cells")
    axes[1].set_ylabel("accuracy")
    axes[1].set_xlabel("bag time [s] (dash-dot: first peer trajectory received)")
    for ax in axes:
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def live_markdown(series: dict[str, LiveSeries], png_name: str, bag: str, command: str) -> str:
    lines = ["## Live experiment", "", f"Bag `{bag}`; reproduce: `{command}`", "",
             "Each row of the series is the robot's working map at an elevation-map snapshot: its own "
             "observations plus the newest prediction in unobserved cells (thesis step 5).", "",
             "| robot | first contact [s] | A before contact | snapshots after | final info gain | final A | "
             "mean A (pred. cells) | final own coverage | mean terrain MAE [m] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for robot, s in series.items():
        if len(s.t_s) == 0:
            lines.append(f"| {robot} | n/a | n/a | 0 | n/a | n/a | n/a | n/a | n/a |")
            continue
        before = s.t_s < s.first_contact_s if np.isfinite(s.first_contact_s) else np.ones(len(s.t_s), bool)
        a_before = f"{s.accuracy[before][-1]:.3f}" if before.any() else "n/a"
        contact = f"{s.first_contact_s:.1f}" if np.isfinite(s.first_contact_s) else "never"
        with np.errstate(all="ignore"):
            mean_ap = np.nanmean(s.accuracy_predicted) if np.isfinite(s.accuracy_predicted).any() else np.nan
            mean_mae = np.nanmean(s.terrain_mae_m) if np.isfinite(s.terrain_mae_m).any() else np.nan
        lines.append(f"| {robot} | {contact} | {a_before} | {int((~before).sum())} | "
                     f"{s.information_gain[-1]:.3f} | {s.accuracy[-1]:.3f} | "
                     f"{mean_ap:.3f} | {s.coverage[-1]:.3f} | {mean_mae:.3f} |")
    lines += ["", f"![live metrics]({png_name})", ""]
    return "\n".join(lines)


def write_live_section(out: Path, series: dict[str, LiveSeries], bag: str, command: str,
                       png_name: str = "live_metrics.png") -> Path:
    """Write live_metrics.png + live.json and put the live section into benchmark.md."""
    import json
    from ctramp_inference.benchmark.report import _jsonable, upsert_live_section
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plot_live(out / png_name, series)
    (out / "live.json").write_text(json.dumps(_jsonable(
        {r: {k: getattr(s, k) for k in s.__dataclass_fields__} for r, s in series.items()}), indent=1))
    return upsert_live_section(out, live_markdown(series, png_name, bag, command))


def series_from_snapshots(gt_height: np.ndarray, resolution_m: float,
                          elevation: dict[str, Sequence[Snapshot]],
                          predicted: dict[str, Sequence[Snapshot]]) -> dict[str, LiveSeries]:
    """Same as ``live_metrics`` for snapshots held in memory (e.g. collected by a test node)."""
    return live_metrics(LiveRecording(gt_height, resolution_m,
                                      {k: list(v) for k, v in elevation.items()},
                                      {k: list(v) for k, v in predicted.items()}))
