# A BlueROV2 Heavy as it is: eight T200 at 16 V, 50 Hz odometry with noise and
# 20 ms latency, +-20 % error on every model term, a 0.2 m/s current and a
# wave-like disturbance, tracking a helix at a speed the thrusters can give.
# The figures and their sources: docs/sim.md (actuators and sensing).
name: realistic
controller: robust_ptnftsmc   # the paper's four are compared in suite R
tc: 20.0
gains: {}
initial_state: [4.0, 1.5, 1.5, 0.0, 0.0, 1.9]     # about 2.5 m and 0.3 rad from the start of the helix
initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
trajectory: helix
trajectory_params: {radius: 2.0, angular_rate: 0.1, depth_rate: 0.02, center_x: 0.0,
                    center_y: 0.0, z0: 0.0}        # 0.2 m/s along the path, descending 2 cm/s
duration: 60.0
control_period: 0.02            # s: the controller runs at the odometry's 50 Hz
dt: 0.001
vehicle: bluerov2_heavy
controller_vehicle: null
uncertainty: {dM: 0.2, dC: 0.2, dD: -0.2, dg: 0.2}   # the plant vs the controller's model
disturbance:                    # waves: 8 s period, surge/heave/pitch strongest
  constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  amplitude: [6.0, 3.0, 5.0, 0.3, 0.6, 0.2]
  frequency_hz: [0.125, 0.125, 0.125, 0.125, 0.125, 0.125]
  phase: [0.0, 1.0, 1.57, 0.5, 2.0, 3.0]
  current_ned: [0.1414, 0.1414, 0.0]                # 0.2 m/s towards north-east
saturate: false
actuators: {kind: thrusters, voltage: 16.0, time_constant: 0.1, dead_band: true}
sensing:
  enabled: true
  rate_hz: 50.0
  latency: 0.02
  seed: 1
  position_std: [0.02, 0.02, 0.002]      # m: EKF-fused DVL + short-range USBL (assumed), Bar30 depth
  attitude_std: [0.0087, 0.0087, 0.0175]  # rad: 0.5 deg roll/pitch, 1 deg heading (assumed)
  linear_velocity_std: [0.01, 0.01, 0.01]
  angular_velocity_std: [0.005, 0.005, 0.005]
  position_bias: [0.0, 0.0, 0.0]
  attitude_bias: [0.0, 0.0, 0.0]
  linear_velocity_bias: [0.0, 0.0, 0.0]
  angular_velocity_bias: [0.0, 0.0, 0.0]
seed: 0
