# @package study
# The whole study at toy size, for a CPU in a minute or two: 2 experiments, 2 seeds,
# 2 generations of 8 robots, 0.2 s episodes, 4 starts for the robust fitness.
name: toy
experiments: [flat, bumps]
seeds: [0, 1]
generations: 2
population: 8
episode_s: 0.2
milestones: [1, 2]
robust_every: 1
robust_starts: 4
record_every: 2
checkpoint_every: 1
budget_s: 600
reserve_s: 10
dir: studies/toy
