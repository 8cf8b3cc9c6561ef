"""Does the census's sampling resolve the gaits it names? (benchmarks/NOTES.md §4h)

A study records start 0 every ``record_every`` control steps (0.05 s: Nyquist 10 Hz), and
gait.analyze caps its harmonic fit at that limit. For each champion of STUDY's robust file
of GENERATION this re-simulates start 0 on CPU MuJoCo (float64; a chaotic episode leaves
the GPU's float32 one, so its gait is compared with itself) sampled after every step, and
prints the census gait (study_gaits.steady_gait) of that one trajectory read at every step
and at every ``record_every``-th, beside the dominant leg frequency and the GPU census's
label.

  python -m benchmarks.census_sampling STUDY EXPERIMENT GENERATION [--controller modular]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np


def dominant_hz(angles: np.ndarray, dt: float) -> float:
  """The highest peak of joint 0's power summed over the legs (gait._leg_signal, Hann),
  in Hz."""
  from mjxevo.analysis import gait

  power = 0.0
  for leg in range(angles.shape[1]):
    x, _ = gait._leg_signal(angles[:, leg, 0])
    power = (
      power + np.abs(np.fft.fft(x * np.hanning(len(x)))[: len(x) // 2 + 1]) ** 2
    )  # x may be complex
  f = np.fft.rfftfreq(len(angles), dt)
  return float(f[1 + int(np.argmax(power[1:]))])


def run(root: Path, experiment: str, generation: int, controllers: list[str]):
  from mjxevo import runio, study, train
  from mjxevo.analysis import study_gaits
  from mjxevo.sim import mujoco_cpu

  rob = dict(np.load(study.robust_path(root, experiment, generation)))
  if not study_gaits.recorded(rob):
    raise SystemExit(f'{experiment} generation {generation}: its robust file keeps no recording')
  gpu = {(str(g.controller), g.seed): g.label for g in study_gaits.gaits_of_file(rob)}
  names = [str(n) for n in rob['leg_names']]
  dt_record = float(rob['dt_record'])
  print(f'{experiment}, generation {generation}: start 0 on CPU MuJoCo, read every step and')
  print(f'every {dt_record:g} s as recorded; GPU: the census of the study robust file')
  print(f'controller seed | Hz | every step | every {dt_record:g} s | GPU census')
  for c in controllers:
    folder = study.job_dir(root, experiment) / c
    cfg = runio.read_config(folder)
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, backend='mujoco'))
    exp = train.make_experiment(cfg)
    with np.load(study.history_path(root, experiment, c, generation)) as z:
      genomes, seeds = z['genomes'], z['seeds']
    tr = mujoco_cpu.record(exp.sim, genomes, every=1)
    dt = float(exp.cfg.sim.dt)
    every = int(round(dt_record / dt))
    for i, seed in enumerate(seeds):
      a = np.asarray(tr.angles[i])
      full = study_gaits.steady_gait(a, dt, names).label
      coarse = study_gaits.steady_gait(a[every - 1 :: every], dt * every, names).label
      half = a[len(a) // 2 :]
      print(
        f'{c} {int(seed)} | {dominant_hz(half, dt):.1f} | {full} | {coarse} | '
        f'{gpu.get((c, int(seed)), "-")}'
      )


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument('study', type=Path)
  p.add_argument('experiment')
  p.add_argument('generation', type=int)
  p.add_argument('--controller', action='append', choices=('modular', 'nonmodular'))
  a = p.parse_args(argv)
  run(a.study, a.experiment, a.generation, a.controller or ['modular', 'nonmodular'])


if __name__ == '__main__':
  main()
