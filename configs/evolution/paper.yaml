# §4.1: population 200, 2-way tournament, one of three Gaussian mutations (σ 0.2, p 0.5), elitism 1.
# Every setting at its default (mjxevo/config.py).
