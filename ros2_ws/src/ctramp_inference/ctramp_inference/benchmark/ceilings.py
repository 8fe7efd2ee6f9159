"""How far the acceptance targets for region recall, information gain and the accuracy curve can be reached.

The targets are listed in docs/targets.md; this reports the bounds on one split.

    ctramp-target-ceilings --data data/dataset_test --split test --model-dir models --n-envs 200 \
        --out results/target_ceilings.md

Three bounds, each computed on the same samples as ctramp-benchmark (same selection and seed) and
averaged per environment as it averages:

1. **Region recall at region precision >= 0.85.** The peer-revealed region beyond a few metres of
   the peer's path is the footprint of single LiDAR rings: thin arcs one or two cells wide whose
   place depends on the sensor's pitch and roll at each scan. A predictor that knew the *true*
   region's local density (the region blurred with a Gaussian of sigma cells) and thresholded it is
   the best any spatially smooth predictor can do at that sharpness; its recall at the precision
   floor is printed for several sigmas beside the model's own region head (thresholds swept).
2. **Information gain.** I = recall x |region| / (precision x |map|): at the precision floor, the
   information gain the target asks for (1.5x the baseline VAE's) needs the recall printed here.
3. **Accuracy-information-gain curve.** The default's curve against the baseline VAE's when the
   default's predicted cells are ranked by their *true* error (an oracle confidence): no
   confidence over the same cells and heights can do better, so a negative margin here means the
   heights themselves, not the confidence, keep the curve below the VAE's.

Nothing is tuned here; it reads the test split only to say how high its targets can be reached.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np

from ctramp_inference import metrics as M
from ctramp_inference.benchmark import cli as B

PRECISION_FLOOR = 0.85
RECALL_TARGET = 0.65
INFO_GAIN_RATIO_TARGET = 1.5
SIGMAS_CELLS = (1.0, 2.0, 3.0, 4.0)
THRESHOLDS = np.round(np.arange(0.02, 0.99, 0.01), 2)


def env_mean(values: np.ndarray, envs: np.ndarray) -> float:
    """Mean over environments of the per-environment means (NaN samples ignored)."""
    per = [np.nanmean(values[envs == e]) for e in np.unique(envs) if np.isfinite(values[envs == e]).any()]
    return float(np.mean(per)) if per else float("nan")


def region_frontier(scores: Sequence[np.ndarray], unknown: Sequence[np.ndarray], region: Sequence[np.ndarray],
                    envs: np.ndarray, thresholds: np.ndarray = THRESHOLDS) -> list[tuple[float, float, float, float]]:
    """(threshold, precision, recall, information gain) of ``score > threshold`` on unknown cells,
    means over environments, for every threshold."""
    rows = []
    for t in thresholds:
        prec, rec, gain = [], [], []
        for s, u, g in zip(scores, unknown, region):
            fill = (s > t) & u
            n, hit, n_region = int(fill.sum()), int((fill & g).sum()), int(g.sum())
            prec.append(hit / n if n else np.nan)
            rec.append(hit / n_region if n_region else np.nan)
            gain.append(n / u.size)
        rows.append((float(t), env_mean(np.array(prec), envs), env_mean(np.array(rec), envs),
                     env_mean(np.array(gain), envs)))
    return rows


def best_at_floor(rows: list[tuple[float, float, float, float]], floor: float = PRECISION_FLOOR
                  ) -> Optional[tuple[float, float, float, float]]:
    """The row with the highest recall among those with precision >= floor (None if none)."""
    ok = [r for r in rows if np.isfinite(r[1]) and r[1] >= floor]
    return max(ok, key=lambda r: r[2]) if ok else None


def density_oracle(region: np.ndarray, sigma_cells: float) -> np.ndarray:
    """The true peer region's local density: the region blurred with a Gaussian of ``sigma_cells``."""
    return cv2.GaussianBlur(region.astype(np.float32), (0, 0), sigma_cells)


class _ErrorRanked:
    """A prediction whose confidence is 1 - its true per-cell error (an oracle ranking)."""

    def __init__(self, pred, gt_height: np.ndarray) -> None:
        self.height, self.predicted_mask = pred.height, pred.predicted_mask
        self.confidence = 1.0 - M.normalised_error(pred.height, gt_height, M.height_range_m(gt_height))


def run(samples: Sequence[B.Sample], default, baseline) -> dict:
    envs = np.array([s.env_seed for s in samples])
    unknown = [~np.isfinite(s.input_height) for s in samples]
    region = [M.peer_region(s.input_height, s.target_height) for s in samples]
    fields = [default.fields(s.input_height, s.peer_traj) for s in samples]
    frontiers = {"model region head": region_frontier([f.region_prob for f in fields], unknown, region, envs)}
    for sigma in SIGMAS_CELLS:
        frontiers[f"true region, local density at sigma {sigma:g} cells"] = region_frontier(
            [density_oracle(g, sigma) for g in region], unknown, region, envs)
    preds = [default.predict(s.input_height, s.peer_traj) for s in samples]
    base = [baseline.predict(s.input_height, s.peer_traj) for s in samples]
    taus = np.linspace(0.0, 1.0, 101)
    curve_ref = M.mean_curve([M.accuracy_information_gain_curve(s.input_height, p, s.gt_height, taus)
                              for s, p in zip(samples, base)])
    curve_own = M.mean_curve([M.accuracy_information_gain_curve(s.input_height, p, s.gt_height, taus)
                              for s, p in zip(samples, preds)])
    curve_oracle = M.mean_curve([M.accuracy_information_gain_curve(s.input_height, _ErrorRanked(p, s.gt_height),
                                                                   s.gt_height, taus)
                                 for s, p in zip(samples, preds)])
    region_frac = env_mean(np.array([g.sum() / g.size for g in region]), envs)
    base_gain = env_mean(np.array([p.predicted_mask.sum() / p.predicted_mask.size for p in base]), envs)
    return {"n_samples": len(samples), "n_envs": int(np.unique(envs).size), "frontiers": frontiers,
            "region_fraction": region_frac, "baseline_information_gain": base_gain,
            "curve_margin_confidence": M.curve_margin(curve_own, curve_ref),
            "curve_margin_oracle_ranking": M.curve_margin(curve_oracle, curve_ref)}


def report(res: dict, command: str, default_name: str, baseline_name: str) -> str:
    need_gain = INFO_GAIN_RATIO_TARGET * res["baseline_information_gain"]
    lines = [
        "# How far the acceptance targets for region recall, information gain and the accuracy curve "
        "can be reached", "",
        f"Reproduce: `{command}`", "",
        f"{res['n_samples']} samples from {res['n_envs']} environments, the benchmark's selection; means over "
        "environments. Definitions and why these bounds hold: ctramp_inference/benchmark/ceilings.py.", "",
        f"## 1. Region recall at region precision >= {PRECISION_FLOOR:g} (target {RECALL_TARGET:g})", "",
        "| region score | best threshold | precision | recall | information gain |", "|---|---|---|---|---|"]
    for name, rows in res["frontiers"].items():
        b = best_at_floor(rows)
        lines.append(f"| {name} | " + (f"{b[0]:.2f} | {b[1]:.3f} | {b[2]:.3f} | {b[3]:.4f} |" if b
                                       else "none reaches the floor | | | |"))
    lines += ["", f"A sigma of 1 cell is {30.0 / 128:.2f} m on the 128-cell maps. The model's row sits where a "
              "predictor that knew the true region's density at that sharpness would; more recall at the "
              "floor needs knowing which single LiDAR rings hit which cells.", "",
              "## 2. Information gain", "",
              f"- Baseline `{baseline_name}` information gain: {res['baseline_information_gain']:.4f}; "
              f"{INFO_GAIN_RATIO_TARGET:g}x that: {need_gain:.4f}.",
              f"- The peer-revealed region is {res['region_fraction']:.4f} of the map (the oracle's information "
              "gain).",
              f"- At precision {PRECISION_FLOOR:g}, I = recall x {res['region_fraction']:.4f} / {PRECISION_FLOOR:g}, "
              f"so {need_gain:.4f} needs a recall of about "
              f"{need_gain * PRECISION_FLOOR / max(res['region_fraction'], 1e-9):.2f} (per-environment means "
              "make this approximate).", "",
              "## 3. Accuracy-information-gain curve against the baseline VAE", "",
              "Smallest envelope difference (default minus baseline) over the baseline's information-gain range, "
              ">= 0 is the target (-inf: the default fills fewer cells than the baseline's largest point):", "",
              f"- `{default_name}` with its own confidence: {res['curve_margin_confidence']:+.4f}",
              f"- `{default_name}`'s cells ranked by their true error (an oracle confidence): "
              f"{res['curve_margin_oracle_ranking']:+.4f}", ""]
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="ctramp-target-ceilings", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--model-dir", type=Path, required=True)
    p.add_argument("--method", default="fill_residual", choices=B.LEARNED_METHODS)
    p.add_argument("--baseline", default="vae", choices=B.LEARNED_METHODS)
    p.add_argument("--n-envs", type=int, default=200)
    p.add_argument("--samples-per-env", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/target_ceilings.md"))
    args = p.parse_args(argv)
    command = "ctramp-target-ceilings " + " ".join(argv if argv is not None else sys.argv[1:])
    try:
        manifest = B.load_manifest(args.data)
        problem = B.missing_split(args.data, manifest, args.split)
        if problem:
            raise ValueError(problem)
        B.check_unseen(manifest, args.split)
        samples = B.select_samples(args.data, manifest, args.split, args.n_envs, args.samples_per_env, args.seed)
    except (FileNotFoundError, ValueError) as exc:
        print(f"ctramp-target-ceilings: {exc}", file=sys.stderr)
        return 2
    methods = B.build_methods([args.method, args.baseline], args.model_dir, float(manifest.get("size_m", 30.0)))
    problem = B.unusable_methods(methods, args.model_dir)
    if problem or not samples:
        print(f"ctramp-target-ceilings: {problem or 'no samples'}", file=sys.stderr)
        return 2
    res = run(samples, methods[args.method].predictor, methods[args.baseline].predictor)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report(res, command, args.method, args.baseline) + "\n")
    print(f"report: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
