# sim_node parameters (docs/sim.md). ROS 2 params file:
#   python -m rov_sim.sim_node --ros-args --params-file sim.yaml
# Floats are written as floats (ROS refuses 1 for a double parameter).
/**:
  ros__parameters:
    vehicle: bluerov2_heavy          # shipped name or path to a vehicle YAML (the TRUE plant)
    dt: 0.001                        # s, RK4 step
    control_period: 0.001            # s, integer multiple of dt; wrench held over it
    initial_eta: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # x y z (m, NED) phi theta psi (rad, ZYX)
    initial_nu: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]    # u v w (m/s) p q r (rad/s), body FRD
    uncertainty:                     # relative errors of the true plant, each > -1
      dM: 0.0
      dC: 0.0
      dD: 0.0
      dg: 0.0
    disturbance:                     # tau_d = constant + amplitude sin(2 pi f t + phase), body
      constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      frequency_hz: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      current_ned: [0.0, 0.0, 0.0]   # m/s, constant irrotational water current
    saturate: false                  # clip the wrench per axis to the thruster limits
    actuators:                       # what the commanded wrench becomes (docs/sim.md)
      kind: ideal                    # ideal | box | thrusters (the 8 T200)
      voltage: 0.0                   # V, thrusters' supply; 0 = the vehicle file's
      time_constant: 0.1             # s, first-order thrust lag (0 = none)
      dead_band: true                # the ESC's +-25 us dead band
    sensing:                         # the odometry stream (docs/sim.md)
      enabled: false                 # false: the exact state at every control step
      rate_hz: 50.0                  # Hz, = 1 / control_period when enabled
      latency: 0.02                  # s, age of the state in each message
      seed: 0                        # of the noise
      position_std: [0.1, 0.1, 0.002]          # m
      attitude_std: [0.0087, 0.0087, 0.0175]   # rad
      linear_velocity_std: [0.01, 0.01, 0.01]  # m/s
      angular_velocity_std: [0.005, 0.005, 0.005]  # rad/s
      position_bias: [0.0, 0.0, 0.0]
      attitude_bias: [0.0, 0.0, 0.0]
      linear_velocity_bias: [0.0, 0.0, 0.0]
      angular_velocity_bias: [0.0, 0.0, 0.0]
      timing: grid                   # grid: sampled at the control steps; arrival: used latency old
    lockstep: true                   # sim time + /clock; false = real time (wall clock)
    duration: 0.0                    # sim s; 0 = run until stopped
    command_timeout: 5.0             # wall s
    startup_timeout: 60.0            # wall s
    republish_period: 0.5            # wall s
    world_frame: odom_ned
    body_frame: base_link_frd
    odom_topic: /rov/odom
    cmd_topic: /rov/cmd_wrench
    min_odom_subscribers: 1
    command_input: wrench            # wrench | thrusters (per-thruster forces, JointState effort)
    thruster_command_topic: /rov/thrusters/command
    min_clock_subscribers: 0
    wait_for_topics: ""              # e.g. "/rov/reference,/rov/controller/state"
    stats_file: ""
    executor: events                 # rclpy executor: events (EventsExecutor) or single
