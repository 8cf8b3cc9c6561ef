# §3.2: open-loop sawtooth trot (Figure 4).
kind: hand
