# All three experiments of the paper.
suite: paper
include: [A, B, C]
