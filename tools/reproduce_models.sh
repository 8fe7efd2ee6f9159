#!/usr/bin/env bash
# The exact pipeline behind every weight file shipped in models/ (see models/README.md), in order.
# On this 2-core CPU: ~40 min training environments, ~6 min test environments, ~15 min shards,
# ~55 min fill_residual, ~95 min CTrAMP + the three thesis-variant ensembles, ~80 min the 2D baseline (17 data, 58 training).
# Every step is seeded; CPU kernels make the result deterministic for a given machine and thread count,
# except that the time-budgeted stages (the three thesis VAEs) stop after 14 min: their step count
# depends on how fast the machine is and on what else runs (models/README.md gives the counts).
# The environments themselves are the same bytes on every run only since generator version 2
# (2026-12-18); the shipped weights were trained on version-1 bags, which could differ between two
# runs of one seed, so this script now gives close but not identical weights (models/README.md,
# "Reproducibility of the data").
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
B=.venv/bin
W=ros2_ws/src/ctramp_sim/config/worlds   # world and sensor randomisation specs (docs/ood.md)

# 1. environments: seeds 0..339 (120 s each) for training/validation, unseen test seeds 1,000,000..1,000,199
$B/ctramp-generate-dataset --out data/bags --seeds 0:340 --workers 2 --sim-seconds 120
$B/ctramp-generate-dataset --out data/bags_test --seeds 1000000:1000200 --workers 2 --sim-seconds 60
#    held-out 60 s environments (like the test ones) for calibrating decision thresholds; neither train nor test
$B/ctramp-generate-dataset --out data/bags_val60 --seeds 2000000:2000040 --workers 2 --sim-seconds 60

# 2. shards: train/val with 4 rotations (val = seeds ending in 9); test with one rotation
$B/ctramp-build-dataset --bags data/bags --out data/dataset --cells 128 --val-seeds ends-in-9
$B/ctramp-build-dataset --bags data/bags_test --out data/dataset_test --cells 128 --rotations 0
$B/ctramp-build-dataset --bags data/bags_val60 --out data/dataset_val60 --cells 128 --rotations 0 \
    --val-seeds 2000000:2000040 --test-seeds 1000000:1000200

# 3. fill_residual, the default model: 300+ environments, cosine schedule, early stopping on val
$B/ctramp-train --config cpu --data data/dataset --out runs/fill_residual --stage fill_residual
rm -rf models/fill_residual && cp -r runs/fill_residual/models/fill_residual models/
$B/ctramp-calibrate --model-dir models --method fill_residual --data data/dataset_val60 --split val \
    --out results/training/fill_residual_calibration.json

#    held-out worlds and sensors (docs/ood.md): the val sets are where designs are chosen, the test
#    sets only report (step 6); 30 environments of 60 s each, about 4 min a set
i=0
for name in val_ridged val_clusters val_lidar64 test_terraces test_rocks test_lidar128_high; do
  s=$((1100000 + 1000 * i)); i=$((i + 1))
  $B/ctramp-generate-dataset --out data/ood/$name/bags --seeds $s:$((s + 30)) --workers 2 --sim-seconds 60 \
      --world-config $W/$name.yaml
  $B/ctramp-build-dataset --bags data/ood/$name/bags --out data/ood/$name/dataset --cells 128 --rotations 0 \
      --test-seeds $s:$((s + 30))
done
#    tried, not shipped (models/README.md, "Tried on 2026-12-20"): fill_residual on today's world and
#    randomised worlds and sensors (train_mix.yaml), 100 + 60 environments
#    $B/ctramp-generate-dataset --out data/bags_mix --seeds 3000000:3000060 --workers 2 --sim-seconds 120 \
#        --world-config $W/train_mix.yaml
#    $B/ctramp-build-dataset --bags $(printf 'data/bags/env_%06d ' $(seq 0 99)) data/bags_mix --out data/dataset_mix \
#        --cells 128 --val-seeds ends-in-9 --test-seeds 1000000:1000200 --allow-mixed-versions
#    $B/ctramp-train --config cpu_mix --data data/dataset_mix --out runs/fill_residual_mix --stage fill_residual

# 4. the thesis's models on the same 306 environments: CTrAMP (cosine schedule, early stopping on
#    val), then the baseline VAE, VAE+CL (frozen CTrAMP embedding) and the raster reference
#    (time-budgeted, 14 min each; config/cpu.yaml)
$B/ctramp-train --config cpu --data data/dataset --out runs/ctramp306 --stage ctramp
$B/ctramp-train --config cpu --data data/dataset --out runs/ctramp306 --stage vae_cl
$B/ctramp-train --config cpu --data data/dataset --out runs/ctramp306 --stage vae_traj_raster
$B/ctramp-train --config cpu --data data/dataset --out runs/ctramp306 --stage vae
rm -rf models/ctramp.json models/ctramp.safetensors models/vae models/vae_cl models/vae_traj_raster
cp runs/ctramp306/models/ctramp.json runs/ctramp306/models/ctramp.safetensors models/
cp -r runs/ctramp306/models/vae runs/ctramp306/models/vae_cl runs/ctramp306/models/vae_traj_raster models/

# 5. the 2D floor-plan baseline (ctramp_floorplan, models/baseline_2d/README.md)
#    one 58-min run with obstacle-weighted BCE (config/cpu.yaml: obstacle_pos_weight 3.0)
$B/ctramp-generate-2d --config cpu --out data/floorplan2d
$B/ctramp-train-2d --config cpu --data data/floorplan2d --out runs/baseline_2d --max-minutes 58
rm -rf models/baseline_2d && mkdir -p models/baseline_2d && cp runs/baseline_2d/model/baseline_2d.* models/baseline_2d/
$B/ctramp-benchmark-2d --data data/floorplan2d --model models/baseline_2d --out results/baseline_2d

# 6. the regression fixture, then evaluation (results/ is rewritten only with --out results)
$B/python tools/make_regression_set.py --data data/dataset_test --n-envs 40
$B/python tools/make_regression_set.py --data data/ood/test_terraces/dataset --name test_terraces   # a held-out family
$B/ctramp-eval-retrieval --model-dir models --data data/dataset_test --split test --pool-size 1000 \
    --out results/retrieval.json
$B/ctramp-benchmark --data data/dataset_test --split test --train-data data/dataset --model-dir models \
    --n-envs 200 --out results
$B/ctramp-target-ceilings --data data/dataset_test --split test --model-dir models --n-envs 200 \
    --out results/target_ceilings.md
#    the held-out suite: the shipped default on every val and test set, and today's world (docs/ood.md)
$B/ctramp-benchmark --suite ood --model-dir models --train-data data/dataset --out results/ood
