"""Where a run begins: afresh in an unused folder, or at its newest checkpoint (run.resume),
checked before anything is built or written; then its state restored and its folder brought
in line with that state. The run loop (loop.py) calls these, every process alike.

A resumed run's saved config may differ from the new one only in config.RESUME_FREE keys,
and a run of a batch (batch.py) resumes only with its batch, all of its runs at the newest
generation every one of them has saved.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjxevo import checkpoint, distributed, runio, train
from mjxevo import config as config_lib
from mjxevo.batch import Membership
from mjxevo.config import Config
from mjxevo.runio import RunError


class Start(NamedTuple):
  generation: int
  checkpoint: checkpoint.Checkpoint | None


def _describe(diff: list[str], saved: Config, new: Config) -> str:
  a, b = config_lib.flatten(saved), config_lib.flatten(new)
  shown = [
    f'{k} {config_lib.short_repr(a.get(k), 24)} → {config_lib.short_repr(b.get(k), 24)}'
    for k in diff[:4]
  ]
  more = f' and {len(diff) - 4} more' if len(diff) > 4 else ''
  return '; '.join(shown) + more


def _refuse_used(run_dir: Path):
  """A fresh run refuses a folder that already holds one (it would overwrite it)."""
  held = runio.holds_run(run_dir)
  if held:
    m = runio.membership(run_dir)
    again = m.root_of(run_dir) if m is not None else run_dir
    raise RunError(
      f'{run_dir} already holds a run ({held}); continue it with resume=true '
      f'(mjxevo resume {again}) or choose another hydra.run.dir'
    )


def _names(m: Membership) -> str:
  dirs = [x.dir for x in m.members]
  return ', '.join(dirs[:3]) + (f' and {len(dirs) - 3} more' if len(dirs) > 3 else '')


def _check_batch(run_dir: Path, saved: Membership | None, new: Membership | None):
  """A run resumes only in the batch it was trained in (alone: alone)."""
  if saved == new:
    return
  if new is None:
    raise RunError(
      f'{run_dir} is {saved.describe()} trained together; resume the batch: '
      f'mjxevo resume {saved.root_of(run_dir)}'
    )
  if saved is None:
    raise RunError(
      f'cannot resume {run_dir} in a batch: it was trained alone; resume it '
      f'alone (mjxevo resume {run_dir})'
    )
  raise RunError(
    f'cannot resume {run_dir}: it is {saved.describe()} ({_names(saved)}), not of '
    f'this batch of {len(new.members)} ({_names(new)}); resume it with the batch '
    'it was trained in'
  )


def plan_start(cfg: Config, run_dir: Path, membership: Membership | None = None) -> Start:
  """Where the run begins, checked before anything is built or written.

  A fresh run refuses a folder that already holds one (it would overwrite it). A resumed
  run starts at its newest checkpoint, or at 0 if it died before the first one; its saved
  config must differ from ``cfg`` only in config.RESUME_FREE keys, and it must be resumed in
  the batch it was trained in (``membership``: this run's record of it; None: alone).
  """
  if not cfg.run.resume:
    _refuse_used(run_dir)
    return Start(0, None)
  ckpt = checkpoint.latest(run_dir)
  if ckpt is not None:
    saved, was = runio.run_from_doc(
      ckpt.meta['run'], ckpt.path / 'meta.json', formats=(runio.FORMAT_VERSION,)
    )
  elif (run_dir / 'config.json').exists():
    saved, was = runio.read_run(run_dir, formats=(runio.FORMAT_VERSION,))
  else:
    held = runio.holds_run(run_dir)
    if held:  # the root of a batch, resumed as one run
      raise RunError(
        f'cannot resume {run_dir} as a {cfg.controller.kind} run: it holds a '
        f'batch of runs ({held}); resume them together: mjxevo resume {run_dir}'
      )
    saved = was = None  # killed before it wrote anything: start it afresh
  if saved is not None:
    _check_batch(run_dir, was, membership)
    diff = config_lib.resume_conflicts(saved, cfg)
    if diff:
      raise RunError(
        f'cannot resume {run_dir}: the config differs in {", ".join(diff)} '
        f'({_describe(diff, saved, cfg)}); only '
        f'{", ".join(sorted(config_lib.RESUME_FREE - {"run.resume"}))} may change'
      )
  start = ckpt.generation if ckpt is not None else 0
  if start > cfg.evolution.generations:
    raise RunError(
      f'cannot resume {run_dir}: its checkpoint is at generation {start}, past '
      f'generations={cfg.evolution.generations}; ask for at least {start}'
    )
  return Start(start, ckpt)


def check_root(root: Path):
  """A batch's root folder holds its runs' folders, not a run of its own."""
  own = [n for n in ('config.json', checkpoint.DIRNAME, runio.METRICS) if (root / n).exists()]
  if own:
    raise RunError(
      f'{root} holds a run of its own ({own[0]}); a batch of runs needs a folder of its own'
    )


def plan(runs: list[tuple[Config, Path]], memberships: list, log) -> list[Start]:
  """Where each run of a batch begins: the newest generation all of them have saved.

  The runs' checkpoints are written one after the other, so a batch killed between two
  leaves some a checkpoint ahead; they go back to the others' (each run of a batch keeps at
  least two checkpoints, so it still holds it) and the newer one is discarded in open_folder.
  """
  begins = [plan_start(c, d, m) for (c, d), m in zip(runs, memberships)]
  g = min(b.generation for b in begins)
  out = []
  for (c, d), b in zip(runs, begins):
    if b.generation > g:
      ckpt = checkpoint.latest(d, g) if g else None
      if g and ckpt is None:
        raise RunError(
          f'cannot resume {d}: it is saved at generation {b.generation} but no '
          f'longer at {g}, where another run of its batch is; the runs cannot be '
          'brought to one generation'
        )
      log(
        f'mjxevo: {d.name} was saved at generation {b.generation}, another run of its batch '
        f"at {g} (killed between the two): all resume at {g}, {d.name}'s newer checkpoint "
        'is discarded'
      )
      b = Start(g, ckpt)
    out.append(b)
  return out


def restore(exp: train.Experiment, begin: Start):
  """The state to start from: fresh, or the checkpoint's (digests and shapes checked).
  Every process reads it; nothing is written."""
  state = train.init_states(exp)
  if begin.checkpoint is not None:
    state = checkpoint.restore(begin.checkpoint, state)
  return state


def open_folder(
  cfg: Config,
  run_dir: Path,
  exp: train.Experiment,
  begin: Start,
  state,
  writer: bool,
  membership: Membership | None,
):
  """The metrics log, the folder brought in line with the ``state`` restored for ``begin``.

  The metrics prefix is checked before the first byte is changed (the checkpoint was in
  restore), so a refused resume leaves the folder as it was. Only the writer (process 0)
  touches the folder and keeps the log; the others get None.
  """
  if not writer:
    return None
  metrics = runio.MetricsLog(run_dir)
  if begin.checkpoint is not None:
    metrics.resume(begin.checkpoint.meta['metrics'], begin.generation)
  else:
    metrics.start()
  if cfg.run.resume:  # a run of a batch saved once more than another (plan)
    checkpoint.discard_after(run_dir, begin.generation)
  runio.write_config(run_dir, cfg, exp.spec.xml, membership)
  if begin.checkpoint is not None:  # champions.npz may be ahead of the checkpoint
    runio.save_champions(
      run_dir,
      cfg.run.seeds,
      np.asarray(state.champion),
      np.asarray(state.champion_fitness),
      begin.generation,
      np.asarray(state.champion_lane),
    )
  return metrics


def verify_logs(runs: list[tuple[Config, Path]], begins: list[Start]):
  """Each run's metrics prefix checked (as open_folder does) before any folder is changed."""
  for (c, d), b in zip(runs, begins):
    if b.checkpoint is not None:
      runio.MetricsLog(d).verify(b.checkpoint.meta['metrics'], b.generation)


def check_same_start(begin: Start, run_dir: Path):
  """Every process must resume from the same checkpoint: one run folder that all can see."""
  seen = distributed.agree([begin.generation, begin.checkpoint is not None])
  if (seen != seen[0]).any():
    views = ', '.join(
      f'process {i}: generation {g}' + ('' if c else ' (no checkpoint)')
      for i, (g, c) in enumerate(seen.tolist())
    )
    raise RunError(
      f'the processes see different checkpoints in {run_dir} ({views}); the run '
      'folder must be one folder that every host shares'
    )
