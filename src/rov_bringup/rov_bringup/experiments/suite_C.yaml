# Experiment C (Figs. 6-8): the four controllers from x0 at Tc = 10 s over 60 s.
suite: C
base: paper_base
runs:
  - {label: ptnftsmc, controller: ptnftsmc}
  - {label: nftsmc, controller: nftsmc}
  - {label: ftsmc, controller: ftsmc}
  - {label: ptsmc, controller: ptsmc}
