"""The study report (mjxevo.analysis.study_data, study_stats, study_claims, study_verdicts,
study_tables, study_figures, study_provenance, study_report) on the synthetic study folder of
tests/planted_study.py, whose every verdict and count is known in advance."""

import json
import math
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from planted_study import (
  HAND,
  LEVELS,
  STARTS,
  make_study,
  swapped,
)

from mjxevo.analysis import study_claims as sc
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_provenance, study_report, study_tables
from mjxevo.analysis import study_stats as ss
from mjxevo.analysis import study_verdicts as sv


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


def test_a_pooled_gait_claim_is_provisional_until_every_experiment_reaches_it(tmp_path):
  """Claims 8a/8b pool the experiments: at a milestone that bumps has not reached (it stops
  at 3 of milestones 2 and 4) the cell is judged on flat alone, says so, and leaves the claim
  provisional, while claim 1 (flat alone) is complete."""
  study = sd.load_study(make_study(tmp_path / 'study', milestones=(2, 4)))
  claims = {c['id']: c for c in sv.evaluate_claims(study)}
  assert claims['1']['complete'] and claims['1']['judged_at'] == [2, 4]
  cell = claims['8a']['cells']['4']
  assert cell['verdict'] == 'reproduced' and cell['p'] == pytest.approx(2 / 924)
  assert cell['values']['experiments'] == ['flat'] and cell['values']['missing'] == ['bumps']
  assert cell['text'].endswith('; not yet reached by bumps')
  assert 'missing' not in claims['8a']['cells']['2']['values']
  assert claims['8a']['verdict'] == 'reproduced' and not claims['8a']['complete']
  verdicts = {r[0]: r[-1] for r in study_report._claim_rows(list(claims.values()), [2, 4])}
  assert verdicts['8a'] == 'reproduced at 4 (provisional: not every milestone measured)'
  assert verdicts['1'] == 'reproduced over 2, 4'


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
    'gaps.png',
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
  assert 'src="gaps.png"' in page  # above the gap table it draws
  assert md.index('](gaps.png)') < md.index('| experiment | generation |')
  assert '<script' not in page and 'http' not in page.replace('http-equiv', '')


def test_gap_table_is_the_rule_at_every_robust_generation(study, report_dir, tmp_path):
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
  study_report._gaps_block(doc, other, tmp_path)
  assert '| flat | 2 | 12.50 | 4.50 |' in doc.markdown() and '](gaps.png)' in doc.markdown()
  assert (tmp_path / 'gaps.png').stat().st_size > 500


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
  assert result.images == 4 and len(result.sections) == 6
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
