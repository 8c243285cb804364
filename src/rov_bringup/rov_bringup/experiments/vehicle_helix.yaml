# A real vehicle (rov-bringup vehicle): a level helix a BlueROV2 can follow,
# radius 2 m around (0, 0) at 0.05 rad/s, holding depth; tanh switching
# (Remark 4) because a real vehicle's odometry is noisy and 50 Hz, not the
# paper's exact 1 kHz state. The initial state and duration are unused by
# `rov-bringup vehicle` (the vehicle is where it is; --duration or Ctrl-C).
name: vehicle_helix
controller: ptnftsmc
tc: 5.0
gains:
  switching: tanh
  boundary_layer: 0.1
trajectory: helix
trajectory_params:
  radius: 2.0
  angular_rate: 0.05
  depth_rate: 0.0
  center_x: 0.0
  center_y: 0.0
  z0: 1.0
initial_state: [2.0, 0.0, 1.0, 0.0, 0.0, 1.5707963267948966]
duration: 60.0
# The loop the vehicle gives, for the laws that take it from the run
# (robust_ptnftsmc's gains_from_run: its period and the odometry's age at the
# step): a driver's 50 Hz odometry, measured 25-65 ms old at the command through
# the ArduSub double (docs/ardusub.md). Unused by the paper's four laws.
control_period: 0.02
sensing: {enabled: true, rate_hz: 50.0, latency: 0.04}
