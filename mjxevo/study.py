"""The paper's study (§4, Figure 6) as resumable jobs in one folder, advanced within a budget.

    STUDY/study.json                  the study's settings (StudyConfig.doc())
    STUDY/pieces.jsonl                one line per `mjxevo study` process: when, where, what
    STUDY/jobs/<experiment>/          a batch (batch.py) of two runs: modular/, nonmodular/
    STUDY/jobs/<experiment>/<controller>/history/g0025.npz
                                      the run's champions.npz as at generation 25 (each
                                      multiple of robust_every, and the last generation)
    STUDY/robust/<experiment>/g0025.npz
                                      both runs' champions of generation 25, re-evaluated
                                      on ``robust_starts`` perturbed starts (robust_eval);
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

Robust champion fitness. A float32 episode is chaotic: the last bit of a lane's round-off
moves a champion's fitness by tens of percent, so its saved training score is one lucky
draw. Each kept champion (every 25th generation's, and the last) is re-evaluated from
``robust_starts`` initial states whose joint velocities differ by ``robust_eps``·N(0, 1)
(start 0 unperturbed; the same starts for every champion and for the hand-designed
controller), and judged by the median over them.
Perturbed starts rather than the lanes of a training-shaped batch: lane round-off is a
property of one compiled program (batch size, backend, XLA version), whereas a perturbed
start asks what the controller does near its initial condition on any backend, and it is the
measure the hand-designed baselines were calibrated with (benchmarks/NOTES.md §2d).
"""

from __future__ import annotations

import dataclasses
import datetime
import io
import json
import os
import platform
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import checkpoint, runio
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


def _write_json(path: Path, doc):
  runio.atomic_write_bytes(path, (json.dumps(doc, indent=1) + '\n').encode())


def _npz_bytes(**arrays) -> bytes:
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
  _write_json(path, doc)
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


# ---------------------------------------------------------------------------- robust fitness


def starts_noise(s: StudyConfig, nv: int) -> np.ndarray:
  """(robust_starts, nv) joint-velocity perturbations: row 0 zero, the rest eps·N(0, 1),
  the same for every champion of every study with these settings."""
  noise = np.random.default_rng(20081).standard_normal((s.robust_starts, nv)) * s.robust_eps
  noise[0] = 0.0
  return noise.astype(np.float32)


_EVALUATORS: dict = {}


def _evaluator(cfg: Config, record_every: int):
  """(Experiment, jitted mjx_rollout.from_starts) of ``cfg``, built and traced once per
  process: a piece re-evaluates the champions of several generations of one job."""
  key = (cfg.results_hash(), record_every)
  if key not in _EVALUATORS:
    import jax

    from mjxevo import train
    from mjxevo.sim import mjx_rollout

    exp = train.make_experiment(cfg)
    _EVALUATORS[key] = (
      exp,
      jax.jit(lambda g, dq, k: mjx_rollout.from_starts(exp.sim, g, dq, k, record_every)),
    )
  return _EVALUATORS[key]


def _simulate(cfg: Config, genomes: np.ndarray, s: StudyConfig, copies: int):
  """Every genome on the study's starts under ``cfg``: (fitness, diverged, final_xy) as
  (n, S[, 2]), and start 0's trajectory of each genome (time, angles (n, T, legs, joints),
  xy (n, T, 2)); and the Experiment."""
  import jax
  import jax.numpy as jnp

  exp, fn = _evaluator(cfg, s.record_every)
  nv = int(exp.sim.data0.qvel.shape[0])
  noise = starts_noise(s, nv)
  S = s.robust_starts
  batch = np.repeat(np.asarray(genomes, np.float32), S, axis=0)
  dqvel = np.tile(noise, (copies, 1))
  keep = np.arange(copies) * S
  traj = jax.tree.map(np.asarray, fn(jnp.asarray(batch), jnp.asarray(dqvel), jnp.asarray(keep)))
  out = traj.outcome
  return (
    out.fitness.reshape(copies, S),
    out.diverged.reshape(copies, S),
    out.final_xy.reshape(copies, S, 2),
    traj.time,
    traj.angles,
    traj.qpos[..., :2],
  ), exp


def _meta(exp, s: StudyConfig) -> dict:
  spec = exp.spec
  return dict(
    starts=np.int64(s.robust_starts),
    eps=np.float64(s.robust_eps),
    dt_record=np.float64(exp.cfg.sim.dt * s.record_every),
    leg_names=np.asarray(spec.leg_names),
    joint_names=np.asarray(spec.joint_names),
    hip=np.asarray(exp.cfg.robot.hip),
  )


def robust_eval(
  s: StudyConfig, root: Path, experiment: str, generation: int, job: tuple[Config, ...]
):
  """Both runs' champions of ``generation`` (history/), each on the study's starts, in one
  batch in the genome space of their batch (batch.host: the non-modular one, as the job
  trains them); written to robust/<experiment>/gNNNN.npz. ``job``: the runs' configs, in
  CONTROLLERS' order. Returns its path."""
  from mjxevo import train

  exps = [_evaluator(c, s.record_every)[0] for c in job]  # built once per process
  host = batch_lib.host(job)
  host_exp = _evaluator(host, s.record_every)[0]
  genomes, controllers, seeds, saved = [], [], [], []
  for c, e in zip(CONTROLLERS, exps):
    champs = _load_history(history_path(root, experiment, c, generation), e.controller.genome_size)
    genomes.append(np.asarray(train.to_host(e.controller.layout, host_exp, champs['genomes'])))
    controllers += [c] * len(champs['seeds'])
    seeds += champs['seeds'].tolist()
    saved += champs['fitness'].tolist()
  genomes = np.concatenate(genomes)
  (fit, div, final_xy, t, angles, xy), host_exp = _simulate(host, genomes, s, len(genomes))
  # Start 0's trajectories (~0.5 MB a file) only where they are analysed: the episodes are
  # simulated alike either way, so the numbers kept are the same.
  record = dict(time=t, angles=angles, xy=xy) if s.recorded(generation) else {}
  path = robust_path(root, experiment, generation)
  runio.ensure_dir(path.parent)
  runio.atomic_write_bytes(
    path,
    _npz_bytes(
      generation=np.int64(generation),
      controllers=np.asarray(controllers),
      seeds=np.asarray(seeds, np.int64),
      saved=np.asarray(saved, np.float32),
      fitness=fit,
      diverged=div,
      final_xy=final_xy,
      **record,
      **_meta(host_exp, s),
    ),
  )
  return path


def _load_history(path: Path, genome_size: int) -> dict:
  try:
    with np.load(path, allow_pickle=False) as z:
      out = {k: z[k] for k in ('seeds', 'genomes', 'fitness')}
  except (OSError, ValueError, KeyError) as e:
    raise RunError(f'{path}: unreadable champions ({type(e).__name__}: {e})') from None
  if out['genomes'].ndim != 2 or out['genomes'].shape[1] != genome_size:
    raise RunError(
      f'{path}: genomes of shape {out["genomes"].shape}, expected (seeds, {genome_size})'
    )
  return out


def hand_eval(s: StudyConfig, root: Path, experiment: str, hand: Config) -> Path:
  """The hand-designed controller on the study's starts: hand/<experiment>.npz."""
  (fit, div, final_xy, t, angles, xy), exp = _simulate(hand, np.zeros((1, 0), np.float32), s, 1)
  path = hand_path(root, experiment)
  runio.ensure_dir(path.parent)
  # The experiment's settings (robot, terrain, sim) for the report, before any job has run.
  _write_json(path.with_suffix('.config.json'), runio.config_doc(hand))
  runio.atomic_write_bytes(
    path,
    _npz_bytes(
      fitness=fit[0],
      diverged=div[0],
      final_xy=final_xy[0],
      time=t,
      angles=angles,
      xy=xy,
      **_meta(exp, s),
    ),
  )
  return path


# ---------------------------------------------------------------------------- pieces


# /proc/cpuinfo flag → the name host_cpu gives it, widest first
_ISAS = (('avx512f', 'avx512'), ('avx2', 'avx2'), ('avx', 'avx'), ('sse4_2', 'sse4_2'))


def host_cpu() -> str:
  """The host CPU's vendor and widest x86 vector extension, e.g. 'AuthenticAMD avx2'
  (Linux; elsewhere platform.processor()). XLA's CPU code and numpy's kernels are chosen
  for it, so two CPUs of different classes round float32 (and float64) work differently,
  and a chaotic episode ends elsewhere: CPU results are bit-identical only on one class."""
  try:
    info = Path('/proc/cpuinfo').read_text()
  except OSError:
    return platform.processor() or platform.machine()
  fields = dict(
    (k.strip(), v.strip()) for k, _, v in (line.partition(':') for line in info.splitlines())
  )
  flags = set(fields.get('flags', '').split())
  isa = next((name for flag, name in _ISAS if flag in flags), 'other')
  return f'{fields.get("vendor_id", platform.machine())} {isa}'


def environment() -> dict:
  """Where this piece runs: device, software versions, code revision, host and its CPU."""
  import importlib.metadata as md

  import jax

  dev = jax.devices()[0]

  def version(name):
    try:
      return md.version(name)
    except md.PackageNotFoundError:
      return None

  rev = os.environ.get('MJXEVO_REVISION')
  if not rev:
    try:
      rev = subprocess.run(
        ['git', 'rev-parse', '--short=12', 'HEAD'],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
        timeout=5,
      ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
      rev = ''
  return {
    'device': getattr(dev, 'device_kind', str(dev)),
    'backend': jax.default_backend(),
    'jax': jax.__version__,
    'mujoco': version('mujoco'),
    'mujoco_mjx': version('mujoco-mjx'),
    'revision': rev or 'unknown',
    'host': socket.gethostname(),
    'cpu': host_cpu(),
  }


def _now() -> str:
  return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


class _Pieces:
  """pieces.jsonl, this piece's line rewritten as it advances (a killed piece keeps what it
  had done by its last job, marked 'running')."""

  def __init__(self, root: Path, record: dict):
    self.path = Path(root) / 'pieces.jsonl'
    self.before = self.path.read_text().splitlines() if self.path.is_file() else []
    self.record = record
    self.write()

  def write(self):
    lines = self.before + [json.dumps(self.record)]
    runio.atomic_write_bytes(self.path, ('\n'.join(lines) + '\n').encode())


def _jobs_on(root: Path, experiment: str, device: str) -> list[tuple[float, float, int]]:
  """(compile s, seconds, generations) of each of the experiment's jobs on this kind of
  device, from pieces.jsonl: its robust evaluations are in its seconds, and a job of none
  but robust evaluations (after a killed piece) advanced 0 generations."""
  path = Path(root) / 'pieces.jsonl'
  out = []
  for line in path.read_text().splitlines() if path.is_file() else []:
    try:
      rec = json.loads(line)
    except json.JSONDecodeError:
      continue
    if rec.get('device') != device:
      continue
    for j in rec.get('jobs', []):
      if j.get('experiment') == experiment:
        out.append(
          (j.get('compile_s', 0.0), j.get('seconds', 0.0), j.get('to', 0) - j.get('from', 0))
        )
  return out


def _least_cost(root: Path, experiment: str, device: str) -> float:
  """Seconds the experiment's last job on this kind of device took for its compile and one
  generation (0 when none ran yet): a piece starts no job that cannot fit that."""
  ran = [j for j in _jobs_on(root, experiment, device) if j[2] > 0]
  if not ran:
    return 0.0
  compile_s, seconds, n = ran[-1]
  return compile_s + (seconds - compile_s) / n


def seconds_left(s: StudyConfig, root: Path, device: str, reached: dict) -> float | None:
  """Seconds of generations the study still needs on this kind of device: each unfinished
  job's generations left (``s.generations`` less ``reached[experiment]``, reached_generation's)
  at its seconds per generation there over all its pieces (their robust evaluations in, as
  often as those pieces met them; compiles out); None while an unfinished job has advanced
  no generation there."""
  total = 0.0
  for e in s.experiments:
    todo = s.generations - reached[e]
    if todo <= 0:
      continue
    jobs = _jobs_on(root, e, device)
    generations = sum(n for *_, n in jobs)
    if generations <= 0:
      return None
    total += todo * sum(sec - c for c, sec, _ in jobs) / generations
  return total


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
  from mjxevo import loop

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
    'started': _now(),
    'ended': None,
    'budget_s': s.budget_s,
    'wall_s': 0.0,
    **environment(),
    'jobs': [],
    'stopped': 'running',
  }
  pieces = _Pieces(root, record)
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
      hand_eval(s, root, e, hands[e])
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
      robust_eval(s, root, e, g, jobs[e])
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
      if spare <= 0 or spare < _least_cost(root, e, record['device']):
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
  record.update(ended=_now(), wall_s=round(clock() - t0, 2), stopped=stopped)
  pieces.write()
  status = {e: reached_generation(root, e) for e in s.experiments}
  finished = all(g >= s.generations for g in status.values())
  head = 'done' if finished else 'stopped at the budget' if stopped == 'budget' else 'stopped'
  eta = None if finished else seconds_left(s, root, record['device'], status)
  log(
    f'mjxevo study: {head}: '
    + ', '.join(f'{e} {g}/{s.generations}' for e, g in status.items())
    + ('' if finished else '; continue with the same command')
    + ('' if eta is None else f" (about {eta:,.0f} s of generations left at this device's rates)")
  )
  return record
