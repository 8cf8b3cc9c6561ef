"""Champion trajectories: re-simulated, saved in the run folder, loaded for analysis.

    RUN_DIR/recordings/seed{S}.npz    one per champion (written atomically)

A recording holds the body pose and joint angles (qpos) every ``every`` control steps, the
leg angles and servo commands, and the episode's outcome, so that gait analysis, plots,
video and the HTML viewer never need to re-simulate. It also stores the champions'
genome and the run's results hash, so a recording of an older champion (a run still in
progress, or resumed) or of another config is recognised as stale and recorded again.
Recordings are made on the backend that trained the run (`sim.backend`). On MJX a champion
is re-simulated in the batch it was scored in: XLA's float32 round-off differs by batch
size and lane, and a chaotic episode amplifies it (a champion that scored 1.19 m in
training walked 0.58 m recorded alone). So, as `mjxevo eval` does, a batch of the training
chunk's size (train.batch_lanes) is filled with copies of the champion and the lane of
the robot that scored its saved fitness (champions.npz `lanes`: its population index, not
always the elite's 0) is recorded — a run of a batch (batch.py) in its batch's chunk — and
the recorded episode is the one that earned the saved fitness of a run trained on one device.
It costs a whole chunk's simulation per champion. On CPU MuJoCo, which steps each
robot in a simulation of its own, the chosen champions are recorded together in one batch,
as they always were.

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

from mjxevo import batch, runio
from mjxevo.analysis import files
from mjxevo.batch import Membership
from mjxevo.config import Config, RunConfig

RECORDINGS = 'recordings'
# 3: at the champion's own lane (2: at its seed's robot 0, so a champion scored at another
# lane may be another episode; 1: alone). Older recordings are recorded again.
FORMAT_VERSION = 3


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
  champion_lane: int  # the population index it scored its saved fitness at (0: a configured
  # controller); with the genome, what makes the recording that of this champion


def path_for(run_dir: Path, seed: int) -> Path:
  return Path(run_dir) / RECORDINGS / f'seed{int(seed)}.npz'


def _progress(total: int, desc: str, enabled: bool):
  from mjxevo import progress

  return progress.bar(total=total, desc=desc, unit='champion', enabled=enabled, stream=sys.stderr)


def check_every(every, steps: int) -> int:
  """`every` as an int in 1..steps, or a one-line ValueError."""
  if (
    isinstance(every, bool) or not isinstance(every, (int, np.integer)) or not (1 <= every <= steps)
  ):
    raise ValueError(
      f'every={every!r}: expected an integer number of control steps in '
      f'1..{steps} (the episode length)'
    )
  return int(every)


def _sim_config(cfg: Config) -> Config:
  """The part of a config the simulator depends on: `run` (seeds, chunks, progress) dropped,
  and `controller.paired` (a run of a batch is simulated as its controller's own run is)."""
  return cfg.replace(run=RunConfig(), controller=dataclasses.replace(cfg.controller, paired=False))


@functools.lru_cache(maxsize=4)
def _experiment(sim_cfg: Config):
  from mjxevo import train

  return train.make_experiment(sim_cfg)


@functools.lru_cache(maxsize=8)
def _recorder(sim_cfg: Config, batch: int):
  """mjx_rollout.record of a lane (an int32, traced) of `batch` genomes, every step,
  compiled; :func:`simulate` thins it to the rate asked (mjx_rollout.thin).

  Cached per simulation config and batch size, so the runs of one experiment (and the
  tests) share one compile within a process, whatever the lane and the rate.
  """
  import jax
  import jax.numpy as jnp

  from mjxevo.sim import mjx_rollout

  exp = _experiment(sim_cfg)
  shape = jax.ShapeDtypeStruct((batch, exp.controller.genome_size), jnp.float32)
  return (
    jax.jit(lambda g, lane: mjx_rollout.record(exp.sim, g, lane))
    .lower(shape, jax.ShapeDtypeStruct((), jnp.int32))
    .compile()
  )


def simulate(cfg: Config, genomes: np.ndarray, lanes: Sequence[int], every: int = 1):
  """Trajectories (numpy, leading axis = lane) of the lanes `lanes` of the batch `genomes`
  (n, G) under `cfg`, on the backend that trained it (`sim.backend`): on MJX the whole
  batch is stepped for each lane (mjx_rollout.record), on CPU MuJoCo once for all."""
  import jax

  every = check_every(every, cfg.sim.steps)
  genomes, lanes = np.asarray(genomes, np.float32), list(lanes)
  if cfg.sim.backend == 'mujoco':
    from mjxevo.sim import mujoco_cpu

    traj = mujoco_cpu.record(_experiment(_sim_config(cfg)).sim, genomes, every)
    return jax.tree.map(lambda x: np.asarray(x)[lanes], traj)
  from mjxevo.sim import mjx_rollout

  f = _recorder(_sim_config(cfg), len(genomes))
  trajs = [
    mjx_rollout.thin(jax.tree.map(np.asarray, f(genomes, np.int32(lane))), every) for lane in lanes
  ]
  return jax.tree.map(lambda *x: np.stack(x), *trajs)


def training_lane(
  cfg: Config, membership: Membership | None, row: int, robot: int
) -> tuple[Config, int, int]:
  """(config, batch size b, lane): where robot `robot` of row `row` among the seeds of the
  run `cfg` was scored (train.batch_lanes on one device): in the batch it trained in
  (`membership`; None: the run alone), simulated under the batch's config (batch.host)."""
  from mjxevo import train

  cfgs = batch.layouts(cfg, membership)
  mine = membership.index if membership is not None else 0
  robots = [0] * len(cfg.run.seeds)
  robots[row] = int(robot)
  b, lanes = train.batch_lanes(cfgs, mine, robots)
  return batch.host(cfgs), b, lanes[row]


def training_batch(
  cfg: Config, membership: Membership | None, genome: np.ndarray, row: int, robot: int
) -> tuple[Config, np.ndarray, int]:
  """(config, genomes (b, G'), lane): the batch of :func:`training_lane`, filled with copies
  of the champion `genome` (in the genome space of the batch's config)."""
  from mjxevo import train

  host, b, lane = training_lane(cfg, membership, row, robot)
  genome = np.asarray(genome, np.float32)
  if host.controller.kind != cfg.controller.kind:
    import jax.numpy as jnp

    layout = _experiment(_sim_config(cfg)).controller.layout
    genome = np.asarray(train.to_host(layout, _experiment(_sim_config(host)), jnp.asarray(genome)))
  return host, np.repeat(genome[None], b, axis=0), lane


def _batches(
  cfg: Config,
  membership: Membership | None,
  genomes: np.ndarray,
  rows: Sequence[int],
  robots: Sequence[int],
):
  """[(config, batch, lanes)] to simulate for the champions `genomes` (rows `rows` among the
  run's seeds, scored at population indices `robots`), in order. MJX: each in its training
  batch. CPU MuJoCo: all in one batch, as they were always recorded there."""
  if cfg.sim.backend == 'mujoco':
    return [(cfg, genomes, range(len(genomes)))]
  out = []
  for genome, row, robot in zip(genomes, rows, robots):
    host, genomes_b, lane = training_batch(cfg, membership, genome, row, robot)
    out.append((host, genomes_b, [lane]))
  return out


def genome_size(cfg: Config) -> int:
  return _experiment(_sim_config(cfg)).controller.genome_size


def _unbatch(
  cfg: Config,
  traj,
  i: int,
  seed: int,
  every: int,
  generation: int,
  genome: np.ndarray,
  champion_lane: int,
) -> Recording:
  spec = _experiment(_sim_config(cfg)).spec
  return Recording(
    seed=int(seed),
    time=traj.time[i],
    qpos=traj.qpos[i],
    angles=traj.angles[i],
    ctrl=traj.ctrl[i],
    dt=every * cfg.sim.dt,
    every=every,
    fitness=float(traj.outcome.fitness[i]),
    diverged=bool(traj.outcome.diverged[i]),
    final_xy=traj.outcome.final_xy[i],
    leg_names=tuple(spec.leg_names),
    joint_names=tuple(spec.joint_names),
    controller=cfg.controller.kind,
    experiment=cfg.experiment,
    generation=int(generation),
    results_hash=cfg.results_hash(),
    genome=np.asarray(genome, np.float32),
    champion_lane=int(champion_lane),
  )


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
        raise runio.RunError(
          f'{path}: recording format {int(z["format"])}, this version reads '
          f'{FORMAT_VERSION}; record again with `mjxevo eval RUN --record`'
        )
      raw = {k: z[k] for k in Recording._fields}
  except FileNotFoundError:
    raise runio.RunError(f'{path}: no such recording') from None
  except (KeyError, ValueError, OSError, EOFError) as e:  # truncated, foreign, or older file
    raise runio.RunError(f'{path}: corrupt or not a recording ({type(e).__name__})') from None
  scalars = {
    'seed': int,
    'dt': float,
    'every': int,
    'fitness': float,
    'diverged': bool,
    'controller': str,
    'experiment': str,
    'generation': int,
    'results_hash': str,
    'champion_lane': int,
  }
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
    raise runio.RunError(
      f'seed {missing[0]}: not a seed of this run; seeds: {", ".join(map(str, available))}'
    )
  return [int(s) for s in seeds]


def record_run(
  run_dir: Path, every: int = 1, seeds: Sequence[int] | None = None, progress: bool = True
) -> dict[int, Recording]:
  """Re-simulates the champions of `run_dir` (all seeds, or `seeds`), each in its training
  batch (:func:`training_batch`), and saves each one."""
  run_dir = Path(run_dir)
  cfg, membership = runio.read_run(run_dir)
  champs = runio.load_champions(run_dir)  # cheap checks first: no champions, bad seed
  chosen = select_seeds(champs['seeds'], seeds)
  every = check_every(every, cfg.sim.steps)
  champs = runio.load_champions(run_dir, genome_size(cfg), cfg.evolution.population)
  # The row among all the run's seeds sets the lane, not the place among those chosen.
  rows = [list(champs['seeds']).index(s) for s in chosen]
  genomes, robots = champs['genomes'][rows], champs['lanes'][rows]
  out, n = {}, 0  # n: champions recorded, in the order chosen
  with _progress(len(chosen), f'record {run_dir.name}', progress) as bar:
    for host, genomes_b, lanes in _batches(cfg, membership, genomes, rows, robots):
      bar.set_postfix_str(f'{len(genomes_b)} robots × {cfg.sim.episode_s:g} s')
      traj = simulate(host, genomes_b, lanes, every)
      for i in range(len(lanes)):
        rec = _unbatch(
          cfg, traj, i, chosen[n], every, int(champs['generation']), genomes[n], robots[n]
        )
        save(path_for(run_dir, chosen[n]), rec)
        out[chosen[n]] = rec
        n += 1
        bar.update(1)
    bar.set_postfix_str('')
  return out


def _fresh(rec: Recording, cfg: Config, genome: np.ndarray, lane: int, every: int | None) -> bool:
  """Made of this champion (genome and lane: the elite's copy may beat the champion's score
  at another lane, the genome unchanged), under this config, at the rate asked (any if
  None)."""
  return (
    rec.results_hash == cfg.results_hash()
    and rec.genome.shape == genome.shape
    and bool(np.all(rec.genome == genome))
    and rec.champion_lane == int(lane)
    and (every is None or rec.every == every)
  )


def run_recordings(
  run_dir: Path, seeds: Sequence[int] | None = None, every: int | None = None, progress: bool = True
) -> dict[int, Recording]:
  """The champions' recordings of `run_dir`, recording those missing or stale first.

  `every` None accepts any sampling rate already on disk (1 where a recording is made).
  """
  run_dir = Path(run_dir)
  cfg = runio.read_config(run_dir)
  champs = runio.load_champions(run_dir)
  chosen = select_seeds(champs['seeds'], seeds)
  genomes = dict(zip(champs['seeds'].tolist(), champs['genomes']))
  lanes = dict(zip(champs['seeds'].tolist(), champs['lanes'].tolist()))
  out, todo = {}, []
  for seed in chosen:
    path = path_for(run_dir, seed)
    rec = None
    if path.is_file():
      try:
        rec = load(path)
      except runio.RunError:
        rec = None  # corrupt or older: recorded again below
    if rec is not None and _fresh(rec, cfg, genomes[seed], lanes[seed], every):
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
  """One episode of a configured controller (e.g. the hand-designed trot); not saved.
  Simulated alone, a batch of one, as `mjxevo eval` scores it (evaluate.evaluate_config)."""
  g = (
    np.zeros((1, genome_size(cfg)), np.float32)
    if genome is None
    else (np.asarray(genome, np.float32).reshape(1, -1))
  )
  every = check_every(every, cfg.sim.steps)
  return _unbatch(cfg, simulate(cfg, g, [0], every), 0, -1, every, -1, g[0], 0)
