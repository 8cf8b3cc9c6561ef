"""The run loop: compile once, call the compiled generations, write what they return.

Compile time is measured and reported apart from run time. After every call the metrics
are appended to ``metrics.jsonl`` and the champions replaced atomically; every
``run.checkpoint_every`` generations (at the first call boundary past each multiple, and at
the end) the whole run state is checkpointed (checkpoint.py) with the length of
metrics.jsonl at that moment.

``run.resume`` continues the run in ``run_dir`` from its newest checkpoint: metrics.jsonl
is cut back to the checkpoint's length and the generations after it run again. The state
holds the PRNG keys and calls keep their boundaries (multiples of generations_per_call), so
the resumed run computes the same numbers as one never stopped: nothing lost, nothing
doubled. A config that would compute other numbers is refused (config.resume_conflicts).

One loop for one run or many: :func:`run_batch` trains the runs of a batch (batch.py) in one
compiled generation, each in its own ordinary run folder, checkpointed together and resumed
together; :func:`run` is a batch of one (or controller=pair's batch of two).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import NamedTuple, Sequence

import jax
import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import checkpoint, distributed, runio, train
from mjxevo import config as config_lib
from mjxevo.batch import Membership
from mjxevo.config import Config, ConfigError
from mjxevo.runio import RunError, WriteError


def _champion(x) -> float | None:
  """A seed's champion fitness, or None while it has none: every robot so far diverged,
  and a diverged robot is never the champion (strategies/champion.py); None is JSON's null,
  where -inf would make metrics.jsonl invalid JSON."""
  x = float(x)
  return x if np.isfinite(x) else None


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
        'champion': _champion(m['champion_fitness'][si, g]),
        'mean': float(m['mean'][si, g]),
        'std': float(m['std'][si, g]),
        'diverged': int(m['diverged'][si, g]),
        'seconds': per_gen,
        'steps_per_s': robot_steps / seconds,
      }


def _progress(cfg: Config, total: int, start: int):
  if not cfg.run.progress:
    return None
  from mjxevo import progress

  return progress.bar(total=total, initial=start, unit='gen', stream=sys.stderr)


def _tensorboard(cfg: Config, run_dir: Path, start: int):
  if not cfg.run.tensorboard:
    return None
  from tensorboardX import SummaryWriter

  # purge_step: a resumed run drops the events the checkpoint does not cover, as it does
  # with metrics.jsonl, so the curves have no doubled stretch.
  return SummaryWriter(str(run_dir / 'tensorboard'), purge_step=start or None)


# ---------------------------------------------------------------------------- resume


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


def _check_root(root: Path):
  """A batch's root folder holds its runs' folders, not a run of its own."""
  own = [n for n in ('config.json', checkpoint.DIRNAME, runio.METRICS) if (root / n).exists()]
  if own:
    raise RunError(
      f'{root} holds a run of its own ({own[0]}); a batch of runs needs a folder of its own'
    )


def _plan(runs: list[tuple[Config, Path]], memberships: list, log) -> list[Start]:
  """Where each run of a batch begins: the newest generation all of them have saved.

  The runs' checkpoints are written one after the other, so a batch killed between two
  leaves some a checkpoint ahead; they go back to the others' (each run of a batch keeps at
  least two checkpoints, so it still holds it) and the newer one is discarded in _open.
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


# ---------------------------------------------------------------------------- the loop


def _due(prev: int, done: int, every: int, total: int) -> bool:
  """Checkpoint after a call that reached or passed a multiple of ``every``, and at the end."""
  return done // every > prev // every or done == total


def _restore(exp: train.Experiment, begin: Start):
  """The state to start from: fresh, or the checkpoint's (digests and shapes checked).
  Every process reads it; nothing is written."""
  state = train.init_states(exp)
  if begin.checkpoint is not None:
    state = checkpoint.restore(begin.checkpoint, state)
  return state


def _open(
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
  _restore), so a refused resume leaves the folder as it was. Only the writer (process 0)
  touches the folder and keeps the log; the others get None.
  """
  if not writer:
    return None
  metrics = runio.MetricsLog(run_dir)
  if begin.checkpoint is not None:
    metrics.resume(begin.checkpoint.meta['metrics'], begin.generation)
  else:
    metrics.start()
  if cfg.run.resume:  # a run of a batch saved once more than another (_plan)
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


def _verify_logs(runs: list[tuple[Config, Path]], begins: list[Start]):
  """Each run's metrics prefix checked (as _open does) before any folder is changed."""
  for (c, d), b in zip(runs, begins):
    if b.checkpoint is not None:
      runio.MetricsLog(d).verify(b.checkpoint.meta['metrics'], b.generation)


def _together(what: str, fn, *args):
  """``fn(*args)`` on every process; a user error on any of them stops them all.

  Without this, a process that refuses (a checkpoint it cannot read, a full disk on the
  writer) would exit while the others wait in their next collective until JAX's heartbeat
  gives up. In a single process it is a plain call.
  """
  try:
    out, err = fn(*args), None
  except (config_lib.ConfigError, RunError) as e:
    out, err = None, e
  failed = distributed.agree([err is not None])[:, 0]
  if err is not None:
    raise err
  if failed.any():
    k = int(np.flatnonzero(failed)[0])
    raise RunError(
      f'process {k} of {len(failed)} stopped while {what} (its own output says '
      'why); this process stops with it'
    )
  return out


def _check_same_start(begin: Start, run_dir: Path):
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


def _prepare_folder(run_dir: Path) -> Path:
  run_dir = runio.ensure_dir(run_dir)
  runio.clean_temporaries(run_dir)
  checkpoint.clean(run_dir)
  return run_dir


class _Reporter:
  """Progress bar, or a log line every run.log_every generations; TensorBoard if asked.

  ``runs``: (cfg, run folder) of each run the call advances; ``labels``: their names in the
  log (a run alone: none).
  """

  def __init__(
    self, cfg: Config, runs: list[tuple[Config, Path]], labels: list[str], start: int, log
  ):
    self.cfg, self.log, total = cfg, log, cfg.evolution.generations
    self.labels = labels
    self.bar = _progress(cfg, total, start)
    self.tbs = [_tensorboard(cfg, d, start) for _, d in runs]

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


def run(cfg: Config, run_dir: Path, log=print, stop=None, on_saved=None) -> dict:
  """Evolves ``cfg.run.seeds`` populations for ``cfg.evolution.generations`` generations in
  the run folder ``run_dir``: :func:`run_batch` of this one run. ``controller=pair`` is the
  batch of the modular and the non-modular controller (batch.expand), each in its own run
  folder under ``run_dir``; the summary then has one per run.
  """
  run_dir = Path(run_dir)
  if cfg.controller.paired:
    m = runio.membership(run_dir)
    if cfg.run.resume and m is not None:
      raise RunError(
        f'{run_dir} is {m.describe()} trained together; resume the batch: '
        f'mjxevo resume {m.root_of(run_dir)}'
      )
    raise ConfigError(
      'controller.paired=true marks the runs of a batch (mjxevo sets it); train '
      'them as one (hydra/launcher=batched, controller=pair), or leave '
      'controller.paired false'
    )
  runs, root = batch_lib.expand(cfg, run_dir)
  return run_batch(runs, root, log=log, stop=stop, on_saved=on_saved)


def _root_of(dirs: list[Path], root: Path | None) -> Path:
  """The batch's root folder: ``root``, or the folder its runs' folders share."""
  dirs = [Path(os.path.abspath(d)) for d in dirs]
  root = Path(os.path.abspath(root if root is not None else os.path.commonpath(dirs)))
  if len(set(dirs)) < len(dirs) or any(root == d or root not in d.parents for d in dirs):
    raise ConfigError(
      f'the runs of a batch need folders of their own inside its root {root}: '
      + ', '.join(map(str, dirs))
    )
  return root


def run_batch(
  runs: Sequence[tuple[Config, Path]], root: Path | None = None, log=print, stop=None, on_saved=None
) -> dict:
  """Evolves every run ``(cfg, run folder)`` of a batch (batch.py) in one compiled
  generation: each run's ``run.seeds`` populations for ``evolution.generations``
  generations, each into its own ordinary run folder, and returns its summary (a batch of
  several: {'run_dir': root, 'runs': [each run's summary], ...}). ``root`` (default: the
  folder the runs' folders share) is the batch's folder: `mjxevo resume ROOT` resumes the
  batch. One run is a batch of one, an ordinary run.

  ``stop(done, call_seconds) -> bool``, if given, is asked after every call but the last
  (``done``: generations completed; ``call_seconds``: what that call took): True ends the
  run there, at a checkpoint written at once, so that a later resume continues it (a time
  budget: study.py; over several processes it must answer alike on all).
  ``on_saved(done)``, if given, is called on the writer after each call's metrics and
  champions are written and before its checkpoints, so that a checkpoint of generation
  ``done`` implies it returned (study.py keeps the champions of chosen generations).
  Neither changes what the generations compute.

  In a distributed run (distributed.py; a run alone) every process calls this alike: each
  steps its shard of the state, all of them read the checkpoint to resume from, and only
  process 0 writes the run folder and logs.
  """
  if not runs:
    raise ValueError('run_batch: no runs')
  cfgs, dirs = [c for c, _ in runs], [Path(d) for _, d in runs]
  for c in cfgs:
    train.check_trainable(c)
  several = len(cfgs) > 1
  if several:
    batch_lib.check(cfgs)
    root = _root_of(dirs, root)
    if jax.process_count() > 1:
      raise ConfigError(
        f'a batch of runs trains in one process on one device, not over '
        f'{jax.process_count()} processes; train its runs apart'
      )
  cfgs = batch_lib.mark(cfgs)
  cfg, u = cfgs[0], cfgs[0].run
  distributed.check_run(u.devices, cfg.sim.backend)
  writer, processes = distributed.is_writer(), jax.process_count()
  if not writer:  # one voice: the other processes neither log nor draw progress bars
    log = _quiet
    cfgs = [
      c.replace(run=dataclasses.replace(c.run, progress=False, tensorboard=False)) for c in cfgs
    ]
    cfg = cfgs[0]

  def prepare():
    r = _prepare_folder(root) if several else None
    if several:
      _check_root(r)
    return r, [_prepare_folder(d) for d in dirs]

  if writer:
    root, dirs = _together('preparing the run folder', prepare)
  else:
    _together('preparing the run folder', lambda: None)
  runs = list(zip(cfgs, dirs))
  where_to = root if several else dirs[0]
  memberships = batch_lib.memberships(cfgs, dirs, root) if several else [None]
  labels = [Path(m.members[m.index].dir).name for m in memberships] if several else ['']
  begins = _together('checking the run folder', _plan, runs, memberships, log)
  for b, d in zip(begins, dirs):
    _check_same_start(b, d)
  begin = begins[0]
  exps = [train.make_experiment(c) for c in cfgs]
  host_cfg = batch_lib.host(cfgs)
  host = next(
    (e for e in exps if e.cfg.controller.kind == host_cfg.controller.kind), None
  ) or train.make_experiment(host_cfg)
  states = [_together('reading the checkpoint', _restore, e, b) for e, b in zip(exps, begins)]
  for d, b in zip(dirs, begins):
    if b.checkpoint is not None and 'champion_lane' in checkpoint.predates(b.checkpoint):
      log(
        f'mjxevo: {d}: the checkpoint of generation {b.generation} predates champion lanes; '
        'its champions are taken as scored at robot 0, so `mjxevo eval` may not reproduce '
        'their saved fitness exactly until each is beaten'
      )
  # every run's log read and checked before any folder is changed
  _together('checking the run folder', _verify_logs, runs, begins)
  logs = [
    _together('opening the run folder', _open, c, d, e, b, st, writer, m)
    for (c, d), e, b, st, m in zip(runs, exps, begins, states, memberships)
  ]
  state = tuple(states)
  total = cfg.evolution.generations
  if u.devices != 'one':  # jit follows the data: the compiled generation runs partitioned
    state = (distributed.place(state[0], distributed.make_mesh(u.devices), u.shard),)
  per_call = min(u.generations_per_call, total)
  where = (
    'new run'
    if not u.resume
    else f'resuming at generation {begin.generation}'
    if begin.checkpoint
    else 'resume: no checkpoint yet, starting at generation 0'
  )
  on = jax.default_backend() + (
    f' ({processes} processes, {jax.device_count()} devices)' if processes > 1 else ''
  )
  genomes = list(
    dict.fromkeys(
      f'{e.cfg.controller.kind}: genome {e.controller.genome_size} floats' for e in exps
    )
  )
  if several:
    robots = sum(len(c.run.seeds) * c.evolution.population for c in cfgs)
    what = f'a batch of {len(cfgs)} runs ({", ".join(genomes)}), {robots} robots in all'
  else:
    what = f'{genomes[0]}, {len(u.seeds)} seeds × {cfg.evolution.population} robots'
  log(f'mjxevo: {cfg.experiment} / {what}, {cfg.sim.steps} steps, on {on} → {where_to} ({where})')
  compiled, compile_s = {}, [0.0]

  def get(n):
    if n not in compiled:
      compiled[n], secs = train.compile_step(tuple(exps), state, n, host)
      compile_s[0] += secs
      log(f'mjxevo: compiled {n} generation(s) per call in {secs:.1f} s')
    return compiled[n]

  # The runs of a batch keep two checkpoints each at least, so that one saved once more than
  # another before a crash still holds the other's generation (_plan).
  keep = max(u.keep_checkpoints, 2) if several else u.keep_checkpoints

  def write(done, n, rows, champions, host_states):
    if not writer:
      return False
    for m, r in zip(logs, rows):
      m.append(r)
    for (c, d), (champion, champion_fitness, lane) in zip(runs, champions):
      runio.save_champions(
        d,
        c.run.seeds,
        np.asarray(champion),
        np.asarray(champion_fitness),
        done + n,
        np.asarray(lane),
      )
    if on_saved is not None:  # before the checkpoint: one at done + n implies it ran
      on_saved(done + n)
    if host_states is not None:
      for (c, d), m, st, ms in zip(runs, logs, host_states, memberships):
        checkpoint.save(
          d,
          st,
          generation=done + n,
          config_doc=runio.config_doc(c, ms),
          metrics=m.position(),
          keep=keep,
        )
    return True

  done = saved_at = begin.generation
  report, t_run = _Reporter(cfg, runs, labels, done, log), 0.0
  robot_steps = sum(len(c.run.seeds) * c.evolution.population for c in cfgs) * cfg.sim.steps
  try:
    while done < total:
      n = min(per_call - done % per_call, total - done)  # calls keep their boundaries
      res = train.run_call(get(n), state)
      state = res.state
      rows = [
        list(_rows(c, done, m, res.seconds, robot_steps * n)) for c, m in zip(cfgs, res.metrics)
      ]
      stopping = stop is not None and done + n < total and bool(stop(done + n, res.seconds))
      due = _due(done, done + n, u.checkpoint_every, total) or stopping
      # Collectives over processes (no-ops in one): every process gathers, one writes.
      champions = [
        distributed.gather((st.champion, st.champion_fitness, st.champion_lane)) for st in state
      ]
      host_states = [distributed.gather(st) for st in state] if due else None
      _together(f'writing generation {done + n}', write, done, n, rows, champions, host_states)
      prev, done = done, done + n
      if due:
        saved_at = done
      t_run += res.seconds
      report(prev, done, rows, robot_steps * n / res.seconds)
      if stopping:
        log(f'mjxevo: stopped at generation {done} (checkpoint written); resume to continue')
        break
  except WriteError as e:
    safe = (
      f'the checkpoint of generation {saved_at} is intact'
      if saved_at
      else 'no checkpoint was written yet'
    )
    raise WriteError(
      f'{e}; {safe}: free space or fix the folder, then resume (mjxevo resume {where_to})'
    ) from None
  finally:
    report.close()
  summaries = [
    _summary(
      c, d, label, distributed.gather(st.champion_fitness), begin, done, t_run, log, robot_steps
    )
    for (c, d), label, st in zip(runs, labels, state)
  ]
  for x in summaries:
    x['compile_s'] = compile_s[0]
  if not several:
    return summaries[0]
  return {
    'run_dir': str(root),
    'runs': summaries,
    'generations': total,
    'reached': done,
    'compile_s': compile_s[0],
    'seconds_per_generation': summaries[0]['seconds_per_generation'],
    'robot_steps_per_s': summaries[0]['robot_steps_per_s'],
  }


def _quiet(*_):
  pass


def _summary(
  cfg: Config,
  run_dir: Path,
  label: str,
  champion_fitness,
  begin: Start,
  done: int,
  t_run: float,
  log,
  robot_steps: float,
) -> dict:
  """``robot_steps``: a generation's, of everything the calls stepped (a batch: all its
  runs); ``done``: the generations completed when the run ended (stopped early: fewer than
  asked)."""
  total = cfg.evolution.generations
  ran = done - begin.generation
  summary = {
    'run_dir': str(run_dir),
    'generations': total,
    'reached': done,
    'resumed_from': begin.generation if cfg.run.resume else None,
    'champion_fitness': [_champion(x) for x in np.asarray(champion_fitness)],
    'seconds_per_generation': t_run / max(ran, 1),
    'robot_steps_per_s': robot_steps * ran / max(t_run, 1e-9),
  }
  shown = [None if x is None else round(x, 3) for x in summary['champion_fitness']]
  log(
    f'mjxevo: done: {label + " " if label else ""}champions {shown}; '
    f'{summary["seconds_per_generation"]:.2f} s/generation, '
    f'{summary["robot_steps_per_s"]:.3g} robot-steps/s'
  )
  return summary
