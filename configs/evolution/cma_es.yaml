# CMA-ES (Hansen 2016) through evosax (mjxevo/strategies/evosax.py): a full covariance,
# step size by cumulative path length; learning rates from the genome size. sigma: the
# initial step size. The GA's budget (§4.1: 200 × 500) and initialisation (the first mean).
strategy: cma_es
population: 200
generations: 500
sigma: 0.2
init_weight: 2.0
