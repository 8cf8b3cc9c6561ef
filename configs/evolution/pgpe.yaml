# PGPE (Sehnke et al. 2010) through evosax (mjxevo/strategies/evosax.py): antithetic
# perturbations, per-parameter std adapted, ClipUp on the mean (lr, max speed 2·lr).
# sigma: the initial std. The GA's budget (§4.1: 200 × 500) and initialisation.
strategy: pgpe
