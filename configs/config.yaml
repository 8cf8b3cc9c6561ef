# mjxevo's root config. Override on the command line, e.g.
#   mjxevo train experiment=flat controller=nonmodular seeds=[0,1,2] generations=100
defaults:
  # every section's dataclass defaults (mjxevo/config.py; registered by cli.configs_dir):
  # the files of the groups below hold only what differs from them
  - section_defaults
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

hydra:
  run:
    dir: runs/${experiment}-${controller.kind}/${now:%Y%m%d-%H%M%S}
  sweep:
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}-${experiment}-${controller.kind}
  job:
    chdir: false
