# paper: Shrestha et al. (ICRA 2019) as published (anchors.md): ResidualFullyConvVAE-like network,
# 4-channel 256x256 input, stride-2 convs 32/64/128 with BatchNorm + LeakyReLU, 16x16x20 latent,
# loss 0.99 * BCE(target region) + 0.01 * KL, Adam lr 1e-3, weight decay 5e-3, batch 32,
# 10 epochs, ~1.5 M training crops with 80x80 target masks. For a GPU.
# Not the same: they used 10 rotation augmentations (here the 8 square symmetries) and KTH plans
# (here generated ones, or --kth-dir). (The thesis's own reproduction, section 4.2.1, used
# lr 1e-5, weight decay 1e-4, 250 epochs and no KL term.)
name: paper
seed: 0
generator:
  resolution_m: 0.1
exploration:
  lidar: {beams: 720, range_m: 8.0, step_cells: 0.5}
  max_steps: 200
data:
  crop_cells: 256
  target_cells: 80
  crops_per_plan: 200
  train_plans: [0, 7500]             # 7,500 plans x 200 crops = 1.5 M crops
  val_plans: [100000, 100100]
  test_plans: [200000, 200200]
model:
  widths: [32, 64, 128]
  latent_channels: 20
  latent_coords: false
train:
  batch_size: 32
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 5.0e-3
  epochs: 10
  max_minutes: 6000.0
  bce_weight: 0.99
  kl_weight: 0.01
  obstacle_pos_weight: 1.0
  augment: dihedral
  threshold: 0.5
  bf16: false
  num_threads: 8
  val_max_crops: 5000
