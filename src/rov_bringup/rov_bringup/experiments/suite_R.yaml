# Suite R: the four paper controllers and robust_ptnftsmc under realistic conditions (experiment
# 'realistic': eight T200 at 16 V with lag and dead band, 50 Hz odometry with
# noise and 20 ms latency, +-20 % model error, 0.2 m/s current, waves), on two
# references a BlueROV2 Heavy can follow, from initial errors of about 1 m and 5 m.
# Gains re-tuned for these conditions (docs/controllers.md, 'Suite R tuning'):
# PTNFTSMC Tc = 2.5 s, PTSMC Tc = 1 s, FTSMC c = 4, NFTSMC as shipped;
# robust_ptnftsmc with its shipped gains and Tc = 20 s (stretched to the
# smallest feasible Tc when that is longer, tc_policy 'stretch').
suite: R
base: realistic
runs:
  - {label: helix_1m/ptnftsmc, controller: ptnftsmc, tc: 2.5, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [2.6, 0.8, 0.0, 0.0, 0.0, 1.6708]}
  - {label: helix_1m/nftsmc, controller: nftsmc, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [2.6, 0.8, 0.0, 0.0, 0.0, 1.6708]}
  - {label: helix_1m/ftsmc, controller: ftsmc, gains: {c: 4.0}, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [2.6, 0.8, 0.0, 0.0, 0.0, 1.6708]}
  - {label: helix_1m/ptsmc, controller: ptsmc, tc: 1.0, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [2.6, 0.8, 0.0, 0.0, 0.0, 1.6708]}
  - {label: helix_1m/robust_ptnftsmc, controller: robust_ptnftsmc, tc: 20.0, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [2.6, 0.8, 0.0, 0.0, 0.0, 1.6708]}
  - {label: helix_5m/ptnftsmc, controller: ptnftsmc, tc: 2.5, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [5.0, 3.5, 2.0, 0.2, -0.2, 2.0708]}
  - {label: helix_5m/nftsmc, controller: nftsmc, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [5.0, 3.5, 2.0, 0.2, -0.2, 2.0708]}
  - {label: helix_5m/ftsmc, controller: ftsmc, gains: {c: 4.0}, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [5.0, 3.5, 2.0, 0.2, -0.2, 2.0708]}
  - {label: helix_5m/ptsmc, controller: ptsmc, tc: 1.0, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [5.0, 3.5, 2.0, 0.2, -0.2, 2.0708]}
  - {label: helix_5m/robust_ptnftsmc, controller: robust_ptnftsmc, tc: 20.0, trajectory: helix, trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0, center_y: 0.0, z0: 0.0}, initial_state: [5.0, 3.5, 2.0, 0.2, -0.2, 2.0708]}
  - {label: spiral_1m/ptnftsmc, controller: ptnftsmc, tc: 2.5, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [10.6, 5.8, 0.0, 0.1, 0.0, -0.25]}
  - {label: spiral_1m/nftsmc, controller: nftsmc, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [10.6, 5.8, 0.0, 0.1, 0.0, -0.25]}
  - {label: spiral_1m/ftsmc, controller: ftsmc, gains: {c: 4.0}, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [10.6, 5.8, 0.0, 0.1, 0.0, -0.25]}
  - {label: spiral_1m/ptsmc, controller: ptsmc, tc: 1.0, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [10.6, 5.8, 0.0, 0.1, 0.0, -0.25]}
  - {label: spiral_1m/robust_ptnftsmc, controller: robust_ptnftsmc, tc: 20.0, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [10.6, 5.8, 0.0, 0.1, 0.0, -0.25]}
  - {label: spiral_5m/ptnftsmc, controller: ptnftsmc, tc: 2.5, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [13.0, 8.5, 2.0, 0.3, -0.3, 0.2]}
  - {label: spiral_5m/nftsmc, controller: nftsmc, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [13.0, 8.5, 2.0, 0.3, -0.3, 0.2]}
  - {label: spiral_5m/ftsmc, controller: ftsmc, gains: {c: 4.0}, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [13.0, 8.5, 2.0, 0.3, -0.3, 0.2]}
  - {label: spiral_5m/ptsmc, controller: ptsmc, tc: 1.0, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [13.0, 8.5, 2.0, 0.3, -0.3, 0.2]}
  - {label: spiral_5m/robust_ptnftsmc, controller: robust_ptnftsmc, tc: 20.0, trajectory: spiral36_slowed, trajectory_params: {time_scale: 0.25}, initial_state: [13.0, 8.5, 2.0, 0.3, -0.3, 0.2]}
