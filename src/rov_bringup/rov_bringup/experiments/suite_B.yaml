# Experiment B (Figs. 4, 5): PTNFTSMC from x0 for several predefined times Tc.
suite: B
base: paper_base
runs:
  - {label: tc=1, tc: 1.0}
  - {label: tc=5, tc: 5.0}
  - {label: tc=10, tc: 10.0}
  - {label: tc=15, tc: 15.0}
  - {label: tc=20, tc: 20.0}
  - {label: tc=30, tc: 30.0}
