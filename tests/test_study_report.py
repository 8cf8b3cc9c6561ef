"""The study report (mjxevo.analysis.study_data, study_stats, study_claims, study_verdicts,
study_report) on a synthetic study folder.

`make_study` writes a folder exactly as `mjxevo study` does (study.json, pieces.jsonl,
jobs/, robust/, hand/) with numbers and gaits chosen here, so every verdict, count and
'not measured' below is known in advance; nothing is simulated. Six seeds: the fewest with
which a signed-rank test against the hand can reach p < 0.05 (2/64). Flat: modular clearly
above non-modular and hand (reproduced); bumps: the reverse (reversed), and three of six
modular champions switch from bound to trot at the first wall (§4.3, Fig. 8). Modular
champions trot, non-modular ones have a locked leg (§4.2).
"""

import json
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from planted import append_metrics

from mjxevo import config, runio
from mjxevo.analysis import study_claims as sc
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_figures, study_provenance, study_report, study_tables
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_stats as ss
from mjxevo.analysis import study_verdicts as sv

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


@pytest.fixture(scope='module')
def study(tmp_path_factory):
  return sd.load_study(make_study(tmp_path_factory.mktemp('s') / 'study'))


@pytest.fixture(scope='module')
def claims(study):
  return {c['id']: c for c in sv.evaluate_claims(study)}


def test_reached_and_robust_figures(study):
  assert study.reached == {
    ('flat', 'modular'): 4,
    ('flat', 'nonmodular'): 4,
    ('bumps', 'modular'): 3,
    ('bumps', 'nonmodular'): 3,
  }
  assert sorted(study.robust['flat']) == [2, 4] and sorted(study.robust['bumps']) == [2]
  ch = ss.champions(study.robust['flat'][4], 'modular')
  np.testing.assert_allclose(ch.median, LEVELS['flat', 'modular'], atol=1e-5)
  np.testing.assert_allclose(ch.saved, np.array(LEVELS['flat', 'modular']) + 3.3, atol=1e-5)
  np.testing.assert_allclose(ch.iqr, 0.3, atol=1e-5)  # quartiles of linspace(-.3, .3, 8)


def test_claims_verdicts_from_numbers(claims):
  c1 = claims['1']  # flat, modular > non-modular through all generations
  assert [c1['cells'][g]['verdict'] for g in ('2', '4', '6')] == [
    'reproduced',
    'reproduced',
    'not measured',
  ]
  assert c1['verdict'] == 'reproduced' and c1['judged_at'] == [2, 4] and not c1['complete']
  verdicts = {r[0]: r[-1] for r in study_report._claim_rows(list(claims.values()), [2, 4, 6])}
  assert verdicts['1'] == 'reproduced over 2, 4 (provisional: not every milestone measured)'
  assert verdicts['3a'].startswith('reversed at 2 (provisional')
  assert c1['cells']['4']['p'] == pytest.approx(2 / 924)  # 6 vs 6, separated: exact MWU
  assert c1['cells']['4']['values'] == {
    'modular': pytest.approx(12.5),
    'nonmodular': pytest.approx(4.5),
  }
  assert claims['2']['verdict'] == 'reproduced'  # flat modular 12.5 > hand 6.5
  assert claims['2']['cells']['4']['p'] == pytest.approx(2 / 64)  # signed rank, all 6 above
  assert claims['3a']['cells']['2']['verdict'] == 'reversed'
  assert claims['3a']['cells']['4']['verdict'] == 'not measured'
  assert 'not reached' in claims['3a']['cells']['4']['text']
  assert claims['3a']['verdict'] == 'reversed' and claims['3a']['judged_at'] == [2]
  assert claims['3b']['verdict'] == 'reversed'  # bumps modular 4.5 < hand 12
  assert claims['4b']['cells']['2']['verdict'] == 'reversed'  # modular/hand 0.38 < flat's 1.9
  for cid in ('4c', '4d', '5', '6', '6a', '6b', '9a', '9b', '10', '11'):  # no hexapod, universal
    assert claims[cid]['verdict'] == 'not measured', cid
  assert claims['7']['verdict'] == 'reproduced'  # hand ends at 12 m < 15.95 m on every start
  assert claims['7']['cells']['hand']['values']['share'] == 1.0
  assert claims['7']['cells']['hand']['values']['limit_m'] == pytest.approx(15.95)
  assert claims['7']['cells']['hand']['values']['passed_share'] == 0.0
  assert claims['8a']['cells']['2']['values'] == {
    'modular': 1.0,
    'nonmodular': 0.0,
    'experiments': ['flat', 'bumps'],
  }
  assert claims['8a']['cells']['2']['verdict'] == 'reproduced'
  assert claims['8a']['cells']['4']['p'] == pytest.approx(2 / 924)  # flat only: 6/6 vs 0/6
  assert claims['8b']['verdict'] == 'reproduced'
  assert claims['12']['cells']['2']['values'] == {'modular': 3, 'n': 6}
  assert claims['12']['verdict'] == 'reproduced'  # 3 of 6: at least a third


def test_reversed_data_reads_reversed(study):
  claims = {c['id']: c for c in sv.evaluate_claims(swapped(study, 'flat'))}
  assert claims['1']['verdict'] == 'reversed'
  assert claims['1']['cells']['2']['verdict'] == 'reversed'
  # flat modular now 2..7 m against the hand's 6.5: below, but one seed of six above
  assert claims['2']['verdict'] == 'not reproduced' and claims['2']['cells']['4']['p'] > 0.05


def test_hand_stall_needs_the_first_wall(study):
  def at(x):
    hand = {**study.hand['bumps'], 'final_xy': np.tile([x, 0.0], (STARTS, 1))}
    return sc.stall(study._replace(hand={**study.hand, 'bumps': hand})).verdict

  assert at(12.0) == 'reproduced'  # between the first wall and the second
  assert at(15.5) == 'reproduced'  # at the second wall (15 m), not past it
  assert at(0.5) == 'not reproduced'  # never reached a bump: it did not stall at one
  assert at(18.0) == 'reversed'  # past the second wall


FOUR = {  # medians' ratio modular/non-modular: flat 1.7, hexapod 5.0, universal 3.8
  ('flat', 'modular'): [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
  ('flat', 'nonmodular'): [6.0, 6.5, 7.0, 7.5, 8.0, 8.5],
  ('bumps', 'modular'): [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
  ('bumps', 'nonmodular'): [1.0, 1.5, 2.0, 2.5, 3.0, 3.5],
  ('hexapod', 'modular'): [20.0, 21.0, 22.0, 23.0, 24.0, 25.0],
  ('hexapod', 'nonmodular'): [4.25, 4.35, 4.45, 4.55, 4.65, 4.75],  # within 25 % of the hand
  ('universal', 'modular'): [12.0, 12.5, 13.0, 13.5, 14.0, 14.5],
  ('universal', 'nonmodular'): [3.0, 3.2, 3.4, 3.6, 3.8, 4.0],
}
FOUR_HAND = {'flat': 6.5, 'bumps': 4.0, 'hexapod': 4.5, 'universal': 11.5}  # bumps: 12.5/4 = 3.1


def test_all_four_experiments(tmp_path):
  root = make_study(
    tmp_path / 'study',
    levels=FOUR,
    hand=FOUR_HAND,
    reached={'flat': 2, 'bumps': 2, 'hexapod': 2, 'universal': 2},
  )
  study = sd.load_study(root)
  claims = {c['id']: c for c in sv.evaluate_claims(study)}
  ids = ('4b', '4c', '4d', '5', '6', '6a', '6b', '10', '11')
  cell = {k: claims[k]['cells']['2'] for k in ids}
  for k in ids:
    assert cell[k]['verdict'] == 'reproduced', (k, cell[k]['text'])
    assert claims[k]['verdict'] == 'reproduced' and claims[k]['judged_at'] == [2]
  assert cell['4b']['values']['ratio'] == pytest.approx({'flat': 12.5 / 6.5, 'bumps': 12.5 / 4})
  assert cell['4c']['values']['ratio'] == pytest.approx({'flat': 12.5 / 7.25, 'hexapod': 5.0})
  assert cell['4d']['values']['ratio'] == pytest.approx(
    {'flat': 12.5 / 7.25, 'universal': 13.25 / 3.5}
  )
  assert cell['5']['p'] == pytest.approx(1 / 64)  # TOST: every seed inside ±25 % of 4.5
  assert cell['5']['values']['relative_difference'] == pytest.approx(0.0, abs=1e-6)
  assert cell['6a']['values']['ratio'] == pytest.approx(13.25 / 3.5)  # 3.8: in [3, 5]
  assert cell['6b']['values']['relative_difference'] == pytest.approx(13.25 / 11.5 - 1)  # +15 %
  assert cell['10']['values']['share'] == 1.0 and cell['11']['values']['share'] == 1.0
  hexa = sg.census([r for r in sd.study_gaits(study, 'hexapod', 2)])
  assert hexa['gaits']['wave'] == 6 and hexa['locked_leg'] == 6 and hexa['n'] == 12
  univ = [r for r in sd.study_gaits(study, 'universal', 2) if r.controller == 'nonmodular']
  assert all(r.locked == ('LF',) and r.fixed_joints == 2 for r in univ)
  # the widening and the 4x rule read the other way round when the gaps shrink
  claims = {c['id']: c for c in sv.evaluate_claims(swapped(study, 'universal'))}
  for k in ('4d', '6', '6a'):
    assert claims[k]['verdict'] == 'reversed', k
  assert claims['6b']['verdict'] == 'reversed'  # modular 3.5 against the hand's 11.5
  assert claims['4c']['verdict'] == 'reproduced'  # the hexapod's own row is unchanged


def test_rules_that_need_more_than_a_direction(study):
  """'nearly four times' needs significance, 'slightly above' a bound, '≈' equivalence."""
  x = np.array([35.0, 34.0, 0.5, 0.6, 36.0, 0.4])  # bimodal: ratio of medians 3.35
  y = np.array([10.0, 0.55, 0.45, 11.0, 10.5, 0.65])
  assert 3 < ss.ratio(np.median(x), np.median(y)) < 5 and ss.mwu(x, y)[0] > 0.05
  levels = {**LEVELS, ('flat', 'modular'): x.tolist(), ('flat', 'nonmodular'): y.tolist()}
  root = make_study(study.root.parent / 'bimodal', levels=levels)
  assert sc.four_times(sd.load_study(root), 'flat', 2).verdict == 'not reproduced'
  far = sc.slightly_above(study, 'flat', 2)  # modular 12.5 against the hand's 6.5: +92 %
  assert far.verdict == 'not reproduced' and 'far above' in far.text
  wide = sc.approx(study, 'flat', 2)  # non-modular 2..7 against the hand's 6.5: not shown
  assert wide.verdict == 'not reproduced' and wide.p > 0.05


def test_rules_of_approx_ratio_and_widening():
  a = np.array([10.0, 11.0, 12.0, 13.0])
  assert ss.mwu(a, a / 4) == (pytest.approx(2 / 70), 1)
  assert ss.mwu(a / 4, a)[1] == -1
  b = np.arange(10.0)  # 10 against 10, separated: exact 2/C(20, 10), not the normal 1.8e-4
  assert ss.mwu(b + 10, b) == (pytest.approx(2 / 184756), 1)
  assert ss.signed_rank(b, -1.0) == (pytest.approx(2 / 1024), 1)
  assert ss.signed_rank(b, 4.5)[0] == 1.0 and ss.signed_rank(b, 9.5)[1] == -1
  assert ss.ratio(12.0, 3.0) == 4.0 and ss.ratio(1.0, 0.0) == math.inf
  # ratio 8 against ratio 1.1, seeds well separated: the gap widens, bootstrap p small
  assert ss.bootstrap_p(a * 8, a, a * 1.1, a) < 0.05
  assert ss.bootstrap_p(a, a, a, a) == 1.0


def test_gait_census(study):
  flat = sg.census([r for r in sd.study_gaits(study, 'flat', 4) if r.controller == 'modular'])
  assert flat['n'] == 6 and flat['gaits']['trot'] == 6 and flat['named'] == 6
  assert flat['crippled'] == 0 and flat['locked_leg'] == 0
  non = sg.census([r for r in sd.study_gaits(study, 'flat', 4) if r.controller == 'nonmodular'])
  assert non['gaits']['irregular'] == 6 and non['locked_leg'] == 6 and non['crippled'] == 6
  assert non['fixed_joint'] == 6
  # the census reads the episode's second half: the switchers' bound (first 10 s of 20) is
  # before it, and their switch at the wall is section 5's (test_gait_switch_at_the_first_wall)
  bumps = sg.census([r for r in sd.study_gaits(study, 'bumps', 2) if r.controller == 'modular'])
  assert bumps['gaits']['switch'] == 0 and bumps['gaits']['trot'] == 6


def test_census_reads_the_steady_state_not_the_start_up():
  """A modular champion's legs start alike, in step (a pronk), and settle into their gait:
  the census names the gait they settle into; the whole episode reads as a switch."""
  t = np.arange(0.0, DURATION, DT_REC)
  angles = legs(lambda t: np.where(t[:, None] < 6.0, 0.0, TROT), t)  # pronk, then trot
  names = LEG_NAMES[4]
  assert sg.gait_of(angles, DT_REC, names).label == 'pronk→trot'
  steady = sg.steady_gait(angles, DT_REC, names, 'modular', 0)
  assert (steady.label, steady.named, steady.crippled) == ('trot', True, False)
  i0 = int(len(t) * sg.CENSUS_FROM)
  assert steady.rep.windows[0].start == pytest.approx(i0 * DT_REC)  # on the episode's clock


def test_census_bars_are_the_table_s_shares(study):
  ct = study_tables.census_table(study)
  ax = study_figures.census_bars(ct).axes[0]
  rows = [r for r in ct if r['n']]
  ticks = sorted(zip(ax.get_yticks(), (t.get_text() for t in ax.get_yticklabels())))
  assert [name for _, name in ticks[::-1]] == [
    f'{r["experiment"]} · {sc.NAME[r["controller"]]}' for r in rows
  ]  # the table's first row on top
  by_gait = {c.get_label(): c for c in ax.containers}
  left = np.zeros(len(rows))
  for gait in (k for k in sg.CENSUS_ORDER if k in by_gait):  # stacked in the census' order
    share = [r['gaits'].get(gait, 0) / r['n'] for r in rows]
    np.testing.assert_allclose([b.get_width() for b in by_gait[gait]], share)
    np.testing.assert_allclose([b.get_x() for b in by_gait[gait]], left)
    left += share
  np.testing.assert_allclose(left, 1.0)  # every analysed champion has one category
  flat_non = rows.index(
    next(r for r in rows if r['experiment'] == 'flat' and r['controller'] == 'nonmodular')
  )
  assert by_gait['irregular'][flat_non].get_width() == 1.0  # six crippled non-modular champions
  assert by_gait['trot'][0].get_width() == 1.0  # flat modular: all six trot


def test_unanalysable_recordings_are_left_out():
  t = np.arange(10) * 0.1  # fewer samples than gait.analyze needs (a toy study's episode)
  short = sg.gait_of(legs(lambda t: np.array(TROT)[None, :], t), 0.1, ['LF', 'RF', 'LR', 'RR'])
  still = sg.gait_of(np.zeros((200, 4, 1)), 0.1, ['LF', 'RF', 'LR', 'RR'])
  assert not short.analysed and 'time steps' in short.note
  assert still.analysed and still.crippled and still.locked == ('LF', 'RF', 'LR', 'RR')
  c = sg.census([short, still])
  assert c['n'] == 1 and c['unanalysed'] == 1 and c['crippled'] == 1 and c['fixed_joint'] == 1


def test_gait_switch_at_the_first_wall(study):
  sw = sd.last_switching(study, 'bumps')
  assert sd.last_switching(study, 'flat') is None and list(study.switch) == [('bumps', 2)]
  assert sw['generation'] == 2 and sw['threshold'] == pytest.approx(9.05)
  assert sw['switches'] == {'modular': 3, 'nonmodular': 0}
  rows = {(r['controller'], r['seed']): r for r in sw['rows']}
  assert rows['modular', 0]['t_wall'] == pytest.approx(WALL_T, abs=DT_REC)
  assert (rows['modular', 0]['before'], rows['modular', 0]['after']) == ('bound', 'trot')
  b, a = rows['modular', 0]['before_window'], rows['modular', 0]['after_window']
  assert b[1] <= rows['modular', 0]['t_wall'] <= a[0]  # the windows each side of the wall
  assert b[1] - b[0] == a[1] - a[0] == pytest.approx(sg.SWITCH_WINDOW_S)
  assert rows['modular', 3]['status'] == 'same gait'
  assert rows['nonmodular', 0]['status'] == 'same gait'  # irregular throughout
  t = np.arange(100) * 0.1
  far = sg.switch_at_wall(t, np.zeros((100, 2)), None, 9.05)
  assert far['status'] == 'never reaches the wall' and far['t_wall'] is None
  assert far['before_window'] is None and far['after_window'] is None


def test_files_without_trajectories_count_for_fitness_not_gaits(tmp_path, monkeypatch):
  """A robust file of a generation neither a milestone nor the last keeps no trajectories
  (study.StudyConfig.recorded): its fitness is read (Figure 6's markers, section 2, the claims
  on fitness), its gaits are not; the census and the switch read the last file with them."""
  root = make_study(
    tmp_path / 'study', reached={'flat': 4, 'bumps': 4}, unrecorded={4}, milestones=(2, 6)
  )
  study = sd.load_study(root)
  assert sorted(study.robust['flat']) == [2, 4] and not sg.recorded(study.robust['flat'][4])
  assert sorted(study.gaits) == [('bumps', 2), ('flat', 2)] and list(study.switch) == [('bumps', 2)]
  assert sd.last_recorded(study, 'flat') == 2 and sd.study_gaits(study, 'flat', 4) == []
  assert sd.last_switching(study, 'bumps')['generation'] == 2
  figures = []
  save = study_figures.plots.save
  monkeypatch.setattr(
    study_figures.plots, 'save', lambda fig, out: figures.append(fig) or save(fig, out)
  )
  out = tmp_path / 'report'
  study_report.write_report(study, out)
  flat_markers = [c.lines[0].get_xdata().tolist() for c in figures[0].axes[0].containers]
  assert flat_markers == [[2, 4], [2, 4]]  # robust markers of both controllers at every file
  data = json.loads((out / 'claims.json').read_text())
  assert sorted(
    (r['experiment'], r['generation'])
    for r in data['robust_vs_saved']
    if r['controller'] == 'modular'
  ) == [('bumps', 2), ('bumps', 4), ('flat', 2), ('flat', 4)]
  census = {(r['experiment'], r['controller']): r for r in data['census']}
  assert census['flat', 'modular']['generation'] == 2 and census['flat', 'modular']['n'] == 6
  assert census['bumps', 'modular']['gaits']['trot'] == 6  # the switchers' second half
  assert data['switching']['bumps']['generation'] == 2 and (out / 'switch_bumps.png').is_file()
  # generation 4 made a milestone after it was evaluated: its fitness judged, its gaits not
  later = study._replace(spec={**study.spec, 'milestones': [2, 4, 6]})
  claims = {c['id']: c for c in sv.evaluate_claims(later)}
  assert claims['1']['cells']['4']['verdict'] == 'reproduced'
  assert claims['8a']['cells']['2']['verdict'] == 'reproduced'
  for cid in ('8a', '8b', '12'):
    cell = claims[cid]['cells']['4']
    assert cell['verdict'] == 'not measured' and 'no recording kept' in cell['text'], cid
  bad = tmp_path / 'partial.npz'  # part of a recording: not a file `mjxevo study` writes
  with np.load(root / 'robust' / 'flat' / 'g0002.npz') as z:
    np.savez(bad, **{k: z[k] for k in z.files if k != 'xy'})
  shutil.move(bad, root / 'robust' / 'flat' / 'g0002.npz')
  with pytest.raises(sd.StudyError, match='g0002.npz: missing xy of its recording'):
    sd.load_study(root)


@pytest.fixture(scope='module')
def report_dir(study, tmp_path_factory):
  out = tmp_path_factory.mktemp('report') / 'out'
  assert study_report.write_report(study, out) == out / 'index.html'
  return out


def test_report_files(report_dir):
  out = report_dir
  index = out / 'index.html'
  for name in (
    'REPORT.md',
    'index.html',
    'claims.json',
    'figure6.png',
    'census.png',
    'switch_bumps.png',
  ):
    assert (out / name).stat().st_size > 500, name
  data = json.loads((out / 'claims.json').read_text())
  verdicts = {c['id']: c['verdict'] for c in data['claims']}
  assert verdicts['1'] == 'reproduced' and verdicts['3a'] == 'reversed'
  assert data['jobs'][0] == {
    'experiment': 'flat',
    'controller': 'modular',
    'reached': 4,
    'planned': 6,
    'seeds': 6,
    'robust': [2, 4],
    'seconds': 100.0,
    'pieces': 1,
  }
  census = {(r['experiment'], r['controller']): r for r in data['census']}
  assert census['bumps', 'modular']['gaits']['trot'] == 6  # the switchers' second half
  assert census['flat', 'hand']['gaits']['trot'] == 1
  md = (out / 'REPORT.md').read_text()
  assert 'INCOMPLETE' in md and 'flat/modular 4' in md and 'bumps/non-modular 3' in md
  assert md.count('not measured') >= 10 and 'abc123' in md
  assert 'testhost (GenuineIntel avx512)' in md  # the host's CPU class (NOTES §13)
  for section in (
    '1. Figure 6',
    '2. Robust',
    '3. The claims',
    '4. Gait census',
    '5. Gait switching',
    '6. Jobs and pieces',
  ):
    assert f'## {section}' in md
  page = index.read_text()
  assert 'src="figure6.png"' in page and 'src="switch_bumps.png"' in page
  assert 'src="census.png"' in page and '](census.png)' in md
  assert '<script' not in page and 'http' not in page.replace('http-equiv', '')


def test_gap_table_is_the_rule_at_every_robust_generation(study, report_dir):
  rows = study_tables.gap_table(study)
  assert [(r['experiment'], r['generation'], r['milestone']) for r in rows] == [
    ('flat', 2, True),
    ('flat', 4, True),
    ('bumps', 2, True),
  ]
  for r in rows:
    m = sc.greater(study, r['experiment'], r['generation'])
    h = sc.greater(study, r['experiment'], r['generation'], 'modular', 'hand')
    assert (r['p'], r['modular'], r['nonmodular']) == (m.p, *m.values.values())
    assert (r['p_hand'], r['hand']) == (h.p, h.values['hand'])
    assert r['ratio'] == pytest.approx(r['modular'] / r['nonmodular'])
  flat4 = rows[1]
  assert flat4['modular'] == pytest.approx(np.median(LEVELS['flat', 'modular']), abs=1e-5)
  assert flat4['hand'] == pytest.approx(HAND['flat'], abs=1e-5)
  assert flat4['p'] == pytest.approx(2 / math.comb(12, 6))  # exact MWU, seeds fully apart
  data = json.loads((report_dir / 'claims.json').read_text())
  assert [r['generation'] for r in data['gaps']] == [2, 4, 2]
  md = (report_dir / 'REPORT.md').read_text()
  assert '| flat | 4 (milestone) |' in md
  # A generation between the milestones is listed, unmarked; a group without robust
  # numbers at a generation (the bumps' non-modular runs here) is left out.
  bumps = {
    g: {**rob, 'controllers': np.where(rob['controllers'] == 'nonmodular', 'other', 'modular')}
    for g, rob in study.robust['bumps'].items()
  }
  other = study._replace(
    spec={**study.spec, 'milestones': [4]}, robust={**study.robust, 'bumps': bumps}
  )
  assert [
    (r['experiment'], r['generation'], r['milestone']) for r in study_tables.gap_table(other)
  ] == [
    ('flat', 2, False),
    ('flat', 4, True),
  ]
  doc = study_tables.Doc('t')
  study_report._gaps_block(doc, other)
  assert '| flat | 2 | 12.50 | 4.50 |' in doc.markdown()


def test_checks_section_renders_the_study_folders_account(tmp_path, study, report_dir):
  """Section 7 is the study folder's hand-written checks.md (headings, paragraphs, bullets
  with continuation lines), escaped in the page; a study without one has no section 7."""
  (tmp_path / 'checks.md').write_text(
    '### Physics (1, 3a)\r\nMJX against\r\nthe C engine.\r\n \r\n'
    '- one step: 1e-13\n  in qvel\n- <b>x</b>\n'
  )
  claims = [{'id': i, 'verdict': v} for i, v in [('1', 'not reproduced'), ('2', 'reversed'),
            ('3a', 'reversed'), ('4b', 'reproduced'), ('5', 'not measured')]]  # fmt: skip
  doc = study_tables.Doc('t')
  text = study_provenance.checks_section(doc, SimpleNamespace(root=tmp_path), claims)
  md = doc.markdown()
  assert text.startswith('### Physics') and '## 7. What was checked' in md
  assert '### Physics (1, 3a)\n\nMJX against the C engine.\n\n- one step: 1e-13 in qvel\n' in md
  assert '- <b>x</b>' in md  # REPORT.md as written
  assert 'no heading above names: 2.' in md  # reversed and unchecked; 1 and 3a are headed
  page = doc.page()
  assert '<h3>Physics (1, 3a)</h3>' in page and '<li>&lt;b&gt;x&lt;/b&gt;</li>' in page
  assert study_provenance.checks_section(study_tables.Doc('t'), study, claims) is None  # no file
  assert '7. What was checked' not in (report_dir / 'REPORT.md').read_text()


def test_page_renders_in_chromium(report_dir, tmp_path):
  check_page = pytest.importorskip('benchmarks.check_page')
  if check_page.find_chromium() is None:
    pytest.skip("no chromium on PATH (CI installs Debian's chromium)")
  result = check_page.check_page(report_dir / 'index.html', tmp_path / 'shots')
  assert result.ok, result.problems
  assert result.images == 3 and len(result.sections) == 6
  assert result.screenshot.stat().st_size > 10_000


def _cli(argv, capsys):
  with pytest.raises(SystemExit) as e:
    study_report.cmd_study_report(argv)
  err = capsys.readouterr().err.strip()
  return e.value.code, err


def test_cli_errors(tmp_path, capsys):
  code, err = _cli([str(tmp_path / 'nope'), '--out', str(tmp_path / 'o')], capsys)
  assert code == 2 and err == f'mjxevo: error: {tmp_path / "nope"}: no such study folder'
  code, err = _cli([str(tmp_path), '--out', str(tmp_path / 'o')], capsys)
  assert code == 2 and err.startswith('mjxevo: error: ') and 'not a study folder' in err
  assert '\n' not in err
  (tmp_path / 'study.json').write_text('{"format": 7}')
  code, err = _cli([str(tmp_path), '--out', str(tmp_path / 'o')], capsys)
  assert code == 2 and 'format 7' in err and '\n' not in err
  code, err = _cli([str(tmp_path)], capsys)  # --out is required
  assert code == 2 and '--out' in err and '\n' not in err
  code, err = _cli([str(tmp_path), '--out', str(tmp_path / 'study.json')], capsys)
  assert code == 2 and err.endswith('study.json: is a file, not a folder')
  code, _ = _cli(['--help'], capsys)
  assert code == 0


def test_cli_writes_report(study, tmp_path, capsys):
  root = tmp_path / 'copy'
  shutil.copytree(study.root, root)
  (root / 'robust' / 'flat' / 'g0004.npz').write_bytes(b'not a zip')
  code, err = _cli([str(root), '--out', str(tmp_path / 'o')], capsys)
  assert code == 2 and 'g0004.npz: corrupt or truncated' in err
  (root / 'robust' / 'flat' / 'g0004.npz').unlink()
  shutil.rmtree(root / 'robust' / 'bumps')  # fewer gaits to read: this tests the command
  study_report.cmd_study_report([str(root), '--out', str(tmp_path / 'o')])
  assert capsys.readouterr().out.strip() == str(tmp_path / 'o' / 'index.html')
