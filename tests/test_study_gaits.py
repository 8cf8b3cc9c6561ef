"""The study's gait census and gait switch at the first wall (mjxevo.analysis.study_gaits,
§4.2, §4.3 Fig. 8) on the synthetic study folder of tests/planted_study.py: modular
champions trot, non-modular ones have a locked leg, three bumps modular champions switch from
bound to trot at the first wall."""

import json
import shutil

import numpy as np
import pytest
from planted_study import (
  DT_REC,
  DURATION,
  LEG_NAMES,
  TROT,
  WALL_T,
  legs,
  make_study,
)

from mjxevo.analysis import study_claims as sc
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_figures, study_report, study_tables
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_verdicts as sv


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


def test_every_wall_s_reach_threshold():
  """wall_reaches: each wall's reach threshold as wall_rule gives the first's (half the body
  and a leg short of the wall), the walls bump_spacing apart; none on flat ground."""
  cfg = {
    'terrain': {'kind': 'bumps', 'bump_first': 10.0, 'bump_spacing': 5.0, 'bump_count': 3},
    'robot': {'body_length': 1.0, 'leg_length': 0.45},
  }
  assert sg.wall_rule(cfg) == pytest.approx((10.0, 9.05))
  assert sg.wall_reaches(cfg) == pytest.approx((9.05, 14.05, 19.05))
  assert sg.wall_reaches({'terrain': {'kind': 'flat'}}) == ()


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
