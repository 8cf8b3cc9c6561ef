# @package _global_
# A few minutes on two CPU cores: smaller population, 20 s episodes, 30 generations.
evolution:
  population: 64
  generations: 30
sim:
  episode_s: 20.0
run:
  generations_per_call: 5
