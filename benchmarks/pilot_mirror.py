"""The mirror plane of the pilot's champions (benchmarks/NOTES.md §12f), on CPU MuJoCo.

The robot is mirror-symmetric (y → −y) and a modular network is equivariant, so from the
model's exact start float64 can keep a whole episode on the plane y = 0. For each champion
of ``ROOT/EXPERIMENT/CONTROLLER`` this prints the largest |y| of the body over the episode
from start 0 and from the study's start 1, and, for the champions that stay within
``--plane`` metres of the plane from start 0, its fitness after 8 mirror-symmetric pushes
(1e-6 on the body's x, z and pitch velocities) and after 8 lateral ones (1e-6 m/s on its y
velocity).

  python -m benchmarks.pilot_mirror ROOT [EXPERIMENT ...] [--plane 0.01]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.pilot_robust import CONTROLLERS, EXPERIMENTS, champions

SYMMETRIC_DOFS = (0, 2, 4)  # the free joint's x, z and pitch velocities: even under y → −y
LATERAL_DOF = 1  # its y velocity: odd
PUSHES, EPS = 8, 1e-6


def pushes(nv: int) -> np.ndarray:
  """(2·PUSHES, nv): PUSHES mirror-symmetric perturbations, then PUSHES lateral ones."""
  rng = np.random.default_rng(7)
  out = np.zeros((2 * PUSHES, nv))
  out[:PUSHES, SYMMETRIC_DOFS] = rng.standard_normal((PUSHES, len(SYMMETRIC_DOFS))) * EPS
  out[PUSHES:, LATERAL_DOF] = rng.standard_normal(PUSHES) * EPS
  return out


def run(root: Path, name: str, controller: str, plane: float):
  from mjxevo import runio, study, study_robust, train
  from mjxevo.sim import mujoco_cpu

  folder = root / name / controller
  z = champions(folder)
  genomes, seeds, saved = z['genomes'], z['seeds'], z['fitness']
  exp = train.make_experiment(runio.read_config(folder))
  nv, n = exp.sim.model.nv, len(genomes)
  starts = study_robust.starts_noise(study.from_dict({}), nv)[:2]
  tr = mujoco_cpu.record(
    exp.sim, np.repeat(genomes, 2, axis=0), every=10, dqvel=np.tile(starts, (n, 1))
  )
  y = np.abs(tr.qpos[..., 1]).max(-1).reshape(n, 2)
  for i in range(n):
    line = f'{name} {controller} seed {seeds[i]}: saved {saved[i]:.2f} m, max |y| start 0 '
    line += f'{y[i, 0]:.1e} m, start 1 {y[i, 1]:.1e} m'
    if y[i, 0] < plane:
      dq = pushes(nv)
      out = mujoco_cpu.evaluate(exp.sim, np.repeat(genomes[i : i + 1], len(dq), 0), dqvel=dq)
      f, off = out.fitness, np.abs(out.final_xy[:, 1])
      line += (
        f'; symmetric pushes {f[:PUSHES].min():.2f}–{f[:PUSHES].max():.2f} m '
        f'(|y| at the end ≤ {off[:PUSHES].max():.1e}), lateral {f[PUSHES:].min():.2f}–'
        f'{f[PUSHES:].max():.2f} m (≤ {off[PUSHES:].max():.1e})'
      )
    print(line, flush=True)


def main(argv: list[str]) -> int:
  ap = argparse.ArgumentParser(prog='python -m benchmarks.pilot_mirror', description=__doc__)
  ap.add_argument('root', type=Path)
  ap.add_argument('experiments', nargs='*', default=list(EXPERIMENTS))
  ap.add_argument('--plane', type=float, default=0.01, help='m: |y| that counts as on it')
  a = ap.parse_args(argv)
  for name in a.experiments:
    for c in CONTROLLERS:
      run(a.root, name, c, a.plane)
  return 0


if __name__ == '__main__':
  sys.exit(main(sys.argv[1:]))
