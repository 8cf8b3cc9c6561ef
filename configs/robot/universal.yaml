# §4.5: the quadruped with each tilted hinge replaced by a universal hip — forward–backward
# (pitch) within ±30°, sideways (roll) from vertical to 45° outward. Body and legs as the
# quadruped's; tilt_deg is unused.
legs: 4
hip: universal
body_length: 1.0
body_width: 0.6
body_height: 0.1
body_mass: 4.0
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
