# CMA-ES (Hansen 2016) through evosax (mjxevo/strategies/evosax.py): a full covariance,
# step size by cumulative path length; learning rates from the genome size. sigma: the
# initial step size. The GA's budget (§4.1: 200 × 500) and initialisation (the first mean).
strategy: cma_es
