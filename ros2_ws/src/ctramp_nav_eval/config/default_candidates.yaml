# ctramp-select-default's candidates for the shipped default prediction (format: ctramp_nav_eval/candidates.py).
# Each runs goal reaching (two densities) and two-robot exploration on validation seeds 5,000,000+, beside
# own / nearest_frontier and map_share, and the offline guards on validation data; selection.py ranks them.
# Paths are from the working directory (the repository root). The shipped default today: fill_residual with
# the fill rule stored in models/fill_residual/ensemble.json (region_threshold 0.6, obstacle_fill_prob 0.8,
# obstacle_region_threshold 0.35, obstacle_logit_offset 0) and the navigator's task defaults.
candidates:
  - {name: fill_residual, prediction: fill_residual}                  # the shipped default as it is
  - name: fill_residual_region050                                     # fills more cells (recall)
    prediction: fill_residual
    fill: {region_threshold: 0.5, obstacle_region_threshold: 0.3}
  - name: fill_residual_region070                                     # fills fewer, surer cells (precision)
    prediction: fill_residual
    fill: {region_threshold: 0.7}
  - name: fill_residual_soft_obstacles                                # predicted obstacles are walls less often
    prediction: fill_residual
    navigator: {lethal_probability: 0.7, obstacle_cost: 6.0}
  - {name: vae_cl, prediction: vae_cl}                                # the thesis's CTrAMP + VAEs
  - {name: vae_traj_raster, prediction: vae_traj_raster}              # the trajectory-raster reference
  - {name: nearest_fill, prediction: nearest}                         # reference: a plain fill, never chosen
