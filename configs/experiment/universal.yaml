# @package _global_
# §4.5: two-axis (universal) hips on flat ground. The cell system is the quadruped's: each
# cell's state is its leg's two angles, and each module has one output per axis (Figure 5).
# Hand-designed: the trot, each leg's lateral angle a quarter period behind its
# longitudinal one (controllers.hand_controller). Its period is 1 s, not the hinge
# robot's 1.5 s: swinging legs are not held to the hinge's cone, and over periods 0.75–3 s
# (CPU MuJoCo, 60 s) 1 s walks 34 m nearly straight where 1.5 s walks 25 m.
defaults:
  - override /robot: universal
  - override /terrain: flat
  - override /cell_system: quadruped
# The networks read each limited angle mapped from its range onto the hinge's input chart,
# (−π, π] (controller.input_scale, controllers.joint_ranges): the paper gives the inputs as
# joint angles and leaves their units open; benchmarks/NOTES.md §5 says why.
experiment: universal
controller:
  hand_period: 1.0
  input_scale: range
