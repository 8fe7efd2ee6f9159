#!/usr/bin/env bash
# The exact pipeline behind the weights shipped in models/ (see models/README.md).
# About 2 h on this 2-core machine: ~30 min training data, ~25 min test data, ~70 min training.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
B=.venv/bin
# 1. environments: training/validation seeds 0..106 (120 s each), unseen test seeds 1,000,000..1,000,199
$B/ctramp-generate-dataset --out data/bags --seeds 0:107 --workers 2 --sim-seconds 120
$B/ctramp-generate-dataset --out data/bags_test --seeds 1000000:1000200 --workers 2 --sim-seconds 60
# 2. shards: train/val with 4 rotations; test with one rotation (one sample per environment is used)
$B/ctramp-build-dataset --bags data/bags --out data/dataset --cells 128 --val-seeds ends-in-9
$B/ctramp-build-dataset --bags data/bags_test --out data/dataset_test --cells 128 --rotations 0
# 3. CTrAMP, then the three map-completion ensembles (cpu preset, time-budgeted)
$B/ctramp-train --config cpu --data data/dataset --out runs/cpu --stage all
rm -rf models/ctramp.json models/ctramp.safetensors models/vae models/vae_cl models/vae_traj_raster
cp -r runs/cpu/models/. models/
# 4. evaluation
$B/ctramp-eval-retrieval --model-dir models --data data/dataset_test --split test --pool-size 1000 \
    --out results/retrieval.json
$B/ctramp-benchmark --data data/dataset_test --split test --train-data data/dataset --model-dir models \
    --n-envs 200 --out results
