# The recipe of the shipped default (fill_residual) on the training mix of today's world and randomised
# worlds (models/README.md, docs/ood.md): config/cpu.yaml with the two speed settings on (compile: true,
# cache_prefill: true) and the cosine schedule over 3,000 steps instead of 6,000, so that it covers
# about 3.6 epochs of the 26,496 training samples, as the 6,000 steps did of the 62,560 of cpu.yaml's
# data. Everything else is config/cpu.yaml's.
# cpu preset for 2 CPU cores. fill_residual (the default): 0.37-0.40 s/step at batch 32, 6,000
# steps in 43.7 min on a quiet Intel Xeon (models/README.md). CTrAMP: 0.73-0.91 s/step at batch 64,
# early-stopped at step 3,000 in 47 min. The thesis VAE ensembles are time-budgeted: 0.8-1.2 s/step
# at batch 32 (bench_train_step.py), 14 min each. Every stage also stops at max_minutes (or
# --max-minutes), even mid-epoch.
name: cpu_mix
map_cells: 128          # 256 data are 2x2-averaged (known cells only)
size_m: 30.0
seed: 0
num_threads: 2
bf16: false
channels_last: true    # NHWC map networks in training: 1.8x faster fill_residual steps on this CPU (bench_train_step.py)
trajectory: {d_model: 128, n_layers: 4, n_heads: 4, d_ff: 512, dropout: 0.0, embed_dim: 128}
map: {depth: 18, base_width: 32, embed_dim: 128, dropout: 0.0}
# CTrAMP: cosine schedule over 3,600 steps (~1.4 epochs of 306 environments, ~0.8 s/step), validated
# every 250 steps on 1,000 fixed val pairs (retrieval pool), early stopping after 4 rounds.
ctramp_train: {batch_size: 64, lr: 5.0e-4, weight_decay: 0.1, epochs: 100, max_minutes: 55.0, warmup_steps: 100,
               grad_clip: 1.0, schedule: cosine, max_steps: 3600, min_lr_frac: 0.05, val_every_steps: 250,
               val_samples: 1000, patience: 4}
random_subtrajectory_prob: 0.3
ensemble:
  widths: [16, 32, 64]  # half the paper's 32/64/128
  latent_channels: 64   # latent 8x8x64 at 128 cells
  latent_coords: true
  kl_weight: 0.0        # thesis omits KL; Shrestha et al. used 0.01
  obstacle_weight: 3.0  # thesis weighted BCE
  region_weight: 1.0
  terrain_weight: 1.0
  obstacle_height_m: 0.7
  obstacle_threshold: 0.5
  region_threshold: 0.5
  min_blob_area_m2: 0.3
  observed_obstacle_threshold_m: 0.5
  finetune_trajectory: false
vae_train: {batch_size: 32, lr: 1.0e-3, weight_decay: 1.0e-5, epochs: 100, max_minutes: 14.0, warmup_steps: 0, grad_clip: 1.0}
# fill_residual (the default model, models/README.md): one network, four heads, over the pre-fills
# of models/prefill.py. Rare-class obstacle loss (weighted BCE + soft Dice), L1 terrain (the metric
# is an MAE), learned obstacle tops; cosine schedule, validation every 250 steps on 1,024 fixed val
# samples, early stopping after 4 rounds without a better val loss; decision thresholds set on val
# after training (training/calibration.py).
ensemble_overrides:
  fill_residual: {widths: [16, 32, 64], dice_weight: 1.0, terrain_loss: l1, obstacle_top_weight: 1.0}
vae_train_overrides:
  fill_residual: {compile: true, cache_prefill: true, lr: 2.0e-3, schedule: cosine, warmup_steps: 100, max_steps: 3000, min_lr_frac: 0.05,
                  val_every_steps: 250, val_samples: 1024, patience: 4, epochs: 100, max_minutes: 52.0,
                  calibrate: true}
# Faster by 1.4x per step in ctramp-train, same recipe otherwise (models/README.md, "Training speed"): add
# "compile: true, cache_prefill: true" to the fill_residual line above in a copy of this file and
# pass --config that copy. Left off here because the shipped weights were trained without them and
# tools/reproduce_models.sh reproduces those bit for bit.
