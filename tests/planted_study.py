"""A synthetic study folder for the study report's tests (test helpers, not the package's).

`make_study` writes a folder exactly as `mjxevo study` does (study.json, pieces.jsonl,
jobs/, robust/, hand/) with numbers and gaits chosen here, so every verdict, count and
'not measured' in tests/test_study_report.py and tests/test_study_gaits.py is known in
advance; nothing is simulated. Six seeds: the fewest with which a signed-rank test against
the hand can reach p < 0.05 (2/64). Flat: modular clearly above non-modular and hand
(reproduced); bumps: the reverse (reversed), and three of six modular champions switch from
bound to trot at the first wall (§4.3, Fig. 8). Modular champions trot, non-modular ones
have a locked leg (§4.2).
"""

import json
from pathlib import Path

import numpy as np
from planted import append_metrics

from mjxevo import config, runio

SEEDS = [0, 1, 2, 3, 4, 5]
STARTS = 8
DT_REC = 0.1
DURATION = 20.0
TROT = (0.0, 0.5, 0.5, 0.0)
BOUND = (0.0, 0.0, 0.5, 0.5)
LEVELS = {  # robust fitness of each seed's champion, m
  ('flat', 'modular'): [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
  ('flat', 'nonmodular'): [2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
  ('bumps', 'modular'): [2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
  ('bumps', 'nonmodular'): [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
}
HAND = {'flat': 6.5, 'bumps': 12.0}
REACHED = {'flat': 4, 'bumps': 3}  # generations completed; the study plans 6
SWITCHERS = (0, 1, 2)  # bumps modular seeds that switch bound -> trot at 10 s
WALL_T = 10.0 - 0.95  # x = t m/s reaches bump_first - (body_length/2 + leg_length)


WAVE = (0.0, 0.0, 1 / 3, 1 / 3, 2 / 3, 2 / 3)  # §4.4, the hexapod's longitudinal wave
LEG_NAMES = {4: ['LF', 'RF', 'LR', 'RR'], 6: ['LF', 'RF', 'LM', 'RM', 'LR', 'RR']}


def legs(phase_fn, t, locked=()):
  """(T, L, 1) angles of legs turning full circles at 1 Hz with phases phase_fn(t) (T, L)."""
  a = 2 * np.pi * (t[:, None] + phase_fn(t))
  for leg in locked:
    a[:, leg] = 0.3
  return a[:, :, None]


def hips(phases, t, locked=()):
  """(T, 4, 2) universal hips (§4.5) swinging ±0.4 rad, the lateral angle a quarter period
  behind the longitudinal one (the hand-designed trot's)."""
  u = t[:, None] + np.asarray(phases)[None, :]
  a = 0.4 * np.stack([np.sin(2 * np.pi * u), np.sin(2 * np.pi * (u - 0.25))], axis=2)
  for leg in locked:
    a[:, leg] = 0.1
  return a


def gait_angles(experiment, controller, seed, t):
  locked = (0,) if controller == 'nonmodular' else ()
  if experiment == 'universal':
    return hips(TROT, t, locked)
  if experiment == 'hexapod':
    return legs(lambda t: np.array(WAVE)[None, :], t, locked)
  if experiment == 'bumps' and seed in SWITCHERS and not locked:
    return legs(lambda t: np.where(t[:, None] < 10.0, BOUND, TROT), t)
  return legs(lambda t: np.array(TROT)[None, :], t, locked)


def _arrays(angles):
  return dict(
    dt_record=np.float64(DT_REC),
    leg_names=np.array(LEG_NAMES[angles.shape[-2]]),
    joint_names=np.array(['pitch', 'roll'] if angles.shape[-1] == 2 else ['hip']),
    hip=np.array('universal' if angles.shape[-1] == 2 else 'hinge'),
    starts=np.int64(STARTS),
    eps=np.float64(1e-6),
  )


def robust_file(path, experiment, generation, levels=LEVELS, recorded=True):
  """A robust file as study_robust.robust_eval writes it; without start 0's trajectories (time,
  angles, xy) where not ``recorded`` (a generation neither a milestone nor the last)."""
  t = np.arange(int(DURATION / DT_REC)) * DT_REC
  rows = [(c, s) for c in ('modular', 'nonmodular') for s in SEEDS]
  spread = np.linspace(-0.3, 0.3, STARTS)
  fit = np.array([levels[experiment, c][s] + spread for c, s in rows], np.float32)
  xy = np.stack([t, 0 * t], axis=1)
  angles = np.stack([gait_angles(experiment, c, s, t) for c, s in rows]).astype(np.float32)
  record = dict(
    time=t.astype(np.float32), angles=angles, xy=np.stack([xy] * len(rows)).astype(np.float32)
  )
  np.savez(
    path,
    generation=np.int64(generation),
    controllers=np.array([c for c, _ in rows]),
    seeds=np.array([s for _, s in rows]),
    saved=fit.max(axis=1) + 3.0,
    fitness=fit,
    diverged=np.zeros(fit.shape, bool),
    final_xy=np.zeros((len(rows), STARTS, 2), np.float32),
    **(record if recorded else {}),
    **_arrays(angles),
  )


def make_study(
  root: Path, levels=LEVELS, hand=HAND, reached=REACHED, unrecorded=(), milestones=(2, 4, 6)
) -> Path:
  """The synthetic study; robust files of the generations in ``unrecorded`` without start
  0's trajectories."""
  spec = {
    'name': 'synthetic',
    'experiments': list(reached),
    'controllers': ['modular', 'nonmodular'],
    'seeds': SEEDS,
    'generations': 6,
    'population': 8,
    'episode_s': DURATION,
    'dt': 0.01,
    'milestones': list(milestones),
    'robust_every': 2,
    'robust_starts': STARTS,
    'robust_eps': 1e-6,
    'record_every': 5,
    'overrides': [],
    'format': 1,
  }
  root.mkdir(parents=True)
  (root / 'study.json').write_text(json.dumps(spec))
  piece = {
    'started': '2026-12-17T10:00:00Z',
    'ended': '2026-12-17T10:09:00Z',
    'budget_s': 540,
    'wall_s': 530.0,
    'device': 'cpu',
    'backend': 'cpu',
    'jax': '0.10.2',
    'mujoco': '3.3',
    'mujoco_mjx': '3.3',
    'revision': 'abc123',
    'host': 'testhost',
    'cpu': 'GenuineIntel avx512',
    'stopped': 'budget',
    'jobs': [
      {
        'experiment': e,
        'from': 0,
        'to': reached[e],
        'seconds': 100.0,
        'compile_s': 20.0,
        'robust': [2] + [4] * (reached[e] >= 4),
      }
      for e in spec['experiments']
    ],
  }
  (root / 'pieces.jsonl').write_text(json.dumps(piece) + '\n')
  for e in spec['experiments']:
    cfg = config.from_dict(
      {'experiment': e, 'terrain': {'kind': 'bumps' if e == 'bumps' else 'flat'}}
    )
    for c in spec['controllers']:
      run_dir = root / 'jobs' / e / c
      run_dir.mkdir(parents=True)
      runio.write_config(run_dir, cfg, '<mujoco/>')
      level = levels[e, c]
      append_metrics(
        run_dir,
        [
          {
            'generation': g,
            'seed': s,
            'best': level[s],
            'champion': level[s] * (g + 1) / 4,
            'mean': 1.0,
            'std': 0.5,
            'diverged': 0,
            'seconds': 1.0,
            'steps_per_s': 1e3,
          }
          for g in range(reached[e])
          for s in SEEDS
        ],
      )
    (root / 'robust' / e).mkdir(parents=True)
    for g in range(2, reached[e] + 1, 2):
      robust_file(root / 'robust' / e / f'g{g:04d}.npz', e, g, levels, g not in unrecorded)
    (root / 'hand').mkdir(exist_ok=True)
    t = np.arange(int(DURATION / DT_REC)) * DT_REC
    angles = gait_angles(e, 'modular', len(SEEDS), t)[None]
    if e in ('flat', 'bumps'):  # in step for 5 s, then its trot: the census reads the trot
      angles = legs(lambda t: np.where(t[:, None] < 5.0, 0.0, TROT), t)[None]
    np.savez(
      root / 'hand' / f'{e}.npz',
      fitness=hand[e] + np.linspace(-0.4, 0.4, STARTS),
      diverged=np.zeros(STARTS, bool),
      final_xy=np.tile([hand[e], 0.5], (STARTS, 1)),
      time=t,
      angles=angles,
      xy=np.zeros((1, t.size, 2)),
      **_arrays(angles),
    )
  return root


def swapped(study, experiment):
  """The study with the controllers' robust numbers exchanged on one experiment."""
  robust = {}
  for g, rob in study.robust[experiment].items():
    c = rob['controllers']
    robust[g] = {**rob, 'controllers': np.where(c == 'modular', 'nonmodular', 'modular')}
  return study._replace(robust={**study.robust, experiment: robust})
