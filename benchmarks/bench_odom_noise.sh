#!/bin/bash
# Prediction quality under each odometry noise preset (results/odom_noise.md): for every preset,
# generate the test environments with that pose noise, build the dataset, run ctramp-benchmark
# with the shipped models, then print one table (the main table's metrics, mean [95% CI] over
# environments).
#   benchmarks/bench_odom_noise.sh [SEEDS] [OUT]
#   SEEDS: test seeds, default 1000000:1000200 (the 200 unseen test environments); OUT: runs/odom_noise
# Each preset's 200 environments take about 16 minutes to generate on a quiet 2-core machine
# (2 workers, 60 s sim). Generation resumes: bags already in OUT/PRESET/bags are kept, so the
# `none` preset can reuse the README's test bags (`ln -s ../../../data/bags_test OUT/none/bags`).
#   PRESETS="none jackal-wheel bad" (default), METHODS="fill_residual vae vae_cl vae_traj_raster"
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${1:-1000000:1000200}
OUT=${2:-runs/odom_noise}
PRESETS=${PRESETS:-none jackal-wheel bad}
METHODS=${METHODS:-fill_residual vae vae_cl vae_traj_raster}
for preset in $PRESETS; do
  d=$OUT/$preset
  echo "== $preset: $(date -u +%FT%TZ)"
  .venv/bin/ctramp-generate-dataset --out "$d/bags" --seeds "$SEEDS" --sim-seconds 60 --workers 2 \
    --odom-noise "$preset" --no-progress
  .venv/bin/ctramp-build-dataset --bags "$d/bags" --out "$d/dataset" --cells 128 --overwrite --no-progress
  .venv/bin/ctramp-benchmark --data "$d/dataset" --split test --model-dir models \
    --methods $METHODS --out "$d/benchmark" || [ $? -ne 2 ]   # 2 = config error; a failed target check is not
done
echo "== done: $(date -u +%FT%TZ)"
.venv/bin/python - "$OUT" $PRESETS <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
keys = [("information_gain", "info gain I"), ("accuracy", "accuracy A"), ("region_precision", "region prec."),
        ("obstacle_iou", "obstacle IoU"), ("terrain_mae_m", "terrain MAE [m]")]
print("| preset | method | n envs | " + " | ".join(k[1] for k in keys) + " |")
print("|---|---|---|" + "---|" * len(keys))
for preset in sys.argv[2:]:
    m = json.loads((out / preset / "benchmark" / "metrics.json").read_text())
    for method, s in m["summary"].items():
        cells = [f"{s[k]['mean']:.3f} [{s[k]['lo']:.3f}, {s[k]['hi']:.3f}]" for k, _ in keys]
        print(f"| {preset} | {method} | {m['n_envs']} | " + " | ".join(cells) + " |")
PY
