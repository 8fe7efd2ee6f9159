# Held-out sensor (never used for training or design): 128 rings, mounted high and pitched down.
lidar: {rings: 128, vertical_fov_deg: [40, 45], mount_height_m: [0.85, 1.0], mount_pitch_deg: [6, 10],
        range_m: [8, 25], noise_sigma_m: [0, 0.03], dropout: [0, 0.15]}
