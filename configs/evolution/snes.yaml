# Separable NES (Schaul et al. 2011; Wierstra et al. 2014) through evosax
# (mjxevo/strategies/evosax.py): a diagonal Gaussian, its mean and per-parameter std
# adapted by natural gradients of rank weights. sigma: the initial std.
# The GA's budget (§4.1: 200 × 500) and initialisation (the first mean: weights in ±2).
strategy: snes
