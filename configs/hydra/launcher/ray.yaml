# @package hydra.launcher
# Sweeps on Ray (pip install 'mjxevo[cluster]'): each job of `mjxevo train --multirun
# hydra/launcher=ray ...` runs as a Ray task, in its own run folder of the sweep
# (hydra.sweep.dir/hydra.sweep.subdir), on whichever node Ray places it.
#   ray.init.address: null starts a Ray instance on this machine for the sweep;
#   'auto' (or host:6379) joins a running cluster (`ray start --head` on one node,
#   `ray start --address=HEAD:6379` on the others), which must share the sweep folder.
#   ray.remote: what each job asks of a node; add num_gpus: 1 on GPU nodes.
# The plugin's own `ray` config is the same with ray.remote empty; this file replaces it.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
  remote:
    num_cpus: 1
