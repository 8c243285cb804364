# The realistic Monte Carlo: the paper's laws (with suite R's tuning) on 200 drawn
# realistic conditions each, against which robust_ptnftsmc is run at the
# smallest feasible Tc and at twice it (mc_realistic_200_robust.yaml, same draws): model errors within +-20 % on
# every term, random current and disturbance phases, initial errors of up to
# ~5 m (each of x, y, z uniform within +-2.9 m of the helix's start) and up to
# ~0.5 rad (each angle within +-0.29 rad), noisy delayed 50 Hz odometry.
#   rov-bringup sweep benchmarks/mc_realistic_200.yaml --out results/mc200
#   rov-bringup sweep benchmarks/mc_realistic_200_ftsmc.yaml --out results/mc200f
#   rov-bringup sweep benchmarks/mc_realistic_200_robust.yaml --out results/mc200r
#   rov-analyze --montecarlo results/mc200 results/mc200f results/mc200r --out results/mc200/report
# FTSMC (suite R: c = 4) is in mc_realistic_200_ftsmc.yaml (its gain is not a
# field the others have).
name: mc_realistic_200
base: realistic
mode: zip
sweep:
  controller: [ptnftsmc, nftsmc, ptsmc]
  tc: [2.5, 10.0, 1.0]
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
