# §3.1, Figure 3: the table robot with four tilted-hinge legs. Units: m, kg, s.
# Every setting at its default (mjxevo/config.py).
