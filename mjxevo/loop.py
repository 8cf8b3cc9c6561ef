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
doubled. A config that would compute other numbers is refused (config.resume_conflicts);
resume.py plans where each run begins and brings its folder in line.

One loop for one run or many: :func:`run_batch` trains the runs of a batch (batch.py) in one
compiled generation, each in its own ordinary run folder, checkpointed together and resumed
together; :func:`run` is a batch of one (or controller=pair's batch of two). What a run
reports as it goes (metrics rows, progress, TensorBoard) is loop_report.py's.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import jax
import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import checkpoint, distributed, loop_report, resume, runio, train
from mjxevo import config as config_lib
from mjxevo.batch import Membership
from mjxevo.config import Config, ConfigError
from mjxevo.runio import RunError, WriteError


def _due(prev: int, done: int, every: int, total: int) -> bool:
  """Checkpoint after a call that reached or passed a multiple of ``every``, and at the end."""
  return done // every > prev // every or done == total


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


def _prepare_folder(run_dir: Path) -> Path:
  run_dir = runio.ensure_dir(run_dir)
  runio.clean_temporaries(run_dir)
  checkpoint.clean(run_dir)
  return run_dir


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
  cfgs, dirs, root, writer, log = _set_up(runs, root, log)
  b, state = _start(cfgs, dirs, root, writer, log)
  _announce(b)
  compiled = _Compiled(b)
  state, done, t_run = _generations(b, state, compiled, stop, on_saved)
  return _finish(b, state, done, t_run, compiled.seconds)


class _Batch(NamedTuple):
  """What the generations of a batch need, settled before the first of them (_start).

  ``runs``: (cfg, run folder) of each run, marked (batch.mark); ``root``: the batch's folder
  (a run alone: None); ``writer``: this process writes the folders and logs (``log``: print,
  or _quiet on the others); ``begin``: where every run starts (they start together);
  ``logs``: each run's MetricsLog (None on the other processes).
  """

  runs: list[tuple[Config, Path]]
  root: Path | None
  writer: bool
  log: Callable
  memberships: list[Membership | None]
  labels: list[str]
  begin: resume.Start
  exps: list[train.Experiment]
  host: train.Experiment
  logs: list[runio.MetricsLog | None]

  @property
  def cfg(self) -> Config:
    return self.runs[0][0]

  @property
  def several(self) -> bool:
    return len(self.runs) > 1

  @property
  def where_to(self) -> Path:
    return self.root if self.several else self.runs[0][1]

  @property
  def robots(self) -> int:
    """The robots one generation evaluates, of every run of the batch."""
    return sum(len(c.run.seeds) * c.evolution.population for c, _ in self.runs)

  @property
  def robot_steps(self) -> int:
    """One generation's robot-steps, of every run of the batch."""
    return self.robots * self.cfg.sim.steps

  @property
  def keep(self) -> int:
    """Checkpoints kept per run. The runs of a batch keep two at least, so that one saved
    once more than another before a crash still holds the other's generation (resume.plan)."""
    return max(self.cfg.run.keep_checkpoints, 2) if self.several else self.cfg.run.keep_checkpoints


def _set_up(runs: Sequence[tuple[Config, Path]], root: Path | None, log):
  """The batch checked, its configs marked and its folders made (run_batch's ``runs``,
  ``root``, ``log``): (cfgs, dirs, root, writer, log), with ``log`` silenced and progress
  bars and TensorBoard turned off on processes other than the writer. Refuses, before any
  folder is touched, a batch that cannot be one (batch.check) or that would span processes.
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
  distributed.check_run(cfgs[0].run.devices, cfgs[0].sim.backend)
  writer = distributed.is_writer()
  if not writer:  # one voice: the other processes neither log nor draw progress bars
    log = _quiet
    cfgs = [
      c.replace(run=dataclasses.replace(c.run, progress=False, tensorboard=False)) for c in cfgs
    ]

  def prepare():
    r = _prepare_folder(root) if several else None
    if several:
      resume.check_root(r)
    return r, [_prepare_folder(d) for d in dirs]

  if writer:
    root, dirs = _together('preparing the run folder', prepare)
  else:
    _together('preparing the run folder', lambda: None)
  return cfgs, dirs, root if several else None, writer, log


def _start(cfgs: list[Config], dirs: list[Path], root: Path | None, writer: bool, log):
  """The batch where it begins (resume.plan: a fresh start, or every run's newest common
  checkpoint) and the tuple of its runs' states there, placed on the run's devices. Every
  check is made, and every run's metrics log verified, before the first folder is changed;
  then the writer brings each folder in line with its state (resume.open_folder)."""
  runs = list(zip(cfgs, dirs))
  several = len(runs) > 1
  memberships = batch_lib.memberships(cfgs, dirs, root) if several else [None]
  labels = [Path(m.members[m.index].dir).name for m in memberships] if several else ['']
  begins = _together('checking the run folder', resume.plan, runs, memberships, log)
  for b, d in zip(begins, dirs):
    resume.check_same_start(b, d)
  exps = [train.make_experiment(c) for c in cfgs]
  host_cfg = batch_lib.host(cfgs)
  host = next(
    (e for e in exps if e.cfg.controller.kind == host_cfg.controller.kind), None
  ) or train.make_experiment(host_cfg)
  states = [_together('reading the checkpoint', resume.restore, e, b) for e, b in zip(exps, begins)]
  for d, b in zip(dirs, begins):
    if b.checkpoint is not None and 'champion_lane' in checkpoint.predates(b.checkpoint):
      log(
        f'mjxevo: {d}: the checkpoint of generation {b.generation} predates champion lanes; '
        'its champions are taken as scored at robot 0, so `mjxevo eval` may not reproduce '
        'their saved fitness exactly until each is beaten'
      )
  # every run's log read and checked before any folder is changed
  _together('checking the run folder', resume.verify_logs, runs, begins)
  logs = [
    _together('opening the run folder', resume.open_folder, c, d, e, b, st, writer, m)
    for (c, d), e, b, st, m in zip(runs, exps, begins, states, memberships)
  ]
  state = tuple(states)
  u = cfgs[0].run
  if u.devices != 'one':  # jit follows the data: the compiled generation runs partitioned
    state = (distributed.place(state[0], distributed.make_mesh(u.devices), u.shard),)
  b = _Batch(runs, root, writer, log, memberships, labels, begins[0], exps, host, logs)
  return b, state


def _announce(b: _Batch):
  """The run's first line: what trains, on what, into which folder, from where."""
  cfg, u, processes = b.cfg, b.cfg.run, jax.process_count()
  where = (
    'new run'
    if not u.resume
    else f'resuming at generation {b.begin.generation}'
    if b.begin.checkpoint
    else 'resume: no checkpoint yet, starting at generation 0'
  )
  on = jax.default_backend() + (
    f' ({processes} processes, {jax.device_count()} devices)' if processes > 1 else ''
  )
  genomes = list(
    dict.fromkeys(
      f'{e.cfg.controller.kind}: genome {e.controller.genome_size} floats' for e in b.exps
    )
  )
  if b.several:
    what = f'a batch of {len(b.runs)} runs ({", ".join(genomes)}), {b.robots} robots in all'
  else:
    what = f'{genomes[0]}, {len(u.seeds)} seeds × {cfg.evolution.population} robots'
  b.log(
    f'mjxevo: {cfg.experiment} / {what}, {cfg.sim.steps} steps, on {on} → {b.where_to} ({where})'
  )


class _Compiled:
  """The compiled step of ``n`` generations per call, compiled at its first use (mostly
  generations_per_call, and a shorter last call); ``seconds``: the compile time of all of
  them, reported apart from the run time."""

  def __init__(self, b: _Batch):
    self.b, self.steps, self.seconds = b, {}, 0.0

  def __call__(self, n: int, state):
    if n not in self.steps:
      self.steps[n], secs = train.compile_step(tuple(self.b.exps), state, n, self.b.host)
      self.seconds += secs
      self.b.log(f'mjxevo: compiled {n} generation(s) per call in {secs:.1f} s')
    return self.steps[n]


class _Call(NamedTuple):
  """One call's generations ``done`` → ``done + n``: the state after them, each run's
  metrics rows, what the call took, and whether a checkpoint is due (``due``) or the run
  stops after it (``stopping``)."""

  state: tuple
  done: int
  n: int
  rows: list[list[dict]]
  seconds: float
  due: bool
  stopping: bool


def _call(b: _Batch, compiled: _Compiled, state, done: int, stop) -> _Call:
  """Runs the next call from generation ``done``. Calls keep their boundaries (multiples of
  generations_per_call), so a resumed run computes what one never stopped did."""
  u, total = b.cfg.run, b.cfg.evolution.generations
  per_call = min(u.generations_per_call, total)
  n = min(per_call - done % per_call, total - done)
  res = train.run_call(compiled(n, state), state)
  rows = [
    list(loop_report.metrics_rows(c, done, m, res.seconds, b.robot_steps * n))
    for (c, _), m in zip(b.runs, res.metrics)
  ]
  stopping = stop is not None and done + n < total and bool(stop(done + n, res.seconds))
  due = _due(done, done + n, u.checkpoint_every, total) or stopping
  return _Call(res.state, done, n, rows, res.seconds, due, stopping)


def _write(b: _Batch, c: _Call, champions, host_states, on_saved) -> bool:
  """The writer's record of call ``c``: each run's metrics appended and champions replaced,
  ``on_saved(done + n)``, then (``host_states``, where a checkpoint is due) each run's
  checkpoint, so that a checkpoint of a generation implies the rest was written. Other
  processes write nothing (False)."""
  if not b.writer:
    return False
  done = c.done + c.n
  for m, r in zip(b.logs, c.rows):
    m.append(r)
  for (cfg, d), (champion, champion_fitness, lane) in zip(b.runs, champions):
    runio.save_champions(
      d,
      cfg.run.seeds,
      np.asarray(champion),
      np.asarray(champion_fitness),
      done,
      np.asarray(lane),
    )
  if on_saved is not None:  # before the checkpoint: one at done + n implies it ran
    on_saved(done)
  if host_states is not None:
    for (cfg, d), m, st, ms in zip(b.runs, b.logs, host_states, b.memberships):
      checkpoint.save(
        d,
        st,
        generation=done,
        config_doc=runio.config_doc(cfg, ms),
        metrics=m.position(),
        keep=b.keep,
      )
  return True


def _record(b: _Batch, c: _Call, on_saved):
  """Call ``c`` written (_write). Collectives over processes (no-ops in one): every process
  gathers the champions (and, where a checkpoint is due, the states), one writes."""
  champions = [
    distributed.gather((st.champion, st.champion_fitness, st.champion_lane)) for st in c.state
  ]
  host_states = [distributed.gather(st) for st in c.state] if c.due else None
  _together(f'writing generation {c.done + c.n}', _write, b, c, champions, host_states, on_saved)


def _generations(b: _Batch, state, compiled: _Compiled, stop, on_saved):
  """Calls from ``b.begin`` to evolution.generations (or to the call that ``stop`` ends),
  each recorded and reported; returns (state, generations done, seconds the calls took).
  A write that fails ends the run with a WriteError that says which checkpoint is intact.
  """
  total = b.cfg.evolution.generations
  done = saved_at = b.begin.generation
  report, t_run = loop_report.Reporter(b.cfg, b.runs, b.labels, done, b.log), 0.0
  try:
    while done < total:
      c = _call(b, compiled, state, done, stop)
      state = c.state
      _record(b, c, on_saved)
      prev, done = done, done + c.n
      if c.due:
        saved_at = done
      t_run += c.seconds
      report(prev, done, c.rows, b.robot_steps * c.n / c.seconds)
      if c.stopping:
        b.log(f'mjxevo: stopped at generation {done} (checkpoint written); resume to continue')
        break
  except WriteError as e:
    safe = (
      f'the checkpoint of generation {saved_at} is intact'
      if saved_at
      else 'no checkpoint was written yet'
    )
    raise WriteError(
      f'{e}; {safe}: free space or fix the folder, then resume (mjxevo resume {b.where_to})'
    ) from None
  finally:
    report.close()
  return state, done, t_run


def _finish(b: _Batch, state, done: int, t_run: float, compile_s: float) -> dict:
  """run_batch's summary: each run's (_summary, logged), or a batch's of them."""
  summaries = [
    _summary(b, c, d, label, distributed.gather(st.champion_fitness), done, t_run)
    for (c, d), label, st in zip(b.runs, b.labels, state)
  ]
  for x in summaries:
    x['compile_s'] = compile_s
  if not b.several:
    return summaries[0]
  return {
    'run_dir': str(b.root),
    'runs': summaries,
    'generations': b.cfg.evolution.generations,
    'reached': done,
    'compile_s': compile_s,
    'seconds_per_generation': summaries[0]['seconds_per_generation'],
    'robot_steps_per_s': summaries[0]['robot_steps_per_s'],
  }


def _quiet(*_):
  pass


def _summary(
  b: _Batch, cfg: Config, run_dir: Path, label: str, champion_fitness, done: int, t_run: float
) -> dict:
  """One run's summary, logged. ``done``: the generations completed when the run ended
  (stopped early: fewer than asked); its robot-steps/s count everything the calls stepped
  (a batch: all its runs)."""
  total = cfg.evolution.generations
  ran = done - b.begin.generation
  summary = {
    'run_dir': str(run_dir),
    'generations': total,
    'reached': done,
    'resumed_from': b.begin.generation if cfg.run.resume else None,
    'champion_fitness': [loop_report.champion_or_none(x) for x in np.asarray(champion_fitness)],
    'seconds_per_generation': t_run / max(ran, 1),
    'robot_steps_per_s': b.robot_steps * ran / max(t_run, 1e-9),
  }
  shown = [None if x is None else round(x, 3) for x in summary['champion_fitness']]
  b.log(
    f'mjxevo: done: {label + " " if label else ""}champions {shown}; '
    f'{summary["seconds_per_generation"]:.2f} s/generation, '
    f'{summary["robot_steps_per_s"]:.3g} robot-steps/s'
  )
  return summary
