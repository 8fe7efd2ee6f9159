# Held-out obstacles (never used for training or design): many small rounded rocks on today's ground.
obstacles: {kinds: [rocks], kinds_per_world: 1, density: [0.05, 0.25], height_m: [0.4, 1.5]}
