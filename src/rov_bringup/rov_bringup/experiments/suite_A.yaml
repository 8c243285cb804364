# Experiment A (Fig. 3): PTNFTSMC at Tc = 10 s from several initial states.
# The paper's Table 4 was lost in extraction; x0 is the one initial state the
# text keeps, the other four are ours, of similar size (5-14 m position error
# on every axis against eta_d(0) = [10, 5, 0, 0, 0, -0.25]).
suite: A
base: paper_base
runs:
  - {label: x0, initial_state: [20.0, 10.0, -10.0, -10.0, 10.0, 10.0]}
  - {label: x1, initial_state: [-2.0, 15.0, 8.0, 5.0, -5.0, -8.0]}
  - {label: x2, initial_state: [18.0, -6.0, 12.0, 8.0, 8.0, -10.0]}
  - {label: x3, initial_state: [0.0, 0.0, -14.0, -6.0, -12.0, 6.0]}
  - {label: x4, initial_state: [24.0, 18.0, 6.0, 12.0, -8.0, -4.0]}
