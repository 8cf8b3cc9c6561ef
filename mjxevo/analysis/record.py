"""Champion trajectories: re-simulated, saved in the run folder, loaded for analysis.

    RUN_DIR/recordings/seed{S}.npz    one per champion (written atomically)

A recording holds the body pose and joint angles (qpos) every ``every`` control steps, the
leg angles and servo commands, and the episode's outcome, so that gait analysis, plots,
video and the HTML viewer never need to re-simulate. It also stores the champions'
genome and the run's results hash, so a recording of an older champion (a run still in
progress, or resumed) or of another config is recognised as stale and recorded again.
Recordings are made on the backend that trained the run (`sim.backend`: MJX, or CPU
MuJoCo), whose episodes reproduce the saved fitness.

The paper judges gaits by eye from leg-angle plots and videos (§4.1 end, §4.2, Fig. 4, 8);
this is what they are drawn from.
"""
from __future__ import annotations

import dataclasses
import functools
import io
import sys
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

from mjxevo import runio
from mjxevo.analysis import files
from mjxevo.config import Config, RunConfig

RECORDINGS = 'recordings'
FORMAT_VERSION = 1


class Recording(NamedTuple):
  """One recorded episode in numpy; arrays are sampled every ``dt`` seconds."""

  seed: int  # the run's seed whose champion this is (-1: a configured controller)
  time: np.ndarray  # (T,) s, time at the end of each sampled step
  qpos: np.ndarray  # (T, nq): free joint (x y z, quaternion w x y z), then leg joints
  angles: np.ndarray  # (T, legs, joints) rad, unwrapped
  ctrl: np.ndarray  # (T, nu) servo velocity commands
  dt: float  # sample interval: every × sim.dt
  every: int
  fitness: float
  diverged: bool
  final_xy: np.ndarray  # (2,)
  leg_names: tuple[str, ...]
  joint_names: tuple[str, ...]
  controller: str  # controller.kind
  experiment: str
  generation: int  # generations the champion had been evolved for (-1: none)
  results_hash: str
  genome: np.ndarray  # (G,) the champion recorded (empty for the hand-designed controller)


def path_for(run_dir: Path, seed: int) -> Path:
  return Path(run_dir) / RECORDINGS / f'seed{int(seed)}.npz'


def _progress(total: int, desc: str, enabled: bool):
  from tqdm import tqdm
  return tqdm(total=total, desc=desc, unit='champion', file=sys.stderr, disable=not enabled,
              dynamic_ncols=True)


def check_every(every, steps: int) -> int:
  """`every` as an int in 1..steps, or a one-line ValueError."""
  if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or not (
      1 <= every <= steps):
    raise ValueError(f'every={every!r}: expected an integer number of control steps in '
                     f'1..{steps} (the episode length)')
  return int(every)


def _sim_config(cfg: Config) -> Config:
  """The part of a config the simulation depends on: `run` (seeds, progress) dropped, and
  `controller.paired` (a pair's half records one robot as its controller's own run does)."""
  return cfg.replace(run=RunConfig(),
                     controller=dataclasses.replace(cfg.controller, paired=False))


@functools.lru_cache(maxsize=4)
def _experiment(sim_cfg: Config):
  from mjxevo import train
  return train.make_experiment(sim_cfg)


@functools.lru_cache(maxsize=8)
def _recorder(sim_cfg: Config, every: int):
  """jit(vmap(record)): all genomes stepped in lockstep by one call, as in training.

  Cached per simulation config and rate, so the runs of one experiment (and the tests)
  share one compile within a process.
  """
  import jax
  from mjxevo.sim import mjx_rollout
  sim = _experiment(sim_cfg).sim
  return jax.jit(jax.vmap(lambda g: mjx_rollout.record(sim, g, every)))


def simulate(cfg: Config, genomes: np.ndarray, every: int = 1):
  """Trajectories (numpy, leading axis = genome) of `genomes` (n, G) under `cfg`, on the
  backend that trained it (`sim.backend`)."""
  import jax
  import jax.numpy as jnp
  every = check_every(every, cfg.sim.steps)
  if cfg.sim.backend == 'mujoco':
    from mjxevo.sim import mujoco_cpu
    sim = _experiment(_sim_config(cfg)).sim
    return mujoco_cpu.record(sim, np.asarray(genomes, np.float32), every)
  f = _recorder(_sim_config(cfg), every)
  return jax.tree.map(np.asarray, f(jnp.asarray(genomes, jnp.float32)))


def genome_size(cfg: Config) -> int:
  return _experiment(_sim_config(cfg)).controller.genome_size


def _unbatch(cfg: Config, traj, i: int, seed: int, every: int, generation: int,
             genome: np.ndarray) -> Recording:
  spec = _experiment(_sim_config(cfg)).spec
  return Recording(
      seed=int(seed), time=traj.time[i], qpos=traj.qpos[i], angles=traj.angles[i],
      ctrl=traj.ctrl[i], dt=every * cfg.sim.dt, every=every,
      fitness=float(traj.outcome.fitness[i]), diverged=bool(traj.outcome.diverged[i]),
      final_xy=traj.outcome.final_xy[i], leg_names=tuple(spec.leg_names),
      joint_names=tuple(spec.joint_names), controller=cfg.controller.kind,
      experiment=cfg.experiment, generation=int(generation), results_hash=cfg.results_hash(),
      genome=np.asarray(genome, np.float32))


def to_bytes(rec: Recording) -> bytes:
  buf = io.BytesIO()
  fields = rec._asdict()
  fields['leg_names'] = np.array(rec.leg_names, dtype=str)
  fields['joint_names'] = np.array(rec.joint_names, dtype=str)
  np.savez(buf, format=np.int64(FORMAT_VERSION), **{k: np.asarray(v) for k, v in fields.items()})
  return buf.getvalue()


def save(path: Path, rec: Recording) -> Path:
  return files.write_bytes(path, to_bytes(rec))


def load(path: Path) -> Recording:
  path = Path(path)
  try:
    with np.load(path) as z:
      if int(z['format']) != FORMAT_VERSION:
        raise runio.RunError(f'{path}: recording format {int(z["format"])}, this version reads '
                             f'{FORMAT_VERSION}; record again with `mjxevo eval RUN --record`')
      raw = {k: z[k] for k in Recording._fields}
  except FileNotFoundError:
    raise runio.RunError(f'{path}: no such recording') from None
  except (KeyError, ValueError, OSError, EOFError) as e:  # truncated, foreign, or older file
    raise runio.RunError(f'{path}: corrupt or not a recording ({type(e).__name__})') from None
  scalars = {'seed': int, 'dt': float, 'every': int, 'fitness': float, 'diverged': bool,
             'controller': str, 'experiment': str, 'generation': int, 'results_hash': str}
  out = {k: (scalars[k](v) if k in scalars else v) for k, v in raw.items()}
  out['leg_names'] = tuple(str(s) for s in raw['leg_names'])
  out['joint_names'] = tuple(str(s) for s in raw['joint_names'])
  return Recording(**out)


def select_seeds(available: Sequence[int], seeds: Sequence[int] | None) -> list[int]:
  available = [int(s) for s in available]
  if seeds is None:
    return available
  missing = [s for s in seeds if s not in available]
  if missing:
    raise runio.RunError(f'seed {missing[0]}: not a seed of this run; seeds: '
                         f'{", ".join(map(str, available))}')
  return [int(s) for s in seeds]


def record_run(run_dir: Path, every: int = 1, seeds: Sequence[int] | None = None,
               progress: bool = True) -> dict[int, Recording]:
  """Re-simulates the champions of `run_dir` (all seeds, or `seeds`) and saves each one."""
  run_dir = Path(run_dir)
  cfg = runio.read_config(run_dir)
  champs = runio.load_champions(run_dir)  # cheap checks first: no champions, bad seed
  chosen = select_seeds(champs['seeds'], seeds)
  every = check_every(every, cfg.sim.steps)
  champs = runio.load_champions(run_dir, genome_size(cfg))
  rows = [list(champs['seeds']).index(s) for s in chosen]
  out = {}
  with _progress(len(chosen), f'record {run_dir.name}', progress) as bar:
    bar.set_postfix_str(f'compiling and simulating {cfg.sim.episode_s:g} s')
    genomes = champs['genomes'][rows]
    traj = simulate(cfg, genomes, every)
    bar.set_postfix_str('')
    for i, seed in enumerate(chosen):
      rec = _unbatch(cfg, traj, i, seed, every, int(champs['generation']), genomes[i])
      save(path_for(run_dir, seed), rec)
      out[seed] = rec
      bar.update(1)
  return out


def _fresh(rec: Recording, cfg: Config, genome: np.ndarray, every: int | None) -> bool:
  """Made of this champion, under this config, at the rate asked (any if None)."""
  return (rec.results_hash == cfg.results_hash() and rec.genome.shape == genome.shape
          and bool(np.all(rec.genome == genome)) and (every is None or rec.every == every))


def run_recordings(run_dir: Path, seeds: Sequence[int] | None = None, every: int | None = None,
                   progress: bool = True) -> dict[int, Recording]:
  """The champions' recordings of `run_dir`, recording those missing or stale first.

  `every` None accepts any sampling rate already on disk (1 where a recording is made).
  """
  run_dir = Path(run_dir)
  cfg = runio.read_config(run_dir)
  champs = runio.load_champions(run_dir)
  chosen = select_seeds(champs['seeds'], seeds)
  genomes = dict(zip(champs['seeds'].tolist(), champs['genomes']))
  out, todo = {}, []
  for seed in chosen:
    path = path_for(run_dir, seed)
    rec = None
    if path.is_file():
      try:
        rec = load(path)
      except runio.RunError:
        rec = None  # corrupt or older: recorded again below
    if rec is not None and _fresh(rec, cfg, genomes[seed], every):
      out[seed] = rec
    else:
      todo.append(seed)
  if todo:
    out.update(record_run(run_dir, every or 1, todo, progress))
  return {s: out[s] for s in chosen}


def hand_config(cfg: Config) -> Config:
  """The run's config with the hand-designed controller (§3.2) in place of the network."""
  return cfg.replace(controller=dataclasses.replace(cfg.controller, kind='hand'))


def record_config(cfg: Config, every: int = 1, genome: np.ndarray | None = None) -> Recording:
  """One episode of a configured controller (e.g. the hand-designed trot); not saved."""
  g = np.zeros((1, genome_size(cfg)), np.float32) if genome is None else (
      np.asarray(genome, np.float32).reshape(1, -1))
  traj = simulate(cfg, g, every)
  return _unbatch(cfg, traj, 0, -1, check_every(every, cfg.sim.steps), -1, g[0])
