# FTSMC with suite R's c = 4 on the same 200 drawn conditions as mc_realistic_200.yaml
# (same seed and draws: run i gets the same conditions in both files).
name: mc_realistic_200_ftsmc
base: realistic
sweep:
  controller: [ftsmc]
  gains.c: [4.0]
runs: 200
seed: 16
draws:
  uncertainty.dM: {uniform: [-0.2, 0.2]}
  uncertainty.dC: {uniform: [-0.2, 0.2]}
  uncertainty.dD: {uniform: [-0.2, 0.2]}
  uncertainty.dg: {uniform: [-0.2, 0.2]}
  initial_state[0]: {uniform: [-0.9, 4.9]}
  initial_state[1]: {uniform: [-2.9, 2.9]}
  initial_state[2]: {uniform: [-2.9, 2.9]}
  initial_state[3]: {uniform: [-0.29, 0.29]}
  initial_state[4]: {uniform: [-0.29, 0.29]}
  initial_state[5]: {uniform: [1.28, 1.86]}
  disturbance.phase: {uniform: [0.0, 6.283185307179586]}
  disturbance.current_ned[0]: {uniform: [-0.2, 0.2]}
  disturbance.current_ned[1]: {uniform: [-0.2, 0.2]}
  sensing.seed: {integers: [1, 1000000]}
bags: none
metrics: {band_pos: 0.05, band_att: 0.05}
