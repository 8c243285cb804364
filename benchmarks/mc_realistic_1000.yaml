# A 1,002-run Monte Carlo of the realistic experiment (thrusters at 16 V, 50 Hz noisy
# delayed odometry, model error, current, waves): the paper's laws with
# suite R's tuning, 334 drawn conditions each (drawn as in mc_realistic_200.yaml, another seed), metrics
# only, every run on the compiled step. Run on both engines, digests compared:
#   python benchmarks/bench_montecarlo.py --sweep benchmarks/mc_realistic_1000.yaml --engines local,dask
# robust_ptnftsmc is not in it (its law is compiled too and runs in the compiled loop);
# mc_realistic_200_robust.yaml and benchmarks/bench_robust_loop.py are its Monte Carlos.
# Success is judged on the ball (docs/montecarlo.md gives the counts, beside the box's).
name: mc_realistic_1000
base: realistic
mode: zip
sweep:
  controller: [ptnftsmc, nftsmc, ptsmc]
  tc: [2.5, 10.0, 1.0]
runs: 334
seed: 17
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
