# Validation obstacles (designs are chosen here): clustered boulders on today's ground.
obstacles: {kinds: [clusters], kinds_per_world: 1, density: [0.05, 0.25], height_m: [0.4, 1.5]}
