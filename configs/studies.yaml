# The root config of `mjxevo study` (mjxevo/study.py): a study from configs/study/, e.g.
#   mjxevo study study=figure6 study.dir=studies/figure6 study.budget_s=540
# Other overrides (sim.*, robot.*, …) go to every job of the study and are recorded with it.
defaults:
  - _self_
  - study: figure6
