"""Does the census read what the champions do? Two checks of study_gaits' census
(benchmarks/NOTES.md §4h), on CPU MuJoCo (float64), from a study's champions of GENERATION.

The recording's rate. A study records start 0 every ``record_every`` control steps (0.05 s:
Nyquist 10 Hz), and gait.analyze caps its harmonic fit at that limit. This re-simulates each
champion's start 0 sampled after every step and prints the census gait
(study_gaits.steady_gait) of that one trajectory read at every step and at the recording's
rate, beside the dominant leg frequency and the GPU census's label (a chaotic episode leaves
the GPU's float32 one, so the trajectory is compared with itself).

The start (``--starts N``). The census reads one start; a symmetric controller may settle in
another gait from another. This reads the census gait of each champion from the study's
first N starts (study_robust.starts_noise: start 0 and N - 1 perturbed by 1e-6), sampled as
recorded, and prints how many are named and which gaits; on the bumps also how many starts
switch between named gaits at the first wall (study_gaits.switch_at_wall, claim 12's rule).

The changes (``--changes N``). Claim 12's rule reads the first wall only. This lists every
change from one named gait to another within the census's part, from the first N starts,
with the body's |xy|∞ then and, on the bumps, the nearest time the robot came within reach
of a wall (each wall, not only the first): the same count on flat ground is the control.

  python -m benchmarks.census_sampling STUDY EXPERIMENT GENERATION [--controller modular]
  python -m benchmarks.census_sampling STUDY EXPERIMENT GENERATION --starts 8
  python -m benchmarks.census_sampling STUDY EXPERIMENT GENERATION --changes 16
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
from pathlib import Path
from typing import NamedTuple

import numpy as np


def dominant_hz(angles: np.ndarray, dt: float) -> float:
  """The highest peak of joint 0's power summed over the legs (gait_fit.leg_signal, Hann),
  in Hz."""
  from mjxevo.analysis import gait_fit

  power = 0.0
  for leg in range(angles.shape[1]):
    x, _ = gait_fit.leg_signal(angles[:, leg, 0])  # complex for a leg turning full circles
    power = power + np.abs(np.fft.fft(x * np.hanning(len(x)))[: len(x) // 2 + 1]) ** 2
  f = np.fft.rfftfreq(len(angles), dt)
  return float(f[1 + int(np.argmax(power[1:]))])


def _robust_file(root: Path, experiment: str, generation: int) -> dict:
  from mjxevo import study
  from mjxevo.analysis import study_gaits

  rob = dict(np.load(study.robust_path(root, experiment, generation)))
  if not study_gaits.recorded(rob):
    raise SystemExit(f'{experiment} generation {generation}: its robust file keeps no recording')
  return rob


class Episodes(NamedTuple):
  """The champions of one controller from the study's first starts, sampled after every step."""

  seeds: np.ndarray  # (n,)
  dt: float
  time: np.ndarray  # (T,) s
  angles: np.ndarray  # (n, starts, T, legs, joints)
  xy: np.ndarray  # (n, starts, T, 2) the body's position
  wall: tuple[float, float] | None  # study_gaits.wall_rule of the job; None on flat ground
  walls: tuple[float, ...]  # study_gaits.wall_reaches of the job: every wall; () on flat


def _on_cpu(root: Path, experiment: str, generation: int, controller: str, starts: int):
  """Episodes of the controller's champions of ``generation`` from the study's first
  ``starts`` starts."""
  from mjxevo import runio, study, study_robust, train
  from mjxevo.analysis import study_gaits
  from mjxevo.sim import mujoco_cpu

  folder = study.job_dir(root, experiment) / controller
  cfg = runio.read_config(folder)
  cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, backend='mujoco'))
  exp = train.make_experiment(cfg)
  with np.load(study.history_path(root, experiment, controller, generation)) as z:
    genomes, seeds = z['genomes'], z['seeds']
  noise = study_robust.starts_noise(study.from_dict({}), exp.sim.model.nv)[:starts]
  n = len(genomes)
  tr = mujoco_cpu.record(
    exp.sim, np.repeat(genomes, starts, axis=0), every=1, dqvel=np.tile(noise, (n, 1))
  )
  angles, xy = np.asarray(tr.angles), np.asarray(tr.qpos[..., :2])
  job = runio.read_json(folder / 'config.json')['config']
  return Episodes(
    seeds,
    float(exp.cfg.sim.dt),
    np.asarray(tr.time)[0],
    angles.reshape(n, starts, *angles.shape[1:]),
    xy.reshape(n, starts, *xy.shape[1:]),
    study_gaits.wall_rule(job),
    study_gaits.wall_reaches(job),
  )


def run(root: Path, experiment: str, generation: int, controllers: list[str]):
  """The recording's rate: start 0 read at every step and at the recording's rate."""
  from mjxevo.analysis import study_gaits

  rob = _robust_file(root, experiment, generation)
  gpu = {(str(g.controller), g.seed): g.label for g in study_gaits.gaits_of_file(rob)}
  names = [str(n) for n in rob['leg_names']]
  dt_record = float(rob['dt_record'])
  print(f'{experiment}, generation {generation}: start 0 on CPU MuJoCo, read every step and')
  print(f'every {dt_record:g} s as recorded; GPU: the census of the study robust file')
  print(f'controller seed | Hz | every step | every {dt_record:g} s | GPU census')
  for c in controllers:
    ep = _on_cpu(root, experiment, generation, c, 1)
    dt, every = ep.dt, int(round(dt_record / ep.dt))
    for i, seed in enumerate(ep.seeds):
      a = ep.angles[i, 0]
      full = study_gaits.steady_gait(a, dt, names).label
      coarse = study_gaits.steady_gait(a[every - 1 :: every], dt * every, names).label
      half = a[len(a) // 2 :]
      print(
        f'{c} {int(seed)} | {dominant_hz(half, dt):.1f} | {full} | {coarse} | '
        f'{gpu.get((c, int(seed)), "-")}'
      )


def run_starts(root: Path, experiment: str, generation: int, controllers: list[str], n: int):
  """The start: each champion's census gait from the study's first ``n`` starts."""
  from mjxevo.analysis import study_gaits

  rob = _robust_file(root, experiment, generation)
  gpu = {(str(g.controller), g.seed): g for g in study_gaits.gaits_of_file(rob)}
  names = [str(n) for n in rob['leg_names']]
  dt_record = float(rob['dt_record'])
  print(f'{experiment}, generation {generation}: the census gait from {n} starts on CPU MuJoCo')
  print('controller seed | named starts | gaits (starts) | GPU census (start 0)')
  for c in controllers:
    ep = _on_cpu(root, experiment, generation, c, n)
    every = int(round(dt_record / ep.dt))
    dt, time = ep.dt * every, ep.time[every - 1 :: every]
    named, switched = [], []
    for i, seed in enumerate(ep.seeds):
      angles = ep.angles[i, :, every - 1 :: every]
      rows = [study_gaits.steady_gait(a, dt, names) for a in angles]
      k = sum(r.named and not r.locked for r in rows)
      named.append(k)
      gaits = collections.Counter(r.label for r in rows).most_common()
      g0 = gpu.get((c, int(seed)))
      line = f'{c} {int(seed)} | {k}/{n} | ' + ', '.join(f'{g} {m}' for g, m in gaits)
      line += f' | {g0.label if g0 else "-"}'
      if ep.wall is not None:  # §4.3, Fig. 8: the gait switch at the first wall, each start
        walls = [
          study_gaits.switch_at_wall(
            time,
            ep.xy[i, j, every - 1 :: every],
            study_gaits.gait_of(a, dt, names, window_s=study_gaits.SWITCH_WINDOW_S).rep,
            ep.wall[1],
          )
          for j, a in enumerate(angles)
        ]
        at = [f'{w["before"]}→{w["after"]}' for w in walls if w['status'] == 'switch']
        switched.append(len(at))
        line += f' | at the wall: {len(at)}/{n} switch' + (f' ({", ".join(at)})' if at else '')
      print(line)
    print(
      f'{c}: {sum(k > n / 2 for k in named)} of {len(named)} champions named on most starts; '
      f'{sum(named)} of {n * len(named)} starts named'
      + (
        f'; {sum(s > 0 for s in switched)} champions switch gait at the first wall from some '
        f'start, {sum(switched)} of {n * len(switched)} starts'
        if switched
        else ''
      )
    )


class Change(NamedTuple):
  """One change between named gaits: its time (s), labels, the body's |xy|∞ then (m), and
  the wall reached nearest in time: its reach threshold (m) and when (s); None without one."""

  time: float
  from_label: str
  to_label: str
  cheb: float
  wall: float | None
  wall_time: float | None


def named_changes(time, xy, rep, walls) -> list[Change]:
  """The changes of `rep` (a gait.GaitReport on `time`'s clock, or None) from one named gait
  to another, with |xy|∞ at each and the wall (of the reach thresholds `walls`, m) that the
  body first came within reach of nearest in time."""
  from mjxevo.analysis import gait

  time = np.asarray(time, float)
  cheb = np.max(np.abs(np.asarray(xy, float)), axis=1)
  reached = [(w, float(time[np.argmax(cheb >= w)])) for w in walls if (cheb >= w).any()]
  rows = []
  for ch in rep.changes if rep is not None else ():
    if gait.IRREGULAR in (ch.from_label, ch.to_label):
      continue
    k = min(int(np.searchsorted(time, ch.time)), len(cheb) - 1)
    w, t = min(reached, key=lambda r: abs(ch.time - r[1])) if reached else (None, None)
    rows.append(Change(ch.time, ch.from_label, ch.to_label, float(cheb[k]), w, t))
  return rows


def run_changes(root: Path, experiment: str, generation: int, controllers: list[str], n: int):
  """Every named-to-named gait change in the census part from the first ``n`` starts, with
  |xy|∞ and, on the bumps, the nearest time the body came within reach of a wall."""
  from mjxevo.analysis import study_gaits

  rob = _robust_file(root, experiment, generation)
  names = [str(n) for n in rob['leg_names']]
  dt_record = float(rob['dt_record'])
  print(f'{experiment}, generation {generation}: changes between named gaits in the census part')
  part = f'{1 - study_gaits.CENSUS_FROM:.0%}'
  print(f'(the last {part} of the episode) from {n} starts on CPU MuJoCo')
  for c in controllers:
    ep = _on_cpu(root, experiment, generation, c, n)
    every = int(round(dt_record / ep.dt))
    dt, time = ep.dt * every, ep.time[every - 1 :: every]
    near_s = study_gaits.SWITCH_WINDOW_S  # one window of the switch rule
    changes, near_wall, per_seed = 0, 0, collections.Counter()
    for i, seed in enumerate(ep.seeds):
      for j in range(n):
        rep = study_gaits.steady_gait(ep.angles[i, j, every - 1 :: every], dt, names).rep
        for ch in named_changes(time, ep.xy[i, j, every - 1 :: every], rep, ep.walls):
          changes += 1
          per_seed[int(seed)] += 1
          line = f'{c} {int(seed)} start {j}: {ch.from_label}→{ch.to_label} at {ch.time:.1f} s, '
          line += f'|xy|∞ {ch.cheb:.2f} m'
          if ch.wall is not None:
            near_wall += abs(ch.time - ch.wall_time) <= near_s
            line += f'; nearest wall reached at {ch.wall_time:.1f} s '
            line += f'({ch.time - ch.wall_time:+.1f} s; reach {ch.wall:.2f} m)'
          print(line)
    print(
      f'{c}: {changes} changes from {n * len(ep.seeds)} starts '
      f'({", ".join(f"seed {s}: {m}" for s, m in sorted(per_seed.items())) or "none"})'
      + (f'; {near_wall} within {near_s:g} s of reaching a wall' if ep.walls else '')
    )


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument('study', type=Path)
  p.add_argument('experiment')
  p.add_argument('generation', type=int)
  p.add_argument('--controller', action='append', choices=('modular', 'nonmodular'))
  p.add_argument('--starts', type=int, default=0, help='the census from this many starts')
  p.add_argument('--changes', type=int, default=0, help='gait changes from this many starts')
  a = p.parse_args(argv)
  controllers = a.controller or ['modular', 'nonmodular']
  if a.changes:
    run_changes(a.study, a.experiment, a.generation, controllers, a.changes)
  elif a.starts:
    run_starts(a.study, a.experiment, a.generation, controllers, a.starts)
  else:
    run(a.study, a.experiment, a.generation, controllers)


if __name__ == '__main__':
  main()
