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
  eval_chunks: 0        # evaluate in this many chunks, in turn per device (0: one per device)
  # Several processes (hosts) as one run (README, Scaling out); none of these change results.
  distributed: auto     # auto: with a coordinator or under a multi-task srun step; on; off
  coordinator: ''       # host:port of process 0 ('': MJXEVO_COORDINATOR)
  num_processes: 0      # 0: MJXEVO_NUM_PROCESSES or the cluster's task count
  process_id: -1        # -1: MJXEVO_PROCESS_ID or the cluster's task rank

hydra:
  run:
    dir: runs/${experiment}-${controller.kind}/${now:%Y%m%d-%H%M%S}
  sweep:
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}-${experiment}-${controller.kind}
  job:
    chdir: false
