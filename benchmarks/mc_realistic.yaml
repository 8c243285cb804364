# A Monte Carlo of the realistic experiment (thrusters at 16 V, 50 Hz noisy odometry,
# model error, current, waves; experiments/realistic.yaml): robust PTNFTSMC, PTNFTSMC and NFTSMC on the
# same N drawn conditions. python benchmarks/bench_montecarlo.py --sweep benchmarks/mc_realistic.yaml
name: mc_realistic
base: realistic
sweep: {controller: [robust_ptnftsmc, ptnftsmc, nftsmc]}
runs: 16
seed: 2026
draws:
  uncertainty.dM: {uniform: [-0.2, 0.2]}
  uncertainty.dC: {uniform: [-0.2, 0.2]}
  uncertainty.dD: {uniform: [-0.3, 0.3]}
  uncertainty.dg: {uniform: [-0.2, 0.2]}
  initial_state[0]: {normal: [4.0, 0.5]}
  initial_state[1]: {normal: [1.5, 0.5]}
  initial_state[2]: {normal: [1.5, 0.3]}
  initial_state[5]: {normal: [1.9, 0.2]}
  disturbance.amplitude[0]: {uniform: [0.0, 8.0]}
  disturbance.amplitude[2]: {uniform: [0.0, 6.0]}
  disturbance.phase: {uniform: [0.0, 6.283185307179586]}
  disturbance.current_ned[0]: {uniform: [-0.2, 0.2]}
  disturbance.current_ned[1]: {uniform: [-0.2, 0.2]}
  sensing.seed: {integers: [1, 1000000]}
bags: none
metrics: {band_pos: 0.1, band_att: 0.1}   # 5 sigma of the odometry noise (0.02 m)
