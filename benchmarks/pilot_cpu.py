"""A CPU pilot of §4's first claims while no GPU is to be had: modular against non-modular
evolution on one experiment (flat ground by default) at the quick preset's budget
(population 64, 20 s episodes, 30 generations: a third of the paper's population and
episode, 6 % of its generations) unless OVERRIDES say otherwise, on CPU MuJoCo, six seeds
each, with the hand-designed controller's fitness over the same episodes and the
champions' gaits beside them.

A direction, not the reproduction: the study (`mjxevo study`, benchmarks/reproduction/)
runs the paper's budget on a GPU and judges on robust figures. On CPU MuJoCo (float64, one
simulation per robot) a champion's saved score is its episode's, with no lane to be lucky in.

  python -m benchmarks.pilot_cpu OUT_DIR [EXPERIMENT [OVERRIDES...]]

trains what is missing, then tables. OVERRIDES change the budget for both controllers and
the hand-designed one alike (e.g. ``evolution.generations=100``, ``sim.episode_s=60``,
``evolution.population=200``; ``seeds=[6,7,8,9]`` trains other seeds than 0–5, into a
folder of their own); a run folder that holds fewer generations than asked is
resumed to them (``loop.run``'s resume: the numbers of a run never stopped), so one
OUT_DIR grows with its budget. The table lists generations 10, 20, 30, 50, 100, 250 and
the last one reached.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from mjxevo import runio

SEEDS = [0, 1, 2, 3, 4, 5]
CONTROLLERS = ('modular', 'nonmodular')
COMMON = ['preset=quick', 'sim.backend=mujoco', 'run.progress=false']
MILESTONES = (10, 20, 30, 50, 100, 250)  # generations completed, tabled with the last


def mjxevo(*args) -> str:
  out = subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', *args], capture_output=True, text=True, check=True
  )
  return out.stdout


def train(root: Path, experiment: str, controller: str, overrides: list[str]) -> Path:
  """Trains (or resumes) ``root/controller`` to the budget the overrides ask for (seeds
  0–5 unless a ``seeds=[…]`` override names others)."""
  run = root / controller
  seeds = (
    []
    if any(o.startswith('seeds=') for o in overrides)
    else ['seeds=[' + ','.join(map(str, SEEDS)) + ']']
  )
  args = [f'experiment={experiment}', f'controller={controller}', *seeds]
  resume = ['resume=true'] if (run / 'config.json').is_file() else []
  mjxevo('train', *COMMON, *args, *overrides, *resume, f'hydra.run.dir={run}')
  return run


def champion_curves(run: Path) -> np.ndarray:
  """(seeds, generations) champion fitness from metrics.jsonl, seeds in the run's order."""
  seeds = list(runio.read_config(run).run.seeds)
  rows = runio.read_metrics(run)
  g = max(r['generation'] for r in rows) + 1
  out = np.full((len(seeds), g), np.nan)
  for r in rows:
    out[seeds.index(r['seed']), r['generation']] = r['champion']
  return out


def main(root: Path, experiment: str = 'flat', overrides: list[str] = ()):
  from mjxevo.analysis.study_stats import mwu

  root.mkdir(parents=True, exist_ok=True)
  runs = {c: train(root, experiment, c, list(overrides)) for c in CONTROLLERS}
  curves = {c: champion_curves(run) for c, run in runs.items()}
  cfg = runio.read_config(runs['modular'])
  episode_s, population = cfg.sim.episode_s, cfg.evolution.population
  last = curves['modular'].shape[1]
  at = [g for g in MILESTONES if g < last] + [last]
  hand = mjxevo(
    'eval', f'experiment={experiment}', 'controller=hand', *COMMON[:-1], *overrides, '--json'
  )
  hand = json.loads(hand.strip().splitlines()[-1])['fitness'][0]
  print(f'{experiment}: population {population}, {episode_s:g} s episodes, {last} generations')
  print(f'{experiment}: hand-designed controller, {episode_s:g} s on CPU MuJoCo: {hand:.2f} m')
  print('| generations | modular: median [min, max] | non-modular: median [min, max] | p (MWU) |')
  print('| --- | --- | --- | --- |')
  for g in at:
    m, n = (curves[c][:, g - 1] for c in CONTROLLERS)
    p, sign = mwu(m, n)
    cells = [f'{np.median(x):.2f} [{x.min():.2f}, {x.max():.2f}]' for x in (m, n)]
    higher = {1: 'modular', -1: 'non-modular', 0: 'neither'}[sign]
    print(f'| {g} | {cells[0]} | {cells[1]} | {p:.3f} ({higher} higher) |')
  for c in CONTROLLERS:
    print(f'{c} champions at generation {last}:', np.round(curves[c][:, last - 1], 2).tolist())
    gaits = json.loads(mjxevo('gait', str(runs[c]), '--json'))
    print(
      f'{c} gaits:', [(r['seed'], r['label'], (r['report'] or {}).get('locked')) for r in gaits]
    )


if __name__ == '__main__':
  main(Path(sys.argv[1]), *sys.argv[2:3], sys.argv[3:])
