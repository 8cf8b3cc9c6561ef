# §4.4: the table robot with three equally spaced rows of tilted-hinge legs. Legs as the
# quadruped's; the body is 1.5 m long (rows 0.75 m apart, leg reach ±0.17 m fore-aft, so
# neighbours never meet) and 6 kg, keeping the quadruped's body density and load per leg
# (1 kg), so the servos and the stability at dt 0.01 carry over unchanged.
legs: 6
body_length: 1.5
body_mass: 6.0
