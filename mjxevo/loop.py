"""The run loop: compile once, call the compiled generations, write what they return.

Compile time is measured and reported apart from run time. After every call the metrics
are appended to ``metrics.jsonl`` and the champions replaced atomically, so a run that
dies loses at most the call in flight.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import numpy as np

from mjxevo import runio, train
from mjxevo.config import Config


def _rows(cfg: Config, start: int, m: dict, seconds: float, robot_steps: float):
  seeds = cfg.run.seeds
  n_gen = m['best'].shape[1]
  per_gen = seconds / n_gen
  for g in range(n_gen):
    for si, seed in enumerate(seeds):
      yield {
          'generation': start + g,
          'seed': int(seed),
          'best': float(m['best'][si, g]),
          'champion': float(m['champion_fitness'][si, g]),
          'mean': float(m['mean'][si, g]),
          'std': float(m['std'][si, g]),
          'diverged': int(m['diverged'][si, g]),
          'seconds': per_gen,
          'steps_per_s': robot_steps / seconds,
      }


def _progress(cfg: Config, total: int):
  if not cfg.run.progress:
    return None
  from tqdm import tqdm
  return tqdm(total=total, unit='gen', file=sys.stderr, dynamic_ncols=True)


def _tensorboard(cfg: Config, run_dir: Path):
  if not cfg.run.tensorboard:
    return None
  from tensorboardX import SummaryWriter
  return SummaryWriter(str(run_dir / 'tensorboard'))


def run(cfg: Config, run_dir: Path, log=print) -> dict:
  """Evolves ``cfg.run.seeds`` populations for ``cfg.evolution.generations`` generations."""
  train.check_trainable(cfg)
  run_dir = Path(run_dir)
  run_dir.mkdir(parents=True, exist_ok=True)
  exp = train.make_experiment(cfg)
  runio.write_config(run_dir, cfg, exp.spec.xml)
  (run_dir / 'metrics.jsonl').write_text('')
  state = train.init_states(exp)
  total = cfg.evolution.generations
  per_call = min(cfg.run.generations_per_call, total)
  log(f'mjxevo: {cfg.experiment} / {cfg.controller.kind}: genome {exp.controller.genome_size} '
      f'floats, {len(cfg.run.seeds)} seeds × {cfg.evolution.population} robots, '
      f'{cfg.sim.steps} steps, on {jax.default_backend()} → {run_dir}')
  compiled = {}

  def get(n):
    if n not in compiled:
      compiled[n], secs = train.compile_step(exp, state, n)
      log(f'mjxevo: compiled {n} generation(s) per call in {secs:.1f} s')
    return compiled[n]

  bar, tb = _progress(cfg, total), _tensorboard(cfg, run_dir)
  done, t_run, history = 0, 0.0, []
  robot_steps = len(cfg.run.seeds) * cfg.evolution.population * cfg.sim.steps
  try:
    while done < total:
      n = min(per_call, total - done)
      res = train.run_call(get(n), state)
      state = res.state
      rows = list(_rows(cfg, done, res.metrics, res.seconds, robot_steps * n))
      runio.append_metrics(run_dir, rows)
      runio.save_champions(run_dir, cfg.run.seeds, np.asarray(state.champion),
                           np.asarray(state.champion_fitness), done + n)
      done += n
      t_run += res.seconds
      best = float(np.max(res.metrics['champion_fitness'][:, -1]))
      history.append(best)
      if bar is not None:
        bar.update(n)
        bar.set_postfix(best=f'{best:.3f}', steps_s=f'{robot_steps * n / res.seconds:.3g}')
      if tb is not None:
        for r in rows:
          for k in ('best', 'mean', 'std', 'diverged', 'champion'):
            tb.add_scalar(f'seed{r["seed"]}/{k}', r[k], r['generation'])
  finally:
    if bar is not None:
      bar.close()
    if tb is not None:
      tb.close()
  summary = {
      'run_dir': str(run_dir),
      'generations': total,
      'champion_fitness': [float(x) for x in np.asarray(state.champion_fitness)],
      'seconds_per_generation': t_run / max(total, 1),
      'robot_steps_per_s': robot_steps * total / max(t_run, 1e-9),
  }
  log(f'mjxevo: done: champions {np.round(summary["champion_fitness"], 3).tolist()}; '
      f'{summary["seconds_per_generation"]:.2f} s/generation, '
      f'{summary["robot_steps_per_s"]:.3g} robot-steps/s')
  return summary
