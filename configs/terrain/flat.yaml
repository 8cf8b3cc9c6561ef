# §4.2: flat ground (bump_* apply only to kind: bumps).
# Every setting at its default (mjxevo/config.py).
