# @package hydra.launcher
# mjxevo's own launcher: the jobs of `mjxevo train --multirun ... hydra/launcher=batched`
# that differ only in controller, evolution settings and seeds (mjxevo/batch.py) are trained
# as one batch: one compiled generation evaluates all their robots in one MJX batch, each
# job in its own run folder of the sweep. Jobs that cannot share a batch run as batches of
# their own (a one-line note says why). The class: hydra_plugins/mjxevo_launcher/.
_target_: hydra_plugins.mjxevo_launcher.batched_launcher.BatchedLauncher
