# The held-out suite of ctramp-benchmark --suite ood (docs/ood.md; format: ctramp_inference/benchmark/suite.py).
# Training draws from ros2_ws/src/ctramp_sim/config/worlds/train_mix.yaml (families diamond_square and hills,
# obstacles blobs/walls/crates, 16- and 32-ring LiDAR) plus today's world. Designs are chosen on the val sets
# only; the test sets are never used for a design choice. Every set has seeds of its own, so no two sets (and
# no training environment: seeds 0:340, 2000000:2000040, 3000000 and up) share an environment. The seeds are
# those tools/reproduce_models.sh generates the sets with (1100000 + 1000 k, 30 each).
root: ../../../..          # the repository: the paths below are relative to it
sets:
  - {name: today, role: test, varies: none, world_config: null,
     dataset: data/dataset_test, bags: data/bags_test, seeds: "1000000:1000200"}
  - {name: today_val, role: val, varies: none, world_config: null, split: val,
     dataset: data/dataset_val60, bags: data/bags_val60, seeds: "2000000:2000040"}
  - {name: val_ridged, role: val, varies: family,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/val_ridged.yaml,
     dataset: data/ood/val_ridged/dataset, seeds: "1100000:1100030"}
  - {name: val_clusters, role: val, varies: obstacles,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/val_clusters.yaml,
     dataset: data/ood/val_clusters/dataset, seeds: "1101000:1101030"}
  - {name: val_lidar64, role: val, varies: sensor,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/val_lidar64.yaml,
     dataset: data/ood/val_lidar64/dataset, seeds: "1102000:1102030"}
  - {name: test_terraces, role: test, varies: family,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/test_terraces.yaml,
     dataset: data/ood/test_terraces/dataset, seeds: "1103000:1103030"}
  - {name: test_rocks, role: test, varies: obstacles,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/test_rocks.yaml,
     dataset: data/ood/test_rocks/dataset, seeds: "1104000:1104030"}
  - {name: test_lidar128_high, role: test, varies: sensor,
     world_config: ros2_ws/src/ctramp_sim/config/worlds/test_lidar128_high.yaml,
     dataset: data/ood/test_lidar128_high/dataset, seeds: "1105000:1105030"}
