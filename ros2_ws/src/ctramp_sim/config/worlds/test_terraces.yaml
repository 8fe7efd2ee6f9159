# Held-out family (never used for training or design): terraces, today's obstacles and LiDAR.
terrain: {families: [terraces], relief_m: [0.1, 0.5]}
