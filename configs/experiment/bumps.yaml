# @package _global_
# §4.3: the quadruped on the obstacle terrain (terrain/bumps.yaml: walls 5 cm high, 20 cm
# thick, at 10, 15, …, 30 m; bump_height is calibrated there). The hand-designed trot stalls
# at the first wall. Note: the quick preset's 20 s episodes end before any robot reaches it.
defaults:
  - override /robot: quadruped
  - override /terrain: bumps
  - override /cell_system: quadruped
experiment: bumps
