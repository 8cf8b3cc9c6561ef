# §4.4: the table robot with three equally spaced rows of tilted-hinge legs. Legs as the
# quadruped's; the body is 1.5 m long (rows 0.75 m apart, leg reach ±0.17 m fore-aft, so
# neighbours never meet) and 6 kg, keeping the quadruped's body density and load per leg
# (1 kg), so the servos and the stability at dt 0.01 carry over unchanged.
legs: 6
hip: hinge
body_length: 1.5
body_width: 0.6
body_height: 0.1
body_mass: 6.0
leg_length: 0.45
leg_radius: 0.04
leg_mass: 0.25
tilt_deg: 22.5
pitch_range_deg: 30.0
roll_range_deg: 45.0
servo_kv: 8.0
torque_limit: 12.0
max_speed: 6.283185307179586
hand_kp: 10.0
joint_damping: 0.05
armature: 0.01
friction: 1.0
foot: capsule
