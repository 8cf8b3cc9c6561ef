# §3.4: one evolved module, replicated over the cells with permuted inputs (eq. 1).
kind: modular
hidden_per_output: 2
hand_period: 1.5
hand_pattern: trot
