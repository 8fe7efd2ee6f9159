# The randomised half of the default model's training worlds (models/README.md, docs/ood.md).
# Families, obstacle kinds and ring counts here are the *training* ones; the val_* and test_*
# files hold out others, so the held-out suite measures worlds and sensors the model never saw.
terrain:   {families: [diamond_square, hills], relief_m: [0.1, 0.5]}
obstacles: {kinds: [blobs, walls, crates], kinds_per_world: [1, 2], density: [0.05, 0.25], height_m: [0.4, 1.5]}
lidar:     {rings: [16, 32], vertical_fov_deg: [25, 40], mount_height_m: [0.3, 0.8], mount_pitch_deg: [0, 6],
            range_m: [8, 25], noise_sigma_m: [0, 0.03], dropout: [0, 0.15]}
speed:     {speed_mps: [0.5, 1.5]}
