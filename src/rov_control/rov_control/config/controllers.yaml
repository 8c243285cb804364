# Default gains of the four controller plugins (a ROS 2 params file: one block
# per controller; the controller node declares them as <controller>.<gain>).
# Loaded by rov_control.controllers.default_params(name). The classes' PARAMS
# carry the same defaults (tests/test_controllers.py holds the two equal).
#
# Common to all four (the paper's settings): switching 'sign' (no chattering
# suppression, Remark 4 is an option), output_saturation false (ideal
# actuators), tau_bound 1e7 N / N m per axis: a guard for finite output only.
# The paper's runs peak at 7.1e6 (PTNFTSMC, tight, Tc = 1 s, from x0 of
# experiment B), so it does not act on them (docs/controllers.md).
#
# PTNFTSMC: the paper's gains (Section IV: alpha = 76, beta = 11.5, p1 = 3,
# q1 = 0.5, k1 = 0.4, k2 = 0.1, p2 = 1.5, q2 = 0.5, Tc = 10 s), Cv as printed.
#
# The baselines: Table 5 (their gains) was lost in the text extraction.
# Chosen by the search in benchmarks/bench_controllers.py --gain-search:
# experiment C (spiral of eq. 36 from x0 = [20 10 -10 -10 10 10], 1 ms period,
# plant = nominal BlueROV2 Heavy model, 40 s), score ITAE = int t (|e_pos| +
# geodesic attitude error) dt; a candidate is out if its peak |tau| exceeds
# PTNFTSMC's peak in the same experiment (6.43e4, the same effort budget) or it
# has not converged (0.05 m, 0.05 rad) by the end. Gains not searched are fixed
# so that each comparison isolates one design choice.
# Result of the search (ITAE / convergence time /
# peak |tau|, '(out)' = over the budget):
#
#   ptnftsmc reference: ITAE 189.2, 11.64 s, 6.43e4
#   nftsmc (alpha 76, beta 11.5, p 3, q 0.5 fixed = PTNFTSMC's surface)
#     k1 \ k2    0.01              0.05              0.2               0.5
#     0.1        3567 / no conv    2914 / 38.4 s     1741 / 25.6 s     965 / 17.7 s
#     0.3        453 / 20.9 s      391 / 16.2 s      300 / 12.0 s      229 / 9.25 s
#     1          48.1 / 7.08 s     44.1 / 5.94 s     38.9 / 4.79 s     33.8 / 3.95 s, 1.77e4  <- chosen
#     3          9.10 (out)        8.04 (out)        6.67 (out)        6.21 / 1.89 s, 9.41e4 (out)
#   ftsmc (p 1.5, q 0.5 fixed: eq. 38 gives the paper's 8 s)
#     c = 0.5: 137 / 12.8 s; 1: 56.1 / 7.06 s; 2: 17.6 / 3.98 s, 2.21e4 <- chosen;
#     4: 8.35 / 3.38 s, 8.91e4 (out); 8: 3.77 / 3.02 s, 4.15e5 (out)
#   ptsmc (Tc 10, alpha 0.4, beta 0.1, p 1.5, q 0.5 = PTNFTSMC's reaching law, Cv as printed)
#     c = 0.5: 362 / 16.3 s; 1: 232 / 13.3 s; 2: 138 / 12.5 s;
#     4: 67.0 / 11.2 s, 3.17e4 <- chosen; 8: 33.2 / 10.4 s, 1.30e5 (out)

ptnftsmc:
  ros__parameters:
    Tc: 10.0
    alpha: 76.0
    beta: 11.5
    p1: 3.0
    q1: 0.5
    k1: 0.4
    k2: 0.1
    p2: 1.5
    q2: 0.5
    cv_mode: paper
    tau_bound: 10000000.0
    switching: sign
    boundary_layer: 0.01
    output_saturation: false

nftsmc:
  ros__parameters:
    alpha: 76.0
    beta: 11.5
    p: 3.0
    q: 0.5
    k1: 1.0
    k2: 0.5
    tau_bound: 10000000.0
    switching: sign
    boundary_layer: 0.01
    output_saturation: false

ftsmc:
  ros__parameters:
    c: 2.0
    p: 1.5
    q: 0.5
    tau_bound: 10000000.0
    switching: sign
    boundary_layer: 0.01
    output_saturation: false

ptsmc:
  ros__parameters:
    Tc: 10.0
    c: 4.0
    alpha: 0.4
    beta: 0.1
    p: 1.5
    q: 0.5
    cv_mode: paper
    tau_bound: 10000000.0
    switching: sign
    boundary_layer: 0.01
    output_saturation: false

# robust_ptnftsmc (not a law of the paper; docs/controllers.md, section
# "robust_ptnftsmc"): gains for 10-50 Hz odometry with 20-150 ms latency and the
# thrusters' lag (the loop's period, latency, lag and voltage are filled from
# the run, and the odometry's noise, the waves' frequency and the water current for its
# Kalman filter and model, and the current and external wrench its plan keeps room
# for: RobustPTNFTSMC.gains_from_run). The output bound is the vehicle's thrust
# envelope (envelope: thrusters); tau_limit is the box used with envelope: box.
robust_ptnftsmc:
  ros__parameters:
    Tc: 20.0
    tc_margin: 1.0
    tc_policy: stretch
    lambda_p: 2.2
    lambda_q: 6.0
    sigma_gain_p: 1.5
    sigma_gain_q: 4.0
    layer_gain_p: 3.5
    layer_gain_q: 8.0
    model_uncertainty: 0.2
    force_bound: 20.0
    moment_bound: 1.0
    robust_margin: 0.02
    disturbance_rate_p: 10.0
    disturbance_rate_q: 0.6
    effectiveness_std: 0.3
    effectiveness_rate: 0.01
    wave_frequency: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    water_current: [0.0, 0.0, 0.0]
    wave_rate_p: 10.0
    wave_rate_q: 0.1
    position_noise: [0.02, 0.02, 0.002]
    attitude_noise: [0.0087, 0.0087, 0.0175]
    velocity_noise: [0.01, 0.01, 0.01]
    rate_noise: [0.005, 0.005, 0.005]
    control_period: 0.02
    latency: 0.02
    loop_max_period: 0.125
    loop_max_age: 0.3
    actuator_time_constant: 0.1
    tau_limit: [62.0, 62.0, 87.0, 8.9, 5.7, 6.0]
    tau_limit_fraction: 0.3
    profile_end_blend: 0.4
    velocity_horizon: 3.0
    current_bound: 0.2
    plan_wrench_bound: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    plan_wrench_constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    plan_wave_amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    plan_wave_frequency: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    plan_wave_phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    predictor: model
    damping_feedforward: planned
    time_scaling: envelope
    time_scaling_share: 0.8
    time_scaling_budget: 0.1
    time_scaling_reserve: 0.15
    envelope: thrusters
    thruster_voltage: 0.0
    feasibility_reserve: 0.3
    tau_bound: 10000000.0
    switching: sat
    boundary_layer: 0.02
    output_saturation: false
