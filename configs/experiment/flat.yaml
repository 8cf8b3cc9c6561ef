# @package _global_
# §4.2: the baseline experiment, the quadruped on flat ground.
defaults:
  - override /robot: quadruped
  - override /terrain: flat
  - override /cell_system: quadruped
experiment: flat
