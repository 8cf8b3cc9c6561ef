"""Leg-angle plots (Fig. 4, 8) and learning curves (Fig. 6) of mjxevo.analysis.plots.

Pure numpy and matplotlib on synthetic series and hand-written run folders: nothing here
simulates.
"""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_report import BOUND, TROT, fake_run

from mjxevo import runio
from mjxevo.analysis import gait, plots

DT = 0.01


def rotating(phases, period, t):
  return 2 * np.pi * (t[:, None] / period + np.asarray(phases)[None, :])


@pytest.fixture(scope='module')
def switch():
  """Bound for 12 s, then trot (Fig. 8): the rear pair jumps half a period at t = 12 s."""
  t = DT * np.arange(int(24 / DT))
  bound, trot = rotating(BOUND, 1.0, t), rotating(TROT, 1.0, t)
  angles = np.where(t[:, None] < 12.0, bound, trot)
  return t, angles, gait.analyze(angles, DT)


def png_text(path: Path) -> dict:
  with Image.open(path) as im:
    assert im.format == 'PNG' and im.size[0] > 400 and im.size[1] > 300
    return dict(im.text)


def test_sawtooth_wraps_mod_2pi_and_breaks_at_each_wrap():
  t = DT * np.arange(500)
  theta = 2 * np.pi * t / 1.2 + 1.0  # 4.17 turns, starting at 1 rad
  x, y = plots.sawtooth(t, theta)
  finite = np.isfinite(y)
  assert np.all((y[finite] >= 0) & (y[finite] < 2 * np.pi))
  wraps = int(np.floor((theta[-1]) / (2 * np.pi)))
  assert np.sum(~finite) == wraps == 4
  np.testing.assert_array_equal(x[finite], t)  # every sample kept, NaNs only inserted
  np.testing.assert_allclose(y[finite], np.mod(theta, 2 * np.pi))


def test_gait_spans_switch_at_the_reported_changes(switch):
  t, _, report = switch
  spans = plots.gait_spans(report, 0.0, 24.0)
  assert [s[2] for s in spans] == ['bound', 'trot']  # transition windows are no gait
  assert spans[0][0] == 0.0 and spans[-1][1] == 24.0
  assert spans[0][1] == spans[1][0] == pytest.approx(12.0, abs=1.0)  # within a period
  assert plots.gait_spans(report, 13.0, 20.0) == [(13.0, 20.0, 'trot')]
  steady = gait.analyze(rotating(TROT, 1.0, t), DT)
  assert plots.gait_spans(steady, 0.0, 24.0) == [(0.0, 24.0, 'trot')]
  later = gait.offset(steady, 6.0)  # read from 6 s on: nothing is labelled before
  assert plots.gait_spans(later, 0.0, 24.0) == [(6.0, 24.0, 'trot')]


def test_leg_angles_figure_shows_the_switch(switch):
  t, angles, report = switch
  assert [c.to_label for c in report.changes] == ['trot']
  fig = plots.leg_angles_figure(t, angles, report=report, title='planted switch')
  strip, *panels = fig.axes
  assert len(panels) == 4
  assert [p.get_ylabel() for p in panels] == list(gait.QUADRUPED_LEGS)
  assert [x.get_text() for x in strip.texts] == ['bound', 'trot']
  change = [ln.get_xdata()[0] for ln in strip.get_lines()]
  assert change == [pytest.approx(12.0, abs=1.0)]
  y = panels[0].get_lines()[0].get_ydata()
  assert np.nanmax(y) < 2 * np.pi and np.nanmin(y) >= 0 and np.isnan(y).sum() == 23
  assert 'planted switch' in fig.mjxevo_title and 'bound->trot' in fig.mjxevo_title


def test_leg_angles_png_is_written_and_titled(switch, tmp_path):
  t, angles, report = switch
  out = plots.leg_angles(
    t, angles, tmp_path / 'a' / 'angles.png', report=report, title='run-x seed 3'
  )
  assert out.stat().st_size > 10_000
  title = png_text(out)['Title']
  assert title.startswith('run-x seed 3 — ') and 'bound->trot at 12.' in title


def test_swinging_legs_with_two_joints_are_drawn_unwrapped(tmp_path):
  """Universal hips (§4.5): ±30° pitch and 0..45° roll, a quarter period apart."""
  t = DT * np.arange(800)
  arg = 2 * np.pi * (t[:, None] / 0.9 + np.array(TROT)[None, :])
  angles = np.stack([0.4 * np.sin(arg), 0.3 * (1 - np.cos(arg))], axis=-1)
  fig = plots.leg_angles_figure(t, angles, joint_names=('pitch', 'roll'))
  panel = fig.axes[1]
  pitch, roll = panel.get_lines()
  assert (pitch.get_linestyle(), roll.get_linestyle()) == ('-', '--')
  np.testing.assert_allclose(pitch.get_ydata(), angles[:, 0, 0])
  assert [x.get_text() for x in panel.get_legend().get_texts()] == ['pitch', 'roll']
  with pytest.raises(ValueError, match='wrap has 1 flags for 2 joints'):
    plots.leg_angles_figure(t, angles, wrap=[True])


def test_run_names_are_the_shortest_unique_suffixes(tmp_path):
  a, b, c = tmp_path / 'x' / 'flat-modular', tmp_path / 'y' / 'flat-modular', tmp_path / 'z'
  assert plots.run_names([a, c]) == ['flat-modular', 'z']
  assert plots.run_names([a, b]) == ['x/flat-modular', 'y/flat-modular']


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
  root = tmp_path_factory.mktemp('curves')
  return [
    fake_run(root / 'mod-a', 'modular', seeds=(0, 1), generations=5),
    fake_run(root / 'mod-b', 'modular', seeds=(0,), generations=4),
    fake_run(root / 'nonmod', 'nonmodular', seeds=(0, 1, 2), generations=5, curve_scale=0.5),
    fake_run(root / 'bumps-mod', 'modular', experiment='bumps', generations=5),
  ]


def test_curves_pool_seeds_by_experiment_and_controller(runs):
  curves = {(c.experiment, c.controller): c for c in plots.curves(runs)}
  # Figure 6's order: (a) flat before (b) bumps, whatever the names' alphabet says
  assert list(curves) == [('flat', 'modular'), ('flat', 'nonmodular'), ('bumps', 'modular')]
  mod = curves['flat', 'modular']
  assert mod.runs == ('mod-a', 'mod-b') and mod.champion.shape == (3, 5)
  g = np.arange(1, 6)
  expected = np.array([g * 1.0, g * 1.1, np.r_[g[:4] * 1.0, np.nan]])  # seeds 0, 1 / 0
  np.testing.assert_allclose(mod.champion, expected)
  np.testing.assert_allclose(mod.mean, np.nanmean(expected, axis=0))
  np.testing.assert_allclose(mod.std, np.nanstd(expected, axis=0))
  np.testing.assert_array_equal(mod.generations, g)


def test_learning_curves_name_the_runs_and_draw_the_hand_line(runs, tmp_path):
  fig = plots.learning_curves_figure(runs, hand={'flat': 3.2})
  by_title = {ax.get_title(): ax for ax in fig.axes if ax.get_visible()}
  assert sorted(by_title) == ['bumps', 'flat']  # one panel per experiment (Fig. 6a, b)
  legend = [x.get_text() for x in by_title['flat'].get_legend().get_texts()]
  assert legend == [
    'modular (3 seeds: mod-a, mod-b)',
    'non-modular (3 seeds: nonmod)',
    'hand-designed (3.20)',
  ]
  assert [x.get_text() for x in by_title['bumps'].get_legend().get_texts()] == [
    'modular (2 seeds: bumps-mod)'
  ]  # no hand fitness given for bumps
  hand = [ln for ln in by_title['flat'].get_lines() if ln.get_linestyle() == '--']
  np.testing.assert_allclose(hand[0].get_ydata(), [3.2, 3.2])
  assert len(by_title['flat'].collections) == 2  # one shaded ± std band per controller
  out = plots.learning_curves(runs, tmp_path / 'lc.png', hand=3.2)
  text = png_text(out)
  for run in runs:
    assert run.name in text['Title'] and str(run) in text['Description']


def test_learning_curves_of_a_run_without_metrics_is_a_run_error(runs, tmp_path):
  empty = fake_run(tmp_path / 'fresh', 'modular')
  (empty / 'metrics.jsonl').write_text('')
  with pytest.raises(runio.RunError, match='no metrics.jsonl rows'):
    plots.learning_curves_figure([runs[0], empty])
