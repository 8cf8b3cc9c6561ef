"""Re-evaluation: saved champions of a run folder, or a controller from config (`hand`)."""
from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import runio, train
from mjxevo.config import Config
from mjxevo.sim import mjx_rollout, mujoco_cpu


def evaluate_genomes(exp: train.Experiment, genomes: np.ndarray) -> dict:
  """Fitness of each genome (rows), with the seconds the (compiled) call took."""
  genomes = jnp.asarray(genomes, jnp.float32)
  if genomes.ndim != 2 or genomes.shape[1] != exp.controller.genome_size:
    raise ValueError(f'genomes of shape {genomes.shape}, expected (n, {exp.controller.genome_size})')
  t = time.perf_counter()
  on_cpu = isinstance(exp.sim, mujoco_cpu.CpuSimulator)  # sim.backend=mujoco
  if on_cpu:
    out = mujoco_cpu.evaluate(exp.sim, np.asarray(genomes))
  else:
    out = jax.tree.map(np.asarray, jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))(genomes))
  return {'backend': 'mujoco' if on_cpu else 'mjx', 'fitness': out.fitness.tolist(),
          'diverged': out.diverged.tolist(),
          'final_xy': out.final_xy.tolist(), 'seconds': time.perf_counter() - t}


def evaluate_run(run_dir: Path) -> dict:
  cfg = runio.read_config(run_dir)
  exp = train.make_experiment(cfg)
  champs = runio.load_champions(run_dir, exp.controller.genome_size)
  res = evaluate_genomes(exp, champs['genomes'])
  return {
      'run_dir': str(run_dir),
      'experiment': cfg.experiment,
      'controller': cfg.controller.kind,
      'generation': int(champs['generation']),
      'seeds': champs['seeds'].tolist(),
      'saved_fitness': champs['fitness'].tolist(),
      **res,
  }


def evaluate_config(cfg: Config) -> dict:
  """Evaluates the configured controller: the hand-designed one, or random genomes."""
  exp = train.make_experiment(cfg)
  if cfg.controller.kind == 'hand':
    genomes = np.zeros((1, 0), np.float32)
  else:
    key = jax.random.PRNGKey(cfg.run.seeds[0])
    genomes = np.asarray(exp.controller.init(key, cfg.evolution.population))
  return {'experiment': cfg.experiment, 'controller': cfg.controller.kind,
          **evaluate_genomes(exp, genomes)}
