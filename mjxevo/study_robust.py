"""Robust champion fitness (§4.1's champions judged on perturbed starts): each kept champion
of a study job, and the hand-designed controller, re-evaluated on the study's starts.

A float32 episode is chaotic: the last bit of a lane's round-off moves a champion's fitness
by tens of percent, so its saved training score is one lucky draw. Each kept champion (every
``robust_every``-th generation's, and the last) is re-evaluated from ``robust_starts``
initial states whose joint velocities differ by ``robust_eps``·N(0, 1) (start 0
unperturbed; the same starts for every champion and for the hand-designed controller), and
judged by the median over them.
Perturbed starts rather than the lanes of a training-shaped batch: lane round-off is a
property of one compiled program (batch size, backend, XLA version), whereas a perturbed
start asks what the controller does near its initial condition on any backend, and it is the
measure the hand-designed baselines were calibrated with (benchmarks/NOTES.md §2d).

Writes STUDY/robust/<experiment>/gNNNN.npz and STUDY/hand/<experiment>.npz (the layout:
mjxevo/study.py); study.run calls it after each job's share of a piece.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import runio
from mjxevo.config import Config
from mjxevo.runio import RunError
from mjxevo.study import (
  CONTROLLERS,
  StudyConfig,
  hand_path,
  history_path,
  npz_bytes,
  robust_path,
  write_json,
)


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
    npz_bytes(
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
  write_json(path.with_suffix('.config.json'), runio.config_doc(hand))
  runio.atomic_write_bytes(
    path,
    npz_bytes(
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
