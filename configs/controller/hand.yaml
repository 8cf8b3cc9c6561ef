# §3.2: open-loop sawtooth trot (Figure 4).
kind: hand
hidden_per_output: 2
hand_period: 1.5
hand_pattern: trot
