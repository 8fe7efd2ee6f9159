#!/bin/bash
# Prediction quality under each odometry noise preset (issue 17): for every preset, generate the
# test environments with that pose noise, build the dataset, run ctramp-benchmark with the shipped
# models, then print one table (the main table's metrics, mean [95% CI] over environments).
#   benchmarks/bench_odom_noise.sh [SEEDS] [OUT]
#   SEEDS: test seeds, default 1000000:1000200 (the 200 unseen test environments); OUT: runs/odom_noise
# Each preset's 200 environments take about 3 hours here (2 workers, 60 s sim); the 12-environment
# run in results/odom_noise.md used SEEDS=1000000:1000012.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${1:-1000000:1000200}
OUT=${2:-runs/odom_noise}
for preset in none jackal-wheel bad; do
  d=$OUT/$preset
  .venv/bin/ctramp-generate-dataset --out "$d/bags" --seeds "$SEEDS" --sim-seconds 60 --workers 2 \
    --odom-noise "$preset" --no-progress
  .venv/bin/ctramp-build-dataset --bags "$d/bags" --out "$d/dataset" --cells 128 --overwrite --no-progress
  .venv/bin/ctramp-benchmark --data "$d/dataset" --split test --model-dir models \
    --methods vae vae_cl vae_traj_raster --out "$d/benchmark" || [ $? -ne 2 ]   # 2 = config error; a failed target check is not
done
.venv/bin/python - "$OUT" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
keys = [("information_gain", "info gain I"), ("accuracy", "accuracy A"), ("region_precision", "region prec."),
        ("obstacle_iou", "obstacle IoU"), ("terrain_mae_m", "terrain MAE [m]")]
print("| preset | method | n envs | " + " | ".join(k[1] for k in keys) + " |")
print("|---|---|---|" + "---|" * len(keys))
for preset in ("none", "jackal-wheel", "bad"):
    m = json.loads((out / preset / "benchmark" / "metrics.json").read_text())
    for method, s in m["summary"].items():
        cells = [f"{s[k]['mean']:.3f} [{s[k]['lo']:.3f}, {s[k]['hi']:.3f}]" for k, _ in keys]
        print(f"| {preset} | {method} | {m['n_envs']} | " + " | ".join(cells) + " |")
PY
