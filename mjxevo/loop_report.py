"""What a run reports as its generations go (loop.py): each generation's metrics.jsonl rows
per seed, a progress bar or a log line every ``run.log_every`` generations, and TensorBoard
scalars beside each run's folder when ``run.tensorboard`` is on."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mjxevo.config import Config


def champion_or_none(x) -> float | None:
  """A seed's champion fitness, or None while it has none: every robot so far diverged,
  and a diverged robot is never the champion (strategies/champion.py); None is JSON's null,
  where -inf would make metrics.jsonl invalid JSON."""
  x = float(x)
  return x if np.isfinite(x) else None


def metrics_rows(cfg: Config, start: int, m: dict, seconds: float, robot_steps: float):
  """metrics.jsonl's rows of one call from generation ``start``: per generation of the
  call's metrics ``m`` and per seed, its scores, the call's ``seconds`` shared among its
  generations and its ``robot_steps`` per second."""
  seeds = cfg.run.seeds
  n_gen = m['best'].shape[1]
  per_gen = seconds / n_gen
  for g in range(n_gen):
    for si, seed in enumerate(seeds):
      yield {
        'generation': start + g,
        'seed': int(seed),
        'best': float(m['best'][si, g]),
        'champion': champion_or_none(m['champion_fitness'][si, g]),
        'mean': float(m['mean'][si, g]),
        'std': float(m['std'][si, g]),
        'diverged': int(m['diverged'][si, g]),
        'seconds': per_gen,
        'steps_per_s': robot_steps / seconds,
      }


def progress_bar(cfg: Config, total: int, start: int):
  """The run's progress bar (progress.py) on stderr at ``start`` of ``total``, or None."""
  if not cfg.run.progress:
    return None
  from mjxevo import progress

  return progress.bar(total=total, initial=start, unit='gen', stream=sys.stderr)


def tensorboard(cfg: Config, run_dir: Path, start: int):
  """A TensorBoard writer into ``run_dir``/tensorboard, or None unless run.tensorboard."""
  if not cfg.run.tensorboard:
    return None
  from tensorboardX import SummaryWriter

  # purge_step: a resumed run drops the events the checkpoint does not cover, as it does
  # with metrics.jsonl, so the curves have no doubled stretch.
  return SummaryWriter(str(run_dir / 'tensorboard'), purge_step=start or None)


class Reporter:
  """Progress bar, or a log line every run.log_every generations; TensorBoard if asked.

  ``runs``: (cfg, run folder) of each run the call advances; ``labels``: their names in the
  log (a run alone: none).
  """

  def __init__(
    self, cfg: Config, runs: list[tuple[Config, Path]], labels: list[str], start: int, log
  ):
    self.cfg, self.log, total = cfg, log, cfg.evolution.generations
    self.labels = labels
    self.bar = progress_bar(cfg, total, start)
    self.tbs = [tensorboard(cfg, d, start) for _, d in runs]

  def __call__(self, prev: int, done: int, rows: list[list[dict]], steps_per_s: float):
    bests = []
    for label, rs in zip(self.labels, rows):
      found = [r['champion'] for r in rs if r['champion'] is not None]
      bests.append(
        (label + ' ' if label else '') + ('none yet' if not found else f'{max(found):.4f}')
      )
    best = ', '.join(bests)
    diverged = sum(r['diverged'] for rs in rows for r in rs)
    every, total = self.cfg.run.log_every, self.cfg.evolution.generations
    if self.bar is not None:
      self.bar.update(done - prev)
      self.bar.set_postfix(best=best, steps_s=f'{steps_per_s:.3g}')
    elif done // every > prev // every or done == total:
      self.log(f'mjxevo: generation {done}/{total}: champion {best}, {diverged} diverged')
    for tb, rs in zip(self.tbs, rows):
      if tb is not None:
        for r in rs:
          for k in ('best', 'mean', 'std', 'diverged', 'champion'):
            if r[k] is not None:
              tb.add_scalar(f'seed{r["seed"]}/{k}', r[k], r['generation'])

  def close(self):
    for x in (self.bar, *self.tbs):
      if x is not None:
        x.close()
