# The realistic Monte Carlo, robust_ptnftsmc at the smallest feasible Tc and at twice
# it, on the same 200 drawn conditions as mc_realistic_200.yaml (same seed and draws:
# run i gets the same conditions in every file). Tc = 0.1 s is below every
# run's smallest feasible Tc, so the plugin plans T = tc_margin x tc_min
# (tc_policy stretch); the planned T is recorded per run (results.jsonl
# 'tc_planned', 'tc_min') and T_conv/Tc is taken against it. The durations are
# sized from the planned T: tc_min of these 200 draws is 3.5-60.7 s (median
# 19 s), so 90 s leaves >= 29 s after the longest 1 x T and 150 s after 2 x T.
#   rov-bringup sweep benchmarks/mc_realistic_200_robust.yaml --out results/mc200r
#   rov-analyze --montecarlo results/mc200 results/mc200f results/mc200r --out results/mc200/report
name: mc_realistic_200_robust
base: realistic
mode: zip
sweep:
  controller: [robust_ptnftsmc, robust_ptnftsmc]
  tc: [0.1, 0.1]
  gains.tc_margin: [1.0, 2.0]
  duration: [90.0, 150.0]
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
