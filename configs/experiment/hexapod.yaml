# @package _global_
# §4.4: the hexapod on flat ground; the hand-designed controller is the tripod gait.
defaults:
  - override /robot: hexapod
  - override /terrain: flat
  - override /cell_system: hexapod
experiment: hexapod
controller:
  hand_pattern: tripod
