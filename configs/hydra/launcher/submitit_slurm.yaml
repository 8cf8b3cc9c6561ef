# @package hydra.launcher
# Sweeps on SLURM through submitit (pip install 'mjxevo[cluster]'): each job of
# `mjxevo train --multirun hydra/launcher=submitit_slurm ...` is one SLURM job (an array
# of them, at most array_parallelism at once), in its own run folder of the sweep
# (hydra.sweep.dir/hydra.sweep.subdir, on a filesystem the nodes share). Set the
# partition and account on the command line, e.g. hydra.launcher.partition=gpu.
# The plugin's `submitit_slurm` with mjxevo's defaults (one GPU, one task per job); this
# file replaces it. A job of several tasks (tasks_per_node, nodes) becomes one distributed
# run: every task joins it by SLURM's variables (run.distributed=auto, README).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 720          # paper settings: 500 generations of 10 seeds ≈ 1.1 h on one H200
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 32
nodes: 1
name: mjxevo-${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 0        # a requeued job would need resume=true: resubmit with mjxevo resume
additional_parameters: {}
array_parallelism: 64
setup: null
