# §4.1: population 200, 2-way tournament, one of three Gaussian mutations (σ 0.2, p 0.5), elitism 1.
strategy: paper
population: 200
generations: 500
tournament: 2
sigma: 0.2
mutation_prob: 0.5
init_weight: 2.0
elitism: 1
