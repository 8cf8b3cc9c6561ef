"""Re-evaluation: saved champions of a run folder, or a controller from config (`hand`)."""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import runio, train
from mjxevo.batch import Membership
from mjxevo.config import Config
from mjxevo.sim import mjx_rollout, mujoco_cpu


def evaluate_genomes(exp: train.Experiment, genomes: np.ndarray) -> dict:
  """Fitness of each genome (rows) in one batch, with the seconds the (compiled) call took."""
  genomes = jnp.asarray(genomes, jnp.float32)
  if genomes.ndim != 2 or genomes.shape[1] != exp.controller.genome_size:
    raise ValueError(
      f'genomes of shape {genomes.shape}, expected (n, {exp.controller.genome_size})'
    )
  t = time.perf_counter()
  on_cpu = exp.on_host
  if on_cpu:
    out = mujoco_cpu.evaluate(exp.sim, np.asarray(genomes))
  else:
    out = jax.tree.map(np.asarray, jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))(genomes))
  return {
    'backend': 'mujoco' if on_cpu else 'mjx',
    'fitness': out.fitness.tolist(),
    'diverged': out.diverged.tolist(),
    'final_xy': out.final_xy.tolist(),
    'seconds': time.perf_counter() - t,
  }


def evaluate_run(run_dir: Path) -> dict:
  """Re-evaluates each seed's champion in every lane of a batch shaped as in training.

  Episodes are chaotic: MJX's float32 round-off differs between lanes of a vmapped batch
  (vectorized and remainder code paths) and between compiled programs, and contacts amplify
  it. Measured after a 30-generation quick run (20 s episodes): the champion scored 4.78 in
  lane 0 and 4.18–4.78 in the other 63 lanes. So the champion fills its seed's block of the
  seeds × population batch, cut into training's ``run.eval_chunks``, and its result is read
  at its own lane (champions.npz ``lanes``, EvoState.champion_lane): the population index
  at which it scored its saved fitness. That is not always robot 0, the elite: a champion
  is found at any lane and, as the elite, replaces its saved score only by beating it.
  A run of a batch (batch.py) is re-evaluated in its batch: the other runs' blocks filled
  with copies of its champions too (:func:`in_training_batch`). Every generation evaluates
  the same chunks, so this reproduces the saved fitness of a run trained on one device
  exactly (a sharded run's only where it equals one: tests/test_distributed.py); the spread
  over all lanes says how much of it is round-off luck. A champions.npz written before
  lanes were kept reads as lane 0 and may not reproduce. CPU MuJoCo steps each robot alone:
  one lane per champion.
  """
  cfg, membership = runio.read_run(run_dir)
  exp = train.make_experiment(cfg)
  p = cfg.evolution.population
  champs = runio.load_champions(run_dir, exp.controller.genome_size, p)
  genomes = champs['genomes']
  lanes = 1 if exp.on_host else p
  at = np.zeros(len(genomes), int) if exp.on_host else champs['lanes']
  if exp.on_host:
    res = evaluate_genomes(exp, genomes)
  else:
    res = in_training_batch(cfg, membership, exp, genomes)

  def at_lane(x, *shape):  # each champion's outcome at its own lane
    return np.asarray(x).reshape(len(genomes), lanes, *shape)[np.arange(len(genomes)), at]

  fit = np.asarray(res['fitness']).reshape(len(genomes), lanes)
  res = {
    **res,
    'fitness': at_lane(fit).tolist(),
    'diverged': at_lane(res['diverged']).tolist(),
    'final_xy': at_lane(res['final_xy'], 2).tolist(),
    'champion_lane': champs['lanes'].tolist(),
    'lanes': lanes,
    'lane_fitness_min': fit.min(1).tolist(),
    'lane_fitness_mean': fit.mean(1).tolist(),
    'lane_fitness_max': fit.max(1).tolist(),
  }
  return {
    'run_dir': str(run_dir),
    'experiment': cfg.experiment,
    'controller': cfg.controller.kind,
    'generation': int(champs['generation']),
    'seeds': champs['seeds'].tolist(),
    'saved_fitness': champs['fitness'].tolist(),
    **res,
  }


def in_training_batch(
  cfg: Config, membership: Membership | None, exp: train.Experiment, champions: np.ndarray
) -> dict:
  """The (seeds, G) ``champions`` of the run ``cfg`` (``exp``), each in every lane of its
  seed's block of the batch the run trained in (``membership``; None: the run alone), the
  other runs' blocks filled with copies of them too, in the batch's genome space
  (batch.host), evaluated as training evaluates it (train.evaluate_runs); the fitness,
  divergence and final position of this run's seeds × population robots, flat."""
  cfgs = batch_lib.layouts(cfg, membership)
  mine = membership.index if membership is not None else 0
  host_cfg = batch_lib.host(cfgs)
  host = exp if host_cfg.controller.kind == cfg.controller.kind else train.make_experiment(host_cfg)
  wide = np.asarray(train.to_host(exp.controller.layout, host, jnp.asarray(champions)))
  pops = []
  for j, c in enumerate(cfgs):
    s, p = len(c.run.seeds), c.evolution.population
    rows = wide if j == mine else wide[np.arange(s) % len(wide)]
    pops.append(np.repeat(rows[:, None], p, axis=1))
  t = time.perf_counter()
  out = jax.jit(lambda *x: train.evaluate_runs(host, cfgs, x)[mine])(*pops)
  out = jax.tree.map(np.asarray, out)
  n = len(champions) * cfg.evolution.population
  return {
    'backend': 'mjx',
    'fitness': out.fitness.reshape(n).tolist(),
    'diverged': out.diverged.reshape(n).tolist(),
    'final_xy': out.final_xy.reshape(n, 2).tolist(),
    'seconds': time.perf_counter() - t,
  }


def evaluate_config(cfg: Config) -> dict:
  """Evaluates the configured controller: the hand-designed one, or random genomes."""
  exp = train.make_experiment(cfg)
  if cfg.controller.kind == 'hand':
    genomes = np.zeros((1, 0), np.float32)
  else:
    key = jax.random.PRNGKey(cfg.run.seeds[0])
    genomes = np.asarray(exp.controller.init(key, cfg.evolution.population))
  return {
    'experiment': cfg.experiment,
    'controller': cfg.controller.kind,
    **evaluate_genomes(exp, genomes),
  }
