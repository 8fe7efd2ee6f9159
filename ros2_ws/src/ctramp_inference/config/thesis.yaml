# thesis preset (chapter 4): 256x256 maps, ResNet-50, DistilBERT-sized trajectory encoder; for a GPU.
name: thesis
map_cells: 256
size_m: 30.0
seed: 0
num_threads: 2
bf16: false
trajectory: {d_model: 768, n_layers: 6, n_heads: 12, d_ff: 3072, dropout: 0.3, embed_dim: 256}
map: {depth: 50, base_width: 64, embed_dim: 256, dropout: 0.3}
ctramp_train: {batch_size: 16, lr: 1.0e-6, weight_decay: 1.0e-3, epochs: 50, max_minutes: 600.0, warmup_steps: 0, grad_clip: 1.0}
random_subtrajectory_prob: 0.3
ensemble:
  widths: [32, 64, 128]  # Shrestha et al.
  latent_channels: 64    # thesis 4.2.2 (latent 16x16x64 at 256 cells)
  latent_coords: true
  kl_weight: 0.0
  obstacle_weight: 3.0
  region_weight: 1.0
  terrain_weight: 1.0
  obstacle_height_m: 0.7
  obstacle_threshold: 0.5
  region_threshold: 0.5
  min_blob_area_m2: 0.3
  observed_obstacle_threshold_m: 0.5
  finetune_trajectory: false
vae_train: {batch_size: 32, lr: 1.0e-6, weight_decay: 1.0e-4, epochs: 50, max_minutes: 600.0, warmup_steps: 0, grad_clip: 1.0}
