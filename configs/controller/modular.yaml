# §3.4: one evolved module, replicated over the cells with permuted inputs (eq. 1).
# Every setting at its default (mjxevo/config.py).
