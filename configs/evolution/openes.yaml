# OpenAI-ES (Salimans et al. 2017) through evosax (mjxevo/strategies/evosax.py): antithetic
# Gaussian perturbations (std sigma, fixed) of one mean, centred ranks, Adam on the mean.
# The GA's budget (§4.1: 200 × 500) and initialisation (the first mean: weights in ±2).
strategy: openes
