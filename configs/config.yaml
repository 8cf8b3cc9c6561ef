# mjxevo's root config. Override on the command line, e.g.
#   mjxevo train experiment=flat controller=nonmodular seeds=[0,1,2] generations=100
defaults:
  - _self_
  - robot: quadruped
  - terrain: flat
  - sim: default
  - controller: modular
  - evolution: paper
  - cell_system: quadruped
  - experiment: flat
  - preset: paper

experiment: flat
# Shorthands: when set they replace run.seeds, evolution.generations, evolution.population.
seeds: null
generations: null
population: null
# Continue the run in hydra.run.dir from its newest checkpoint (or: mjxevo resume RUN_DIR).
# A changed setting that would change results is refused; generations may grow.
resume: false

run:
  seeds: [0]
  generations_per_call: 1
  progress: true
  tensorboard: false
  log_every: 1          # without the progress bar: a log line every this many generations
  checkpoint_every: 10  # generations; taken at the first call boundary past each multiple
  keep_checkpoints: 3
  devices: one          # all: shard the runs over every local (and, distributed, remote) device
  shard: seeds          # seeds: whole populations per device; population: robots split

hydra:
  run:
    dir: runs/${experiment}-${controller.kind}/${now:%Y%m%d-%H%M%S}
  sweep:
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}-${experiment}-${controller.kind}
  job:
    chdir: false
