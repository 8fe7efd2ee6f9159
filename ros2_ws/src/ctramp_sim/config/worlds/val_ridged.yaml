# Validation family (designs are chosen here): ridged relief, today's obstacles and LiDAR.
terrain: {families: [ridged], relief_m: [0.1, 0.5]}
