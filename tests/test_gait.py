"""Tests of mjxevo.analysis.gait on synthetic leg angles with known gaits (§1 Fig. 1, §2.2
Table 1, §4.3 Fig. 8, §4.4)."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjxevo.analysis import gait, gait_patterns
from mjxevo.analysis.gait import analyze

DT = 0.01
TROT_PHASES = np.array(gait_patterns.QUADRUPED_PATTERNS['trot'])
ALL_PATTERNS = [(4, name) for name in gait_patterns.QUADRUPED_PATTERNS] + [
  (6, name) for name in gait_patterns.HEXAPOD_PATTERNS
]


def circ(a, b):
  """Circular distance of phases (fractions of a period)."""
  d = (np.asarray(a) - np.asarray(b)) % 1.0
  return np.minimum(d, 1.0 - d)


def distance_to_pattern(phases, pattern):
  """Minimax circular distance after the best global shift, by brute force on a grid."""
  shifts = np.linspace(0.0, 1.0, 2001)
  d = circ(np.asarray(phases)[None, :] - shifts[:, None], np.asarray(pattern)[None, :])
  return float(np.min(np.max(d, axis=1)))


def relative(phases):
  """Planted phases as the analysis reports them: relative to leg 0, in [0, 1)."""
  return (np.asarray(phases) - phases[0]) % 1.0


def times(duration):
  return np.arange(int(round(duration / DT))) * DT


def rotating(phases, period, duration, rng, noise=0.0, direction=1.0):
  """Legs turning full circles (§3.1): unbounded ramps 2π(t/T + θ_j) plus a global offset."""
  t = times(duration)[:, None]
  angle = 2 * np.pi * (t / period + np.asarray(phases)) + rng.uniform(0, 2 * np.pi)
  return direction * (angle + noise * rng.standard_normal(angle.shape))


def swinging(phases, period, duration, rng, noise=0.0, shape='sine', amplitude=0.4):
  """Legs swinging back and forth (§4.5 hips), with per-leg offsets and a global phase."""
  u = times(duration)[:, None] / period + np.asarray(phases) + rng.uniform()
  if shape == 'sine':
    wave = np.sin(2 * np.pi * u)
  else:  # sawtooth-like: fast rise over 70% of the cycle, quick return over 30%
    frac = u % 1.0
    wave = 2 * np.where(frac < 0.7, frac / 0.7, (1 - frac) / 0.3) - 1
  offsets = rng.uniform(-0.5, 0.5, len(phases))
  return amplitude * wave + offsets + noise * rng.standard_normal(wave.shape)


def check_gait(report, name, pattern, period, phase_tol=0.02):
  assert report.label == name, report.summary()
  assert report.locked == ()
  assert report.period == pytest.approx(period, rel=0.01)
  assert np.all(circ(report.phases, relative(pattern)) < phase_tol), report.phases
  assert report.nearest == name and report.mismatch < phase_tol
  assert all(w.label == name for w in report.windows)
  assert report.changes == ()


@pytest.mark.parametrize('n_legs,name', ALL_PATTERNS)
@pytest.mark.parametrize('noise', [0.0, 0.2])
def test_rotating_legs_every_named_gait(n_legs, name, noise):
  rng = np.random.default_rng([n_legs, len(name), int(noise * 10)])
  pattern = gait_patterns.patterns_for(n_legs)[name]
  period, duration = rng.uniform(0.5, 2.0), rng.uniform(20.0, 35.0)
  report = analyze(rotating(pattern, period, duration, rng, noise), DT)
  check_gait(report, name, pattern, period)
  assert report.rotating == (True,) * n_legs
  assert report.amplitudes == pytest.approx([2 * np.pi] * n_legs)
  assert report.regularity > (0.99 if noise == 0 else 0.9)


@pytest.mark.parametrize('n_legs,name', ALL_PATTERNS)
@pytest.mark.parametrize('shape,noise', [('sine', 0.0), ('sine', 0.1), ('sawtooth', 0.1)])
def test_swinging_legs_every_named_gait(n_legs, name, shape, noise):
  rng = np.random.default_rng([n_legs, len(name), len(shape), int(noise * 10)])
  pattern = gait_patterns.patterns_for(n_legs)[name]
  period, duration = rng.uniform(0.5, 2.0), rng.uniform(20.0, 35.0)
  report = analyze(swinging(pattern, period, duration, rng, noise, shape), DT)
  check_gait(report, name, pattern, period)
  assert report.rotating == (False,) * n_legs
  # Peak-to-peak of the fitted waveform: 2 × amplitude 0.4 rad.
  # The 8-harmonic fit rounds the sawtooth's corners a little.
  rel = 0.1 if shape == 'sawtooth' else 0.05 if noise else 0.01
  assert report.amplitudes == pytest.approx([0.8] * n_legs, rel=rel)
  assert report.periods == pytest.approx([period] * n_legs, rel=0.02)
  assert report.regularity > (0.99 if noise == 0 else 0.8)


def test_backward_and_wrapped_rotation_keep_gait():
  rng = np.random.default_rng(1)
  pattern = gait_patterns.QUADRUPED_PATTERNS['bound']
  backward = rotating(pattern, 0.9, 25.0, rng, 0.05, direction=-1.0)
  wrapped = np.mod(rotating(pattern, 0.9, 25.0, rng, 0.05), 2 * np.pi)  # Fig. 4 sawtooth
  for angles in (backward, wrapped):
    check_gait(analyze(angles, DT), 'bound', pattern, 0.9)


def test_hexapod_wave_direction_is_distinguished():
  # 'wave': rows 0, 1/3, 2/3 — in time rear, then middle, then front move (§4.4).
  rng = np.random.default_rng(2)
  wave = gait_patterns.HEXAPOD_PATTERNS['wave']
  reverse = gait_patterns.HEXAPOD_PATTERNS['wave-reverse']
  assert analyze(rotating(wave, 1.2, 20.0, rng), DT).label == 'wave'
  assert analyze(rotating(reverse, 1.2, 20.0, rng), DT).label == 'wave-reverse'


def test_three_dimensional_input_uses_first_joint_unless_told():
  # Universal hips (§4.5): longitudinal trot, lateral a quarter period behind, all in step.
  rng = np.random.default_rng(3)
  trot = np.array(gait_patterns.QUADRUPED_PATTERNS['trot'])
  longitudinal = swinging(trot, 1.1, 25.0, rng, 0.05)
  lateral = swinging(trot - 0.25, 1.1, 25.0, rng, 0.05)
  pronk_lateral = swinging(np.zeros(4), 1.1, 25.0, rng, 0.05)
  assert analyze(np.stack([longitudinal, lateral], axis=2), DT).label == 'trot'
  assert analyze(np.stack([longitudinal, lateral], axis=2), DT, joint=1).label == 'trot'
  assert analyze(np.stack([longitudinal, pronk_lateral], axis=2), DT, joint=1).label == 'pronk'


@pytest.mark.parametrize('n_legs', [4, 6])
@pytest.mark.parametrize('seed', range(4))
def test_random_relative_phases_are_irregular(n_legs, seed):
  rng = np.random.default_rng(100 + seed)
  table = gait_patterns.patterns_for(n_legs)
  while True:  # phases at least 0.2 of a period from every named pattern
    phases = np.concatenate([[0.0], rng.uniform(0, 1, n_legs - 1)])
    if min(distance_to_pattern(phases, p) for p in table.values()) > 0.2:
      break
  make = rotating if seed % 2 else swinging
  report = analyze(make(phases, rng.uniform(0.5, 2.0), 25.0, rng, noise=0.1), DT)
  assert report.label == 'irregular'
  assert report.locked == ()
  assert report.mismatch > gait_patterns.PHASE_TOL
  assert np.all(circ(report.phases, phases) < 0.02)  # the phases themselves are still right
  assert report.regularity > 0.8  # periodic, just not a named pattern


@pytest.mark.parametrize('noise', [0.0, 0.1])
def test_locked_leg_is_irregular_and_listed(noise):
  rng = np.random.default_rng(4)
  trot = gait_patterns.QUADRUPED_PATTERNS['trot']
  angles = rotating(trot, 0.8, 25.0, rng, noise)
  angles[:, 2] = 0.3 + noise * rng.standard_normal(angles.shape[0])  # LR held still
  report = analyze(angles, DT)
  assert report.label == 'irregular'
  assert report.locked == ('LR',)
  assert math.isnan(report.phases[2]) and math.isnan(report.periods[2])
  assert np.all(circ(np.delete(report.phases, 2), [0.0, 0.5, 0.0]) < 0.02)
  assert report.period == pytest.approx(0.8, rel=0.01)
  assert report.amplitudes[2] < gait.MIN_AMPLITUDE
  assert report.regularity == pytest.approx(0.75, abs=0.02)  # three of four legs periodic


def test_slow_drift_reports_its_raw_range_not_an_ill_conditioned_fit():
  """A leg that drifts through less than one cycle (a universal champion's rear legs, NOTES
  §4d): its amplitude is the range it covers, not a Fourier fit spanning < MIN_CYCLES."""
  rng = np.random.default_rng(6)
  angles = swinging(gait_patterns.QUADRUPED_PATTERNS['trot'], 0.9, 60.0, rng)
  t = times(60.0)
  angles[:, 2] = 0.25 * np.sin(2 * np.pi * t / 125.0) + 0.1  # under half a 125 s cycle
  report = analyze(angles, DT)
  assert report.amplitudes[2] == pytest.approx(np.ptp(angles[:, 2]), rel=1e-12)
  assert report.label == 'irregular'  # the old fit called it 0.48 rad
  assert math.isnan(report.phases[2])
  assert report.amplitudes[0] == pytest.approx(0.8, rel=0.02)  # the others: fitted


@pytest.mark.parametrize('depth', [0.0, 0.03])
def test_a_trot_whose_period_wanders_is_a_trot(depth):
  """A swinging trot whose period wanders by ±3 % over 20 s, as evolved universal-hip
  gaits do (NOTES §4d): each window fits, one frequency over the 30 s does not."""
  t = times(30.0)
  cycles = np.cumsum(1 / 0.38 * (1 + depth * np.sin(2 * np.pi * t / 20))) * DT
  report = analyze(0.4 * np.sin(2 * np.pi * (cycles[:, None] + relative(TROT_PHASES))), DT)
  assert report.label == 'trot' and not report.changes and not report.locked
  assert {w.label for w in report.windows} == {'trot'}
  assert report.period == pytest.approx(0.38, rel=0.03)
  assert report.nearest == 'trot'
  if depth:  # the whole series' own fit fails; the windows' regularity is reported
    assert all(math.isnan(p) for p in report.phases)
    assert report.regularity == pytest.approx(np.median([w.regularity for w in report.windows]))
    assert report.regularity > 0.9


def test_a_swing_under_a_slow_drift_is_read_in_the_windows_not_too_short():
  """Legs trotting 0.1 rad at 0.57 s on a 1 rad drift of 90 s: over the 60 s the drift is
  each leg's strongest motion (under 2 cycles), in each 5 s window the swing is."""
  t = times(60.0)
  drift = np.sin(2 * np.pi * t / 90)[:, None] * np.array([1.0, 0.8, 1.2, 0.9])
  report = analyze(0.1 * np.sin(2 * np.pi * (t[:, None] / 0.57 + TROT_PHASES)) + drift, DT)
  assert report.label == 'trot' and not report.locked and not report.changes
  assert report.period == pytest.approx(0.57, rel=0.01)


def test_leg_at_other_frequency_is_irregular_not_locked():
  rng = np.random.default_rng(5)
  angles = rotating(gait_patterns.QUADRUPED_PATTERNS['pronk'], 1.0, 25.0, rng)
  angles[:, 3] = rotating([0.0], 1.4, 25.0, rng)[:, 0]
  report = analyze(angles, DT)
  assert report.label == 'irregular' and report.locked == ()
  assert report.periods[3] == pytest.approx(1.4, rel=0.01)


def test_all_legs_still_is_irregular_without_period():
  report = analyze(np.full((2000, 4), 0.7), DT)
  assert report.label == 'irregular'
  assert report.locked == gait.QUADRUPED_LEGS
  assert math.isnan(report.period) and report.regularity == 0.0
  assert report.to_dict()['period'] is None
  assert report.summary() == 'irregular (no period, regularity 0.00); locked: LF, RF, LR, RR'


def _circ_diff(a, b):
  return (a - b + 0.5) % 1.0 - 0.5


def switching_angles(make, period, duration, switch, rng, noise):
  """Bound before `switch` s, trot after (§4.3, Fig. 8); phases ramp over one period."""
  t = times(duration)[:, None]
  bound = np.array(gait_patterns.QUADRUPED_PATTERNS['bound'])
  trot = np.array(gait_patterns.QUADRUPED_PATTERNS['trot'])
  step = np.clip((t - switch) / period + 0.5, 0.0, 1.0)
  phases = bound + step * _circ_diff(trot, bound)
  base = make(np.zeros(4), period, duration, rng, noise)  # carries global offsets and noise
  if make is rotating:
    return base + 2 * np.pi * phases
  u = t / period + phases + rng.uniform()
  return 0.4 * np.sin(2 * np.pi * u) + noise * rng.standard_normal(u.shape)


@pytest.mark.parametrize('make,noise', [(rotating, 0.0), (rotating, 0.2), (swinging, 0.1)])
def test_planted_switch_bound_to_trot_found_within_a_period(make, noise):
  rng = np.random.default_rng(6)
  period, switch = 0.8, 17.3
  report = analyze(switching_angles(make, period, 40.0, switch, rng, noise), DT)
  assert report.windows[0].label == 'bound' and report.windows[-1].label == 'trot'
  assert [(c.from_label, c.to_label) for c in report.changes] == [('bound', 'trot')]
  assert abs(report.changes[0].time - switch) < period
  assert 'bound->trot at 17.' in report.summary()
  change = json.loads(json.dumps(report.to_dict(), allow_nan=False))['changes'][0]
  assert change['from_label'] == 'bound' and change['to_label'] == 'trot'


@pytest.mark.parametrize('make,period', [(rotating, 0.8), (swinging, 1.1)])
def test_leg_locked_for_a_while_gives_two_changes(make, period):
  rng = np.random.default_rng(11)
  angles = make(gait_patterns.QUADRUPED_PATTERNS['trot'], period, 40.0, rng, noise=0.1)
  stop, restart = 15.2, 15.2 + 9 * period  # restart in step, so the gait is trot again
  i0, i1 = int(round(stop / DT)), int(round(restart / DT))
  angles[i1:, 2] -= angles[i1, 2] - angles[i0, 2]
  angles[i0:i1, 2] = angles[i0, 2]
  report = analyze(angles, DT)
  assert [(c.from_label, c.to_label) for c in report.changes] == [
    ('trot', 'irregular'),
    ('irregular', 'trot'),
  ]
  assert abs(report.changes[0].time - stop) < period
  assert abs(report.changes[1].time - restart) < period


def test_a_one_window_gait_switches_in_and_out_in_time_order():
  # A champion's leg angles (CPU pilot, flat ground, 60 s episode, modular, seed 0; 13 s of
  # it), read without the walk's mirror image: one window reads trot between irregular
  # ones, and the two switches' fits overlap. With it, every window is that walk (front-rear
  # lag 0.32, 0.035 from it and 0.095 from the trot).
  data = np.load(Path(__file__).parent / 'data' / 'gait_brief_trot.npz')
  args = data['angles'], float(data['dt']), list(data['leg_names'])
  assert {w.label for w in analyze(*args).windows} == {'walk-reverse'}
  table = {k: v for k, v in gait_patterns.QUADRUPED_PATTERNS.items() if k != 'walk-reverse'}
  report = analyze(*args, patterns=table)
  labels = [w.label for w in report.windows]
  assert labels.count('trot') == 1 and labels[0] == labels[-1] == 'irregular'
  changes = [(c.from_label, c.to_label) for c in report.changes]
  assert changes == [('irregular', 'trot'), ('trot', 'irregular')]
  into, out_of = (c.time for c in report.changes)
  trot = report.windows[labels.index('trot')]
  assert trot.start <= into <= out_of <= trot.end
  assert into == pytest.approx(6.11, abs=0.01)  # the first fit is not moved


def test_windows_default_length_and_step():
  rng = np.random.default_rng(7)
  report = analyze(rotating(gait_patterns.QUADRUPED_PATTERNS['pace'], 1.5, 30.0, rng), DT)
  length = max(4 * report.period, 5.0)
  assert [w.start for w in report.windows] == pytest.approx(np.arange(len(report.windows)))
  assert all(w.end - w.start == pytest.approx(length, abs=DT) for w in report.windows)
  assert report.windows[-1].end <= 30.0 < report.windows[-1].end + 1.0 + DT
  short = analyze(
    rotating(gait_patterns.QUADRUPED_PATTERNS['pace'], 1.5, 30.0, rng), DT, window_s=4.0, step_s=2.0
  )
  assert len(short.windows) == 14 and short.windows[1].start == pytest.approx(2.0)


def test_custom_pattern_table_is_data():
  rng = np.random.default_rng(8)
  gallop = (0.0, 0.1, 0.6, 0.7)  # a rotary gallop-like sequence, in no shipped table
  angles = rotating(gallop, 1.0, 20.0, rng, 0.1)
  assert analyze(angles, DT).label == 'irregular'
  assert analyze(angles, DT, patterns={'gallop': gallop}).label == 'gallop'


def test_four_beat_walk_is_named_in_both_footfall_sequences():
  rng = np.random.default_rng(8)
  angles = rotating(gait_patterns.QUADRUPED_PATTERNS['walk'], 1.25, 20.0, rng, 0.1)
  assert analyze(angles, DT).label == 'walk'
  # the front-rear mirror image: legs RR, RF, LR, LF in turn (the flat study's champions
  # at generation 250, left-right antiphase and the rear leg a quarter period ahead)
  angles = rotating((0.0, 0.5, 0.27, 0.77), 1.1, 20.0, rng, 0.1)
  assert analyze(angles, DT).label == 'walk-reverse'
  assert gait_patterns.QUADRUPED_PATTERNS['walk-reverse'] == (0.0, 0.5, 0.25, 0.75)


@pytest.mark.parametrize('system', ['quadruped', 'hexapod'])
def test_named_patterns_are_the_cell_systems(system):
  # The analysis names what the shipped cell systems (configs/cell_system) name, same phases.
  import yaml

  from mjxevo import cli

  with open(f'{cli.configs_dir()}/cell_system/{system}.yaml') as f:
    shipped = yaml.safe_load(f)['patterns']
  legs = {4: gait.QUADRUPED_LEGS, 6: gait.HEXAPOD_LEGS}[len(next(iter(shipped.values())))]
  table = gait_patterns.patterns_for(len(legs))
  for name, phases in shipped.items():
    assert table[name] == pytest.approx(tuple(phases), abs=1e-12), name
  # and the mirror images the files lack: the quadruped's walk, none of the hexapod's
  assert set(table) - set(shipped) == ({'walk-reverse'} if len(legs) == 4 else set())
  row = {'F': 'R', 'M': 'M', 'R': 'F'}
  mirror = [legs.index(leg[0] + row[leg[1]]) for leg in legs]
  side = [legs.index({'L': 'R', 'R': 'L'}[leg[0]] + leg[1]) for leg in legs]
  for name, phases in table.items():  # closed under both of the body's mirrors
    for perm in (mirror, side):
      image = [phases[j] for j in perm]
      assert min(distance_to_pattern(image, p) for p in table.values()) < 1e-3, (name, perm)


def test_named_patterns_are_further_apart_than_the_tolerance():
  for n_legs in (4, 6):
    table = gait_patterns.patterns_for(n_legs)
    for a in table:
      for b in table:
        if a < b:
          assert distance_to_pattern(table[a], table[b]) > gait_patterns.PHASE_TOL, (a, b)


def test_report_serializes_and_summarizes():
  rng = np.random.default_rng(9)
  report = analyze(rotating(gait_patterns.QUADRUPED_PATTERNS['trot'], 0.82, 20.0, rng), DT)
  data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
  assert data['label'] == 'trot' and data['leg_names'] == ['LF', 'RF', 'LR', 'RR']
  assert data['period'] == pytest.approx(0.82, rel=0.01)
  assert data['windows'][0]['label'] == 'trot' and data['changes'] == []
  assert report.summary() == f'trot (period 0.82 s, regularity {report.regularity:.2f})'
  with pytest.raises(dataclasses.FrozenInstanceError):
    report.label = 'pace'


@pytest.mark.parametrize(
  'angles,dt,kwargs,message',
  [
    (np.zeros(100), DT, {}, 'shape'),
    (np.zeros((100, 4, 2, 2)), DT, {}, 'shape'),
    (np.zeros((100, 1)), DT, {}, 'at least 2 legs'),
    (np.zeros((10, 4)), DT, {}, 'time steps'),
    (np.full((100, 4), np.nan), DT, {}, 'finite'),
    (np.r_[np.zeros((50, 4)), np.full((1, 4), np.inf)], DT, {}, 'finite'),
    (np.zeros((100, 4)), 0.0, {}, 'dt'),
    (np.zeros((100, 4)), -0.01, {}, 'dt'),
    (np.zeros((100, 4)), float('nan'), {}, 'dt'),
    (np.zeros((100, 4)), DT, {'leg_names': ['a', 'b']}, 'leg_names'),
    (np.zeros((100, 4, 2)), DT, {'joint': 2}, 'joint'),
    (np.zeros((100, 4)), DT, {'window_s': -1.0}, 'window_s'),
    (np.zeros((100, 4)), DT, {'step_s': 0.0}, 'step_s'),
    (np.zeros((100, 4)), DT, {'patterns': {'x': (0, 0)}}, 'pattern'),
    (np.zeros((100, 4)), DT, {'tolerance': 0.7}, 'tolerance'),
  ],
)
def test_bad_input_raises_one_line_value_error(angles, dt, kwargs, message):
  with pytest.raises(ValueError, match=message) as info:
    analyze(angles, dt, **kwargs)
  assert '\n' not in str(info.value)


def test_too_short_for_one_period_raises():
  # Typed, so that the study and the report tell a result from bad input; ValueErrors still.
  assert issubclass(gait.TooShort, ValueError) and issubclass(gait.WindowTooShort, ValueError)
  rng = np.random.default_rng(10)
  with pytest.raises(gait.TooShort, match='too short'):
    analyze(swinging(gait_patterns.QUADRUPED_PATTERNS['trot'], 1.0, 0.6, rng), DT)
  with pytest.raises(gait.WindowTooShort, match='fewer than 2 periods'):
    analyze(rotating(gait_patterns.QUADRUPED_PATTERNS['trot'], 1.0, 20.0, rng), DT, window_s=1.5)
