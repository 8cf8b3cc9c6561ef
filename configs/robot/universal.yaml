# §4.5: the quadruped with each tilted hinge replaced by a universal hip — forward–backward
# (pitch) within ±30°, sideways (roll) from vertical to 45° outward. Body and legs as the
# quadruped's; tilt_deg is unused.
hip: universal
