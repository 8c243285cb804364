# The paper's simulation setting (Yu et al. 2022, Section IV), on the
# BlueROV2 Heavy (the paper's Tables 2-3 were lost, see docs/paper.md).
name: paper_base
controller: ptnftsmc
tc: 10.0                       # s, predefined time (applies to ptnftsmc, ptsmc)
gains: {}                      # over the controller's defaults (rov_control config/controllers.yaml)
initial_state: [20.0, 10.0, -10.0, -10.0, 10.0, 10.0]   # x0 of experiment B, m and rad
initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
trajectory: spiral36           # eq. (36)
trajectory_params: {}
duration: 60.0                 # s
control_period: 0.001          # s (1 kHz)
dt: 0.001                      # s, RK4 step
vehicle: bluerov2_heavy
controller_vehicle: null       # nominal model = plant (the paper's ideal case)
uncertainty: {dM: 0.0, dC: 0.0, dD: 0.0, dg: 0.0}
disturbance:
  constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  frequency_hz: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  current_ned: [0.0, 0.0, 0.0]
saturate: false
seed: 0
