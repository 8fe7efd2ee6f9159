# Validation sensor (designs are chosen here): a 64-ring LiDAR, otherwise the training ranges.
lidar: {rings: 64, vertical_fov_deg: [25, 40], mount_height_m: [0.3, 0.8], mount_pitch_deg: [0, 6],
        range_m: [8, 25], noise_sigma_m: [0, 0.03], dropout: [0, 0.15]}
