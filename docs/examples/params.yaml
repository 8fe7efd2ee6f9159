# A ROS 2 parameter file for run_stack.py --params (every node reads the sections that match it).
# Node names: ctramp_sim, elevation_mapping, navigator, relay, inference. Parameters and their
# ranges: docs/interfaces.md.
/**/inference:
  ros__parameters:
    method: fill_residual          # the default; or vae_cl (thesis), vae, vae_traj_raster
    working_min_confidence: 0.6
/**/elevation_mapping:
  ros__parameters:
    lidar_extrinsic: [0.1, 0.0, 0.35, 0.0, 0.0, 0.0]   # x y z [m], roll pitch yaw [rad] in base_link
