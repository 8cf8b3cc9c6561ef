# §3.3: every module evolved separately.
kind: nonmodular
hidden_per_output: 2
hand_period: 1.5
hand_pattern: trot
