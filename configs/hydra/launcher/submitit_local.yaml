# @package hydra.launcher
# submitit's local executor (pip install 'mjxevo[cluster]'): the jobs of a sweep as
# subprocesses of this machine, as submitit_slurm would run them on a cluster; for trying
# a sweep before submitting it. The plugin's `submitit_local` with mjxevo's defaults; this
# file replaces it.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
mem_gb: null
nodes: 1
name: mjxevo-${hydra.job.name}
stderr_to_stdout: false
