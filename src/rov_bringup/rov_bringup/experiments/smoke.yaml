# A few seconds of the paper's setting, for a quick check of the graph.
name: smoke
controller: ptnftsmc
tc: 1.0
initial_state: [11.0, 6.0, 1.0, 0.2, 0.1, -0.1]
duration: 2.0
