"""Gaits of a study's recorded champions: the census (§4.2, §4.4, §4.5; the second half of
the episode) and the switch at the first wall (§4.3, Fig. 8; the whole episode), from
mjxevo.analysis.gait on each champion's start 0.

Pure functions of the arrays of robust/ and hand/ files (study_data reads them) and of a
job's config.json document; nothing is simulated. A robust file keeps start 0's recording
(RECORDING) only at the study's milestones and last generation (study.StudyConfig.recorded):
the others have no gaits to read, and give none.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjxevo.analysis import gait, report

CENSUS_FROM = 0.5  # the census reads start 0's episode from this fraction on: its steady state
SWITCH_WINDOW_S = 5.0  # sliding windows of the gait switch (gait.analyze's smallest default)
AFTER_S = 10.0  # the gait after the wall: first named window starting within this of it
NO_MOTION = 'no leg completes 2 cycles'
RECORDING = ('time', 'angles', 'xy')  # start 0's trajectories in a robust (or hand) file


def recorded(rob) -> bool:
  """Whether a robust file holds start 0's trajectories (RECORDING)."""
  return all(k in rob for k in RECORDING)


class ChampionGait(NamedTuple):
  """The gait of one champion's start-0 recording in a robust (or hand) file."""

  controller: str
  seed: int
  label: str  # report.gait_label: a named gait, 'bound→trot', or 'irregular'
  locked: tuple  # legs gait.analyze found locked
  fixed_joints: int  # (leg, joint) pairs whose range over the recording read < MIN_AMPLITUDE
  rep: gait.GaitReport | None
  note: str

  @property
  def analysed(self) -> bool:
    """A gait was read, or the legs barely move (a result); not: NaN angles, too short."""
    return self.rep is not None or self.note == NO_MOTION

  @property
  def named(self) -> bool:
    return self.label != gait.IRREGULAR and gait.IRREGULAR not in self.label.split('→')

  @property
  def crippled(self) -> bool:
    return not self.named or bool(self.locked)


def gait_of(angles, dt, leg_names, controller='', seed=-1, window_s=None) -> ChampionGait:
  """gait.analyze of a (T, legs, joints) recording. Legs that barely move are a result (a
  crippled gait, §4.2, §4.5), labelled irregular with their locked legs, not an error; a
  recording gait.analyze cannot read (NaN, too few samples) keeps its reason in `note`."""
  a = np.asarray(angles, float)
  fixed = int(np.sum(np.ptp(a, axis=0) < gait.MIN_AMPLITUDE)) if a.size else 0
  try:
    rep = gait.analyze(a, dt, list(leg_names), window_s=window_s)
  except ValueError as e:
    if window_s is not None and isinstance(e, gait.WindowTooShort):
      return gait_of(a, dt, leg_names, controller, seed, None)
    note = NO_MOTION if isinstance(e, gait.TooShort) else str(e)
    legs = (
      tuple(str(n) for n, r in zip(leg_names, np.ptp(a[..., 0], axis=0)) if r < gait.MIN_AMPLITUDE)
      if a.ndim == 3
      else ()
    )
    return ChampionGait(controller, seed, gait.IRREGULAR, legs, fixed, None, note)
  return ChampionGait(controller, seed, report.gait_label(rep), rep.locked, fixed, rep, '')


def steady_gait(angles, dt, leg_names, controller='', seed=-1) -> ChampionGait:
  """The census's gait: `gait_of` the recording's last (1 - CENSUS_FROM) share, its steady
  state. Start 0 begins with every leg alike, so a modular controller's replicated module
  starts in step (a pronk) and its legs take seconds to reach the gait they keep; read over
  the whole episode, that start-up would make each such champion a switch or irregular. On
  the bumps the share holds the walls (most champions reach the first after 30 s): there it
  is the gait on them; `switching` reads the change at the first wall. Its windows and
  changes are on the episode's clock, as report.analyze's from a time on."""
  a = np.asarray(angles)
  i0 = int(len(a) * CENSUS_FROM)
  g = gait_of(a[i0:], dt, leg_names, controller, seed)
  return g._replace(rep=gait.offset(g.rep, i0 * dt)) if g.rep is not None else g


def gaits_of_file(rob: dict) -> list[ChampionGait]:
  """The census gait (`steady_gait`) of each champion of a robust file; none for a file
  without a recording."""
  if not recorded(rob):
    return []
  names = [str(n) for n in rob['leg_names']]
  return [
    steady_gait(rob['angles'][i], float(rob['dt_record']), names, str(c), int(s))
    for i, (c, s) in enumerate(zip(rob['controllers'], rob['seeds']))
  ]


CENSUS_ORDER = (
  'pronk',
  'pace',
  'bound',
  'trot',
  'walk',
  'walk-reverse',
  'tripod',
  'wave',
  'wave-antiphase',
  'wave-reverse',
  'wave-antiphase-reverse',
  'switch',
  'irregular',
)


def census(rows: list[ChampionGait]) -> dict:
  """Counts per gait ('switch' for a sequence), of locked legs, fixed joints and crippled,
  over the champions whose recording could be analysed ('unanalysed': NaN, too short)."""
  counts = {k: 0 for k in CENSUS_ORDER}
  skipped = [r for r in rows if not r.analysed]
  rows = [r for r in rows if r.analysed]
  for r in rows:
    key = 'switch' if '→' in r.label and r.named else (r.label if r.named else 'irregular')
    counts[key] = counts.get(key, 0) + 1
  return {
    'n': len(rows),
    'gaits': counts,
    'named': sum(r.named for r in rows),
    'locked_leg': sum(bool(r.locked) for r in rows),
    'fixed_joint': sum(r.fixed_joints > 0 for r in rows),
    'crippled': sum(r.crippled for r in rows),
    'unanalysed': len(skipped),
    'notes': sorted({r.note for r in skipped}),
  }


# --------------------------------------------------------------------------- gait switch


def wall_rule(cfg: dict) -> tuple[float, float] | None:
  """(bump_first, reach threshold) of a bumps config (§4.3), or None for flat ground."""
  terrain, robot = cfg.get('terrain', {}), cfg.get('robot', {})
  if terrain.get('kind') != 'bumps':
    return None
  first = float(terrain.get('bump_first', 10.0))
  margin = 0.5 * float(robot.get('body_length', 1.0)) + float(robot.get('leg_length', 0.45))
  return first, first - margin


def wall_reaches(cfg: dict) -> tuple[float, ...]:
  """The reach threshold (|xy|∞, m) of every wall of a bumps config, as `wall_rule` gives the
  first's; () for flat ground."""
  rule = wall_rule(cfg)
  if rule is None:
    return ()
  t = cfg['terrain']
  spacing = float(t.get('bump_spacing', 5.0))
  return tuple(rule[1] + k * spacing for k in range(int(t.get('bump_count', 5))))


def switch_at_wall(time, xy, rep: gait.GaitReport | None, threshold: float) -> dict:
  """The gait before and after the robot first reaches the wall (§4.3, Fig. 8; RULES['wall']):
  t_wall (s), the two labels, the [start, end] (s) of the windows that give them
  (before_window, after_window; None where missing) and the status."""
  cheb = np.max(np.abs(np.asarray(xy, float)), axis=1)
  hit = np.flatnonzero(cheb >= threshold)
  none = {'before': None, 'after': None, 'before_window': None, 'after_window': None}
  if not hit.size:
    return {'t_wall': None, **none, 'status': 'never reaches the wall'}
  t_wall = float(np.asarray(time)[hit[0]])
  windows = rep.windows if rep is not None else ()
  before = [w for w in windows if w.end <= t_wall + 1e-9]
  after = [w for w in windows if t_wall - 1e-9 <= w.start <= t_wall + AFTER_S]
  span = lambda w: [float(w.start), float(w.end)]  # noqa: E731
  if not before or not after:
    return {
      't_wall': t_wall,
      **none,
      **({'before': before[-1].label, 'before_window': span(before[-1])} if before else {}),
      'status': 'no window before the wall' if not before else 'no window after it',
    }
  b = before[-1]
  named = [w for w in after if w.label != gait.IRREGULAR]
  a = named[0] if named else after[0]
  if b.label == a.label:
    status = 'same gait'
  elif gait.IRREGULAR in (a.label, b.label):
    status = 'loses its gait' if a.label == gait.IRREGULAR else 'finds a gait'
  else:
    status = 'switch'
  return {
    't_wall': t_wall,
    'before': b.label,
    'after': a.label,
    'before_window': span(b),
    'after_window': span(a),
    'status': status,
  }


def switching(rob: dict, cfg: dict, controllers) -> dict | None:
  """Each champion's gait at the first wall (RULES of study_claims: 'wall') in a robust
  file of a bumps experiment whose job config is `cfg`; None on flat ground, or for a file
  without a recording."""
  rule = wall_rule(cfg)
  if rule is None or not recorded(rob):
    return None
  names, dt = [str(n) for n in rob['leg_names']], float(rob['dt_record'])
  rows = []
  for i, (c, s) in enumerate(zip(rob['controllers'], rob['seeds'])):
    g = gait_of(rob['angles'][i], dt, names, str(c), int(s), SWITCH_WINDOW_S)
    row = switch_at_wall(rob['time'], rob['xy'][i], g.rep, rule[1])
    clarity = math.nan
    if row['status'] == 'switch':
      ws = [w for w in g.rep.windows if w.label in (row['before'], row['after'])]
      clarity = float(np.mean([w.regularity for w in ws]))
    rows.append({'controller': str(c), 'seed': int(s), 'index': i, 'clarity': clarity, **row})
  counts = {
    c: sum(r['status'] == 'switch' for r in rows if r['controller'] == c) for c in controllers
  }
  return {
    'generation': int(rob['generation']),
    'bump_first': rule[0],
    'threshold': rule[1],
    'rows': rows,
    'switches': counts,
  }
