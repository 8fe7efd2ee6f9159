# cpu: the Shrestha et al. baseline sized for this 2-core CPU (data ~5-25 min, by load; training <= 60 min).
# Differences from config/paper.yaml: half-width network (16/32/64; the latent stays 16x16x20),
# bf16 autocast (AMX), a 60-minute training budget (the time this CPU is given to train it), ~6,000
# training crops from 240 plans instead of 1.5 M crops, and obstacle-weighted BCE (weight 3 on
# obstacle cells, as the thesis's obstacle VAE; obstacles are ~10% of the unknown target cells).
# Optimizer, lr, weight decay, batch and KL weight are the paper's.
name: cpu
seed: 0
generator:
  resolution_m: 0.1
  width_m: [34.0, 56.0]
  depth_m: [18.0, 30.0]
  corridor_width_m: [1.6, 2.6]
  cross_corridors: [0, 2]
  room_width_m: [2.6, 6.0]
  interior_wall_m: [0.1, 0.2]
  exterior_wall_m: [0.2, 0.4]
  door_width_m: [0.8, 1.2]
  clutter: true
exploration:
  lidar: {beams: 720, range_m: 8.0, step_cells: 0.5}
  scan_spacing_m: 1.0
  clearance_m: 0.2
  min_frontier_cells: 8
  max_steps: 100
  stop_coverage: 0.97
data:
  crop_cells: 256
  target_cells: 80
  crops_per_plan: 25
  min_unknown_fraction: 0.25
  min_building_fraction: 0.3
  train_plans: [0, 240]          # 240 plans x 25 = 6,000 training crops
  val_plans: [100000, 100012]
  test_plans: [200000, 200030]   # 30 unseen plans for ctramp-benchmark-2d
model:
  widths: [16, 32, 64]
  latent_channels: 20
  latent_coords: false
train:
  batch_size: 32
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 5.0e-3
  epochs: 20                    # the 60-minute budget stops it first on this CPU (~12 epochs)
  max_minutes: 60.0
  bce_weight: 0.99
  kl_weight: 0.01
  obstacle_pos_weight: 3.0
  init_from: ""                 # a model dir to fine-tune from; "" = random init
  augment: dihedral
  grad_clip: 0.0
  threshold: 0.5
  bf16: true
  num_threads: 2
  val_max_crops: 1000
