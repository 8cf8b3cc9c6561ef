"""The paper's study (§4, Figure 6) as resumable jobs in one folder, advanced within a budget.

    STUDY/study.json                  the study's settings (StudyConfig.doc())
    STUDY/pieces.jsonl                one line per `mjxevo study` process: when, where, what
    STUDY/jobs/<experiment>/          a batch (batch.py) of two runs: modular/, nonmodular/
    STUDY/jobs/<experiment>/<controller>/history/g0025.npz
                                      the run's champions.npz as at generation 25 (each
                                      multiple of robust_every, and the last generation)
    STUDY/robust/<experiment>/g0025.npz
                                      both runs' champions of generation 25, re-evaluated
                                      on ``robust_starts`` perturbed starts (study_robust);
                                      start 0's trajectories only at the milestones and
                                      the last generation (StudyConfig.recorded)
    STUDY/hand/<experiment>.npz       the hand-designed controller (§3.2) on the same starts
    STUDY/hand/<experiment>.config.json   its config (the experiment's robot, terrain, sim)

Each experiment (§4.2–4.5) is one job, a batch of two runs (loop.run_batch): the modular
(§3.4) and the non-modular (§3.3) controller evolved side by side in one compiled
generation, the fastest layout measured (benchmarks/RESULTS.md); study folders whose jobs
were made as ``controller=pair`` runs hold the same folders and continue as that batch. A
piece (one process) runs breadth first: every job to the first milestone (25, 50, 100, 250,
500), then every job to the next, the time left shared evenly among the jobs still short of
it, and stops within ``budget_s`` at a checkpoint, so that a series of short GPU jobs
advances the study to the end; the same command with the same folder continues it, and
``generations`` may grow. A killed piece loses the generations since the last checkpoint,
nothing else (loop.run_batch).

Small enough to travel. A piece's machine receives the whole study folder and returns it, so
the study keeps what it analyses and little more: after each job's piece, each run keeps
only the checkpoint a resume begins at (prune_checkpoints); a robust file keeps start 0's
trajectories (time, angles, xy: the gait census and switch) only where the report reads
them, at the milestones and the last generation, and the fitness of every start at every
one (Figure 6). The champions of every re-evaluated generation stay in history/, so any
generation's trajectories can be simulated again.

Robust champion fitness: each kept champion (every ``robust_every``-th generation's, and the
last) and the hand-designed controller on ``robust_starts`` perturbed starts, judged by the
median (mjxevo/study_robust.py says why). What each piece ran, where, and how long:
pieces.jsonl (mjxevo/study_pieces.py).
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import checkpoint, runio, study_pieces
from mjxevo import config as config_lib
from mjxevo.config import Config, ConfigError
from mjxevo.runio import RunError

FORMAT = 1
CONTROLLERS = config_lib.PAIR


@dataclass(frozen=True)
class StudyConfig:
  """A study's settings: `configs/study/*.yaml`, checked by :func:`from_dict`."""

  name: str = 'figure6'
  experiments: tuple[str, ...] = ('flat', 'bumps', 'hexapod', 'universal')
  seeds: tuple[int, ...] = tuple(range(10))  # §4.1: 10 runs
  generations: int = 500  # §4.1
  population: int = 200  # §4.1
  episode_s: float = 60.0  # §4.1: one minute of simulated time
  # Breadth first: every job to each in turn. 25 comes first so that one session's GPU time
  # (about 20 min) gives a complete, robust if short Figure 6.
  milestones: tuple[int, ...] = (25, 50, 100, 250, 500)
  robust_every: int = 25  # champions re-evaluated at every multiple, and at the last generation
  robust_starts: int = 32
  robust_eps: float = 1e-6  # rad/s: std of the joint-velocity perturbation of starts 1..
  record_every: int = 5  # control steps between samples of the recorded trajectories
  checkpoint_every: int = 10
  budget_s: float = 540.0  # a piece stops at a checkpoint within this many seconds
  reserve_s: float = 60.0  # of the budget, kept for the robust evaluations after training
  only: tuple[str, ...] = ()  # this piece's experiments (of `experiments`; empty: all of them)
  overrides: tuple[str, ...] = ()  # more overrides for every job (e.g. sim.linsolve=block4)
  dir: str = 'studies/figure6'

  # What a study folder's results depend on: a rerun must agree (generations may grow,
  # experiments may be added or dropped, the schedule and the budget may change).
  FIXED = (
    'seeds',
    'population',
    'episode_s',
    'robust_every',
    'robust_starts',
    'robust_eps',
    'record_every',
    'overrides',
  )

  def doc(self) -> dict:
    d = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
    del d['dir'], d['budget_s'], d['reserve_s'], d['only']
    return {**d, 'controllers': list(CONTROLLERS), 'format': FORMAT}

  def robust_generations(self, reached: int) -> list[int]:
    """The generations whose champions are re-evaluated, up to ``reached``."""
    gens = set(range(self.robust_every, reached + 1, self.robust_every))
    if reached >= self.generations:
      gens.add(self.generations)
    return sorted(gens)

  def recorded(self, generation: int) -> bool:
    """Whether the robust file of ``generation`` keeps start 0's trajectories: those of the
    milestones (the claims on gaits) and of the last generation (the census)."""
    return generation in self.milestones or generation == self.generations

  def schedule(self) -> list[int]:
    return sorted({m for m in self.milestones if m < self.generations} | {self.generations})


def _fail_if(bad: bool, key: str, value, allowed: str):
  if bad:
    raise ConfigError(f'study.{key}={config_lib.short_repr(value)}: {allowed}')


def from_dict(raw: dict) -> StudyConfig:
  """The study section of `mjxevo study`'s config, validated (one-line ConfigError)."""
  names = {f.name for f in dataclasses.fields(StudyConfig)}
  unknown = sorted(set(raw) - names)
  if unknown:
    raise ConfigError(f'study.{unknown[0]}: no such key; keys: {", ".join(sorted(names))}')
  kw = {}
  for f in dataclasses.fields(StudyConfig):
    if f.name not in raw:
      continue
    v = raw[f.name]
    if f.name in ('experiments', 'overrides', 'only'):
      _fail_if(
        not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v),
        f.name,
        v,
        'a list of strings',
      )
      v = tuple(v)
    elif f.name in ('seeds', 'milestones'):
      _fail_if(
        not isinstance(v, (list, tuple))
        or not v
        or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v),
        f.name,
        v,
        'a non-empty list of integers ≥ 0',
      )
      v = tuple(v)
    elif f.type in ('int',):
      _fail_if(not isinstance(v, int) or isinstance(v, bool) or v < 1, f.name, v, 'an integer ≥ 1')
    elif f.type in ('float',):
      _fail_if(
        not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0,
        f.name,
        v,
        'a number > 0',
      )
      v = float(v)
    else:
      _fail_if(not isinstance(v, str) or not v, f.name, v, 'a non-empty string')
    kw[f.name] = v
  s = StudyConfig(**kw)
  _fail_if(
    not s.experiments or len(set(s.experiments)) != len(s.experiments),
    'experiments',
    list(s.experiments),
    'a non-empty list of distinct experiments',
  )
  _fail_if(
    not set(s.only) <= set(s.experiments),
    'only',
    list(s.only),
    f'some of study.experiments={list(s.experiments)}',
  )
  _fail_if(len(set(s.seeds)) != len(s.seeds), 'seeds', list(s.seeds), 'distinct seeds')
  _fail_if(s.robust_starts < 2, 'robust_starts', s.robust_starts, 'at least 2 starts')
  _fail_if(
    any(m % s.robust_every for m in s.milestones if m < s.generations),
    'milestones',
    list(s.milestones),
    f'multiples of study.robust_every={s.robust_every} (the generations judged are those '
    're-evaluated)',
  )
  _fail_if(
    s.reserve_s >= s.budget_s,
    'reserve_s',
    s.reserve_s,
    f'must be less than study.budget_s={s.budget_s:g} (the time kept for the robust '
    'evaluations; give a short piece a smaller one)',
  )
  return s


def job_overrides(s: StudyConfig, experiment: str, controller: str) -> list[str]:
  """The `mjxevo train` overrides of the ``controller``'s run of an experiment's job (cli.py
  composes them; the job trains the runs of every controller of CONTROLLERS as a batch)."""
  return [
    f'experiment={experiment}',
    f'controller={controller}',
    f'seeds=[{",".join(map(str, s.seeds))}]',
    f'generations={s.generations}',
    f'population={s.population}',
    f'sim.episode_s={s.episode_s}',
    f'run.checkpoint_every={s.checkpoint_every}',
    'run.progress=false',
    f'run.log_every={s.checkpoint_every}',
    *s.overrides,
  ]


def hand_overrides(s: StudyConfig, experiment: str) -> list[str]:
  """The overrides of an experiment's hand-designed controller (§3.2)."""
  return [
    f'experiment={experiment}',
    'controller=hand',
    f'sim.episode_s={s.episode_s}',
    *s.overrides,
  ]


# ---------------------------------------------------------------------------- the folder


def write_json(path: Path, doc):
  runio.atomic_write_bytes(path, (json.dumps(doc, indent=1) + '\n').encode())


def npz_bytes(**arrays) -> bytes:
  buf = io.BytesIO()
  np.savez_compressed(buf, **arrays)
  return buf.getvalue()


def open_study(s: StudyConfig, root: Path) -> dict:
  """Creates the study folder, or checks that ``s`` continues the one there; its doc."""
  root = runio.ensure_dir(Path(root))
  path = root / 'study.json'
  doc = s.doc()
  if path.is_file():
    saved = runio.read_json(path)
    if not isinstance(saved, dict) or saved.get('format') != FORMAT:
      raise RunError(
        f'{path}: not a study of this mjxevo (format {saved.get("format")!r})'
        if isinstance(saved, dict)
        else f'{path}: not a study file'
      )
    diff = [k for k in StudyConfig.FIXED if saved.get(k) != doc[k]]
    if diff:
      k = diff[0]
      raise RunError(
        f'cannot continue the study in {root}: study.{k} was '
        f'{config_lib.short_repr(saved.get(k))}, now '
        f'{config_lib.short_repr(doc[k])}; only generations, experiments, '
        'milestones and the budget may change (or choose another study.dir)'
      )
    reached = max((reached_generation(root, e) for e in s.experiments), default=0)
    if s.generations < reached:
      raise RunError(
        f'cannot continue the study in {root} with generations={s.generations}: '
        f'a job is at generation {reached} already'
      )
  elif any(root.iterdir()):
    raise RunError(f'{root} is not empty and holds no study.json; choose another study.dir')
  write_json(path, doc)
  return doc


def job_dir(root: Path, experiment: str) -> Path:
  return Path(root) / 'jobs' / experiment


def reached_generation(root: Path, experiment: str) -> int:
  """Generations both runs of the experiment's job have checkpointed (0: none)."""
  gens = []
  for c in CONTROLLERS:
    ckpt = checkpoint.latest(job_dir(root, experiment) / c)
    gens.append(ckpt.generation if ckpt is not None else 0)
  return min(gens)


def prune_checkpoints(root: Path, experiment: str) -> int:
  """Removes each run's checkpoints older than the newest generation both runs of the job
  have checkpointed, the one a resume begins at (reached_generation; resume.plan), and
  returns it (0: none, nothing removed). For the end of a job's piece, never during its run,
  where each run keeps two at least (loop._Batch.keep). Each is moved aside before it is
  deleted, oldest first (checkpoint.discard_before), and a run that lacks that generation is
  left alone, so that a piece killed here leaves the job resumable where it would have been."""
  dirs = [job_dir(root, experiment) / c for c in CONTROLLERS]
  g = reached_generation(root, experiment)
  if g and all(checkpoint.latest(d, g) is not None for d in dirs):
    for d in dirs:
      checkpoint.discard_before(d, g)
  return g


def history_path(root: Path, experiment: str, controller: str, generation: int) -> Path:
  return job_dir(root, experiment) / controller / 'history' / f'g{generation:04d}.npz'


def robust_path(root: Path, experiment: str, generation: int) -> Path:
  return Path(root) / 'robust' / experiment / f'g{generation:04d}.npz'


def hand_path(root: Path, experiment: str) -> Path:
  return Path(root) / 'hand' / f'{experiment}.npz'


def _keep_history(s: StudyConfig, root: Path, experiment: str) -> Callable[[int], None]:
  """loop.run_batch's on_saved: the runs' champions at the generations to re-evaluate."""

  def on_saved(done: int):
    if done % s.robust_every and done != s.generations:
      return
    for c in CONTROLLERS:
      src = job_dir(root, experiment) / c / 'champions.npz'
      dst = history_path(root, experiment, c, done)
      runio.ensure_dir(dst.parent)
      runio.atomic_write_bytes(dst, src.read_bytes())

  return on_saved


def _pending_robust(s: StudyConfig, root: Path, experiment: str, reached: int) -> list[int]:
  return [
    g
    for g in s.robust_generations(reached)
    if history_path(root, experiment, CONTROLLERS[0], g).is_file()
    and not robust_path(root, experiment, g).is_file()
  ]


def run(
  s: StudyConfig,
  jobs: dict[str, tuple[Config, ...]],
  hands: dict[str, Config],
  root: Path,
  log=print,
  clock=time.monotonic,
) -> dict:
  """Advances the study in ``root`` within ``s.budget_s`` seconds; returns this piece's record.

  ``jobs``: each experiment's runs' Configs (one per controller of CONTROLLERS, trained as
  one batch); ``hands``: its hand-designed Config; composed from job_overrides and
  hand_overrides (Hydra stays in cli.py). Order of work: the hand-designed
  baselines not yet evaluated, then milestone by milestone every job short of it, each given
  an even share of the time left (less ``reserve_s``, kept for the robust evaluations), each
  followed by the robust evaluation of the generations it reached.
  """
  from mjxevo import loop, study_robust

  t0 = clock()
  deadline = t0 + s.budget_s
  root = Path(root)
  for e, cfgs in jobs.items():
    for cfg in cfgs:
      if cfg.sim.backend != 'mjx':
        raise ConfigError(
          f'sim.backend={cfg.sim.backend}: a study runs on MJX (its robust '
          'evaluation batches perturbed starts); leave sim.backend=mjx'
        )
    batch_lib.check(cfgs)
  open_study(s, root)
  record = {
    'started': study_pieces.now(),
    'ended': None,
    'budget_s': s.budget_s,
    'wall_s': 0.0,
    **study_pieces.environment(),
    'jobs': [],
    'stopped': 'running',
  }
  pieces = study_pieces.Pieces(root, record)
  work = [e for e in s.experiments if not s.only or e in s.only]  # this piece's
  log(
    f'mjxevo study: {root}: {len(s.experiments)} experiments × {len(CONTROLLERS)} '
    f'controllers × {len(s.seeds)} seeds, to generation {s.generations}; budget '
    f'{s.budget_s:g} s on {record["device"]}'
    + (f'; this piece: {", ".join(work)} (study.only)' if s.only else '')
  )

  def left() -> float:
    return deadline - clock()

  for e in work:
    if not hand_path(root, e).is_file():
      t = clock()
      study_robust.hand_eval(s, root, e, hands[e])
      log(
        f'mjxevo study: {e}: hand-designed controller on {s.robust_starts} starts '
        f'({clock() - t:.1f} s)'
      )

  def advance(e: str, target: int, share_end: float) -> dict | None:
    start = reached_generation(root, e)
    entry = {
      'experiment': e,
      'from': start,
      'to': start,
      'seconds': 0.0,
      'compile_s': 0.0,
      'robust': [],
    }
    t = clock()
    if start < target:
      runs = [
        (
          cfg.replace(
            evolution=dataclasses.replace(cfg.evolution, generations=target),
            run=dataclasses.replace(cfg.run, resume=True),
          ),
          job_dir(root, e) / c,
        )
        for c, cfg in zip(CONTROLLERS, jobs[e])
      ]

      def stop(done, call_s):
        return clock() + 1.25 * call_s > share_end

      summary = loop.run_batch(
        runs, job_dir(root, e), log=log, stop=stop, on_saved=_keep_history(s, root, e)
      )
      entry.update(to=summary['reached'], compile_s=round(summary['compile_s'], 2))
      prune_checkpoints(root, e)  # the run has ended: one checkpoint a run to carry on
    for g in _pending_robust(s, root, e, entry['to']):
      study_robust.robust_eval(s, root, e, g, jobs[e])
      entry['robust'].append(g)
      log(f'mjxevo study: {e}: champions of generation {g} on {s.robust_starts} starts')
    entry['seconds'] = round(clock() - t, 2)
    return entry

  stopped = 'done'
  for target in s.schedule():
    todo = [
      e
      for e in work
      if reached_generation(root, e) < target
      or _pending_robust(s, root, e, reached_generation(root, e))
    ]
    for i, e in enumerate(todo):
      spare = left() - s.reserve_s
      if spare <= 0 or spare < study_pieces.least_cost(root, e, record['device']):
        stopped = 'budget'
        break
      share_end = clock() + spare / (len(todo) - i)
      entry = advance(e, target, share_end)
      record['jobs'].append(entry)
      record['wall_s'] = round(clock() - t0, 2)
      pieces.write()
      log(
        f'mjxevo study: {e}: generation {entry["from"]} → {entry["to"]} '
        f'({entry["seconds"]:.1f} s, {left():.0f} s of the budget left)'
      )
    if stopped == 'budget':
      break
    if any(reached_generation(root, e) < target for e in work):
      stopped = 'budget'
      break
  record.update(ended=study_pieces.now(), wall_s=round(clock() - t0, 2), stopped=stopped)
  pieces.write()
  status = {e: reached_generation(root, e) for e in s.experiments}
  finished = all(g >= s.generations for g in status.values())
  head = 'done' if finished else 'stopped at the budget' if stopped == 'budget' else 'stopped'
  eta = None if finished else study_pieces.seconds_left(s, root, record['device'], status)
  log(
    f'mjxevo study: {head}: '
    + ', '.join(f'{e} {g}/{s.generations}' for e, g in status.items())
    + ('' if finished else '; continue with the same command')
    + ('' if eta is None else f" (about {eta:,.0f} s of generations left at this device's rates)")
  )
  return record
