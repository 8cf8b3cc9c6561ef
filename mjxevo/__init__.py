"""mjxevo: modular neuroevolution of legged-robot controllers on MuJoCo MJX.

Reproduces Valsalam & Miikkulainen, "Modular Neuroevolution for Multilegged Locomotion"
(GECCO 2008). The data flow: config → robots → symmetry (coupled cell system) → networks →
controllers → sim (rollout, fitness) → strategies (init/ask/tell) → train (generation) →
loop (run) → analysis.

The library's surface (README, "Using mjxevo from Python"):

    compose(overrides) -> Config          configs/ with groups and presets; raises ConfigError
    make_experiment(cfg) -> Experiment    robot, controller, simulator, strategy of a Config
    evaluate_batch(exp, genomes) -> Outcome   (n, G) genomes' episodes, one MJX batch
    Strategy, paper_ga, GAState           init/ask/tell (strategies/), the GA of §4.1
    evosax_strategy(name, layout, n)      OpenES, SNES, CMA-ES, PGPE of evosax on the same genomes
    Champion, init_champion, update_champion  the best non-diverged genome so far
    run(cfg, run_dir) -> dict             the run loop: a run folder, as `mjxevo train` writes
    run_batch([(cfg, run_dir), ...])      many runs in one compiled generation (batch.py)

Names are imported on first use, so that `import mjxevo` (and the command line) does not
load JAX and MuJoCo.
"""

import importlib

__version__ = '0.1.0'

_SURFACE = {
  'compose': ('mjxevo.cli', 'compose_config'),
  'Config': ('mjxevo.config', 'Config'),
  'ConfigError': ('mjxevo.config', 'ConfigError'),
  'make_experiment': ('mjxevo.train', 'make_experiment'),
  'Experiment': ('mjxevo.train', 'Experiment'),
  'evaluate_batch': ('mjxevo.train', 'evaluate_batch'),
  'Outcome': ('mjxevo.sim.mjx_rollout', 'Outcome'),
  'Strategy': ('mjxevo.strategies.base', 'Strategy'),
  'paper_ga': ('mjxevo.strategies.paper_ga', 'paper_ga'),
  'GAState': ('mjxevo.strategies.paper_ga', 'GAState'),
  'evosax_strategy': ('mjxevo.strategies.evosax', 'evosax_strategy'),
  'Champion': ('mjxevo.strategies.champion', 'Champion'),
  'init_champion': ('mjxevo.strategies.champion', 'init'),
  'update_champion': ('mjxevo.strategies.champion', 'update'),
  'run': ('mjxevo.loop', 'run'),
  'run_batch': ('mjxevo.loop', 'run_batch'),
}
__all__ = list(_SURFACE)


def __getattr__(name: str):
  if name not in _SURFACE:
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
  module, attr = _SURFACE[name]
  value = getattr(importlib.import_module(module), attr)
  globals()[name] = value  # looked up once
  return value


def __dir__():
  return sorted(list(globals()) + __all__)
