"""The report folder (mjxevo.analysis.report) and `mjxevo report`.

Fast tests use run folders written by hand (`fake_run`): a real config, model and
champions.npz, metrics with known champion curves, and recordings of planted gaits, so the
report is built without simulating. One slow test goes end to end from a real tiny run.
"""

import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from planted import append_metrics

from mjxevo import cli, config, runio
from mjxevo.analysis import record, report
from mjxevo.robots import table

DT = 0.02
TROT = (0.0, 0.5, 0.5, 0.0)
BOUND = (0.0, 0.0, 0.5, 0.5)


def fake_config(controller='modular', experiment='flat', seeds=(0, 1), episode_s=8.0):
  return config.from_dict(
    {
      'experiment': experiment,
      'controller': {'kind': controller},
      'evolution': {'population': 4, 'generations': 3},
      'sim': {'episode_s': episode_s},
      'run': {'seeds': list(seeds)},
    }
  )


GENOME = np.zeros(3, np.float32)  # the fake champions' genome (never simulated)


def fake_recording(cfg, seed, generation, phases=TROT, period=1.0, locked=(), speed=0.5):
  """A robot walking along x at `speed` whose legs turn with `phases` (and `locked` ones don't)."""
  spec = table.build(cfg.robot, cfg.terrain)
  n = int(round(cfg.sim.episode_s / DT))
  t = DT * np.arange(1, n + 1)
  angles = 2 * np.pi * (t[:, None] / period + np.asarray(phases)[None, :])
  for leg in locked:
    angles[:, leg] = 0.3
  qpos = np.zeros((n, 7 + angles.shape[1]))
  qpos[:, 0] = speed * t
  qpos[:, 2] = spec.init_height
  qpos[:, 3] = 1.0
  qpos[:, 7:] = angles
  return record.Recording(
    seed=seed,
    time=t,
    qpos=qpos,
    angles=angles[:, :, None],
    ctrl=np.zeros_like(angles),
    dt=DT,
    every=int(round(DT / cfg.sim.dt)),
    fitness=float(speed * t[-1]),
    diverged=False,
    final_xy=qpos[-1, :2],
    leg_names=spec.leg_names,
    joint_names=spec.joint_names,
    controller=cfg.controller.kind,
    experiment=cfg.experiment,
    generation=generation,
    results_hash=cfg.results_hash(),
    genome=GENOME,
    champion_lane=0,
  )


def fake_run(
  run_dir: Path,
  controller='modular',
  experiment='flat',
  seeds=(0, 1),
  generations=3,
  gaits=None,
  curve_scale=1.0,
):
  """A run folder as loop.run leaves it, plus fresh recordings; nothing simulated.

  Champion fitness of seed s at generation g is curve_scale·(g + 1)·(1 + s/10).
  """
  cfg = fake_config(controller, experiment, seeds)
  spec = table.build(cfg.robot, cfg.terrain)
  run_dir.mkdir(parents=True, exist_ok=True)
  runio.write_config(run_dir, cfg, spec.xml)
  rows = [
    {
      'generation': g,
      'seed': s,
      'best': 0.0,
      'mean': 0.0,
      'std': 0.0,
      'diverged': 0,
      'champion': curve_scale * (g + 1) * (1 + s / 10),
    }
    for g in range(generations)
    for s in seeds
  ]
  append_metrics(run_dir, rows)
  gaits = gaits or {s: {} for s in seeds}
  recs = {s: fake_recording(cfg, s, generations, **gaits[s]) for s in seeds}
  runio.save_champions(
    run_dir,
    seeds,
    np.tile(GENOME, (len(seeds), 1)),
    np.array([recs[s].fitness for s in seeds]),
    generations,
    np.zeros(len(seeds), int),
  )
  for s, rec in recs.items():
    record.save(record.path_for(run_dir, s), rec)
  return run_dir


@pytest.fixture
def no_simulation(monkeypatch):
  """Fails a test that would simulate (each MJX compile costs 10-20 s)."""

  def refuse(*a, **k):
    raise AssertionError('the report should not simulate here')

  monkeypatch.setattr(record, 'simulate', refuse)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
  root = tmp_path_factory.mktemp('runs')
  modular = fake_run(
    root / 'flat-modular',
    'modular',
    gaits={0: {'phases': TROT}, 1: {'phases': BOUND, 'period': 0.8, 'speed': 0.6}},
  )
  nonmodular = fake_run(
    root / 'flat-nonmodular',
    'nonmodular',
    curve_scale=0.5,
    gaits={0: {'locked': (1,), 'speed': 0.2}, 1: {'speed': 0.3}},
  )
  return modular, nonmodular


@pytest.fixture(scope='module')
def built(gl, runs, tmp_path_factory):
  """The report of the two fake runs, with videos: rendered (`gl`: skipped without OSMesa)."""
  out = tmp_path_factory.mktemp('report')
  saved = record.simulate

  def refuse(*a, **k):
    raise AssertionError('the report should not simulate here: the recordings are fresh')

  record.simulate = refuse
  try:
    index = report.build(
      runs, out, hand=2.5, videos='best', video_seconds=1.0, fps=10, progress=False
    )
  finally:
    record.simulate = saved
  return out, index


def _xml(path: Path) -> ET.Element:
  text = path.read_text()
  assert text.startswith('<!DOCTYPE html>')
  return ET.fromstring(text.split('\n', 1)[1])  # well formed: parses as XML


def test_report_files_are_written_and_nonempty(built):
  out, index = built
  assert index == out / 'index.html'
  for name in ('index.html', 'index.md', 'gaits.json', 'learning_curves.png'):
    assert (out / name).stat().st_size > 200, name
  assert (out / 'learning_curves.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
  assert not [p for p in out.rglob('*') if p.name.startswith('.')], 'temporary files left'
  assert os.stat(out / 'index.html').st_mode & 0o044, 'report not readable by others'


def test_html_is_well_formed_and_names_every_run_and_champion(built, runs):
  out, index = built
  root = _xml(index)
  text = index.read_text()
  for run in runs:
    assert run.name in root.findtext('head/title')
  rows = root.findall('.//table')[1].findall('tr')[1:]  # the gait table, header dropped
  cells = [[td.text for td in r.findall('td')] for r in rows]
  assert [(c[0], c[1], c[2]) for c in cells] == [
    ('flat-modular', '0', 'modular'),
    ('flat-modular', '1', 'modular'),
    ('flat-nonmodular', '0', 'nonmodular'),
    ('flat-nonmodular', '1', 'nonmodular'),
  ]
  assert [c[4] for c in cells] == ['trot', 'bound', 'irregular', 'trot']
  assert cells[2][8] == 'RF'  # the locked leg of the non-modular champion
  assert float(cells[1][5]) == pytest.approx(0.8, abs=0.01)  # period of the bound
  assert 'hand-designed fitness' in text and '2.500' in text


def test_every_image_and_video_of_the_page_exists(built):
  out, index = built
  root = _xml(index)
  imgs = [e.get('src') for e in root.iter('img')]
  videos = [e.get('src') for e in root.iter('video')]
  viewers = [e.get('href') for e in root.iter('a')]
  assert len(imgs) == 1 + 4  # learning curves, one leg-angle plot per champion
  # videos='best': the best champion of each run (seed 1 of both fakes walks farthest).
  assert sorted(videos) == ['videos/flat-modular-seed1.mp4', 'videos/flat-nonmodular-seed1.mp4']
  assert sorted(viewers) == ['videos/flat-modular-seed1.html', 'videos/flat-nonmodular-seed1.html']
  for src in imgs + videos + viewers:
    assert (out / src).stat().st_size > 1000, src
  import render_checks

  assert len(render_checks.read_mp4(out / videos[0])) == 10  # 1 s at 10 fps


def test_markdown_and_json_hold_the_same_table(built, runs):
  out, _ = built
  md = (out / 'index.md').read_text()
  rows = json.loads((out / 'gaits.json').read_text())
  assert [(r['run'], r['seed'], r['label']) for r in rows] == [
    ('flat-modular', 0, 'trot'),
    ('flat-modular', 1, 'bound'),
    ('flat-nonmodular', 0, 'irregular'),
    ('flat-nonmodular', 1, 'trot'),
  ]
  for r in rows:
    assert f'| {r["run"]} | {r["seed"]} | {r["controller"]} | {r["fitness"]:.3f} |' in md
  assert '![champion fitness per generation](learning_curves.png)' in md
  assert md.count('<video ') == 2
  for run in runs:
    assert f'`{run}`' in md


def test_hand_designed_is_recorded_when_asked(runs, tmp_path, monkeypatch):
  cfg = runio.read_config(runs[0])
  calls = []

  def fake_record_config(c, every=1, genome=None):
    calls.append(c.controller.kind)
    rec = fake_recording(c, -1, -1, phases=TROT, period=1.5, speed=0.4)
    return rec._replace(controller='hand')

  monkeypatch.setattr(record, 'record_config', fake_record_config)
  index = report.build(runs, tmp_path, hand='auto', videos='none', progress=False)
  assert calls == ['hand']  # one experiment: one episode of the hand-designed controller
  rows = json.loads((tmp_path / 'gaits.json').read_text())
  assert rows[0]['run'] == 'hand-designed' and rows[0]['label'] == 'trot'
  assert rows[0]['fitness'] == pytest.approx(0.4 * cfg.sim.episode_s, rel=1e-3)
  assert (tmp_path / 'angles' / 'hand-flat.png').stat().st_size > 1000
  assert 'hand-designed' in index.read_text()


def test_report_without_gl_leaves_videos_out_with_a_note(runs, tmp_path, monkeypatch, capsys):
  from mjxevo.analysis import render

  def no_gl(*a, **k):
    raise render.GLUnavailable('cannot render: no OpenGL context (MUJOCO_GL=osmesa): test')

  monkeypatch.setattr(render, 'render_recording', no_gl)
  index = report.build(runs, tmp_path, hand=None, videos='all', progress=False)
  root = _xml(index)
  assert not list(root.iter('video'))
  assert 'Videos left out: cannot render' in index.read_text()
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and err[0].startswith('mjxevo: warning: videos left out')


def test_cli_report(runs, tmp_path, capsys, no_simulation):
  cli.main(
    ['report', *map(str, runs), '--out', str(tmp_path / 'r'), '--no-hand', '--videos', 'none']
  )
  index = Path(capsys.readouterr().out.strip())
  assert index == tmp_path / 'r' / 'index.html' and index.is_file()
  assert not list(_xml(index).iter('video'))


@pytest.mark.parametrize(
  'argv, message',
  [
    (['report', '{run}'], 'the following arguments are required: --out'),
    (['report', '/nonexistent/run', '--out', '{tmp}'], '/nonexistent/run: no such run folder'),
    (['report', '{empty}', '--out', '{tmp}'], 'not a run folder (no config.json)'),
    (['report', '{run}', '--out', '{tmp}', '--videos', 'some'], "invalid choice: 'some'"),
    (['report', '{run}', '--out', '{tmp}', '--hand', '2', '--no-hand'], 'not allowed with'),
    (['gait', '{run}', '--from', '8'], '--from 8: the episode of {run} lasts 8 s'),
    (['gait', '{run}', '--from', '-1'], "--from: '-1': expected a number of seconds, 0 or more"),
    (['gait', '{run}', '--from', 'x'], "--from: 'x': expected a number of seconds"),
  ],
)
def test_cli_report_and_gait_mistakes_are_one_line(runs, tmp_path, capsys, argv, message):
  (tmp_path / 'empty').mkdir()
  argv = [a.format(run=runs[0], tmp=tmp_path / 'out', empty=tmp_path / 'empty') for a in argv]
  message = message.format(run=runs[0])
  with pytest.raises(SystemExit) as e:
    cli.main(argv)
  assert e.value.code == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and err[0].startswith('mjxevo: error: ') and message in err[0], err


def test_gait_from_reads_past_the_start_up():
  """A champion that pronks for 6 s, then trots (start 0 begins with every leg alike):
  read from 8 s on it trots, its windows on the episode's clock."""
  rec = fake_recording(fake_config(episode_s=20.0), 0, 3, phases=TROT)
  t = rec.time[:, None]
  angles = np.where(t < 6.0, 2 * np.pi * t, rec.angles[:, :, 0])  # all legs in step
  rec = rec._replace(angles=angles[:, :, None])
  whole, _ = report.analyze(rec)
  assert report.gait_label(whole) == 'pronk→trot'
  assert 5.0 < whole.changes[0].time < 7.0
  steady, note = report.analyze(rec, from_s=8.0)
  assert note == '' and report.gait_label(steady) == 'trot' and not steady.changes
  assert steady.windows[0].start == pytest.approx(8.0)
  assert steady.windows[-1].end == pytest.approx(20.0, abs=1.0)
  assert report.analyze(rec, from_s=8.004)[0].windows[0].start == pytest.approx(8.0)  # sample 400
  with pytest.raises(ValueError, match='from_s must be a number of seconds, 0 or more'):
    report.analyze(rec, from_s=-1.0)
  late, note = report.analyze(rec, from_s=19.5)
  assert late is None and note == 'no leg completes 2 cycles in 0.5 s'


def test_cli_gait_from(runs, capsys, no_simulation):
  cli.main(['gait', str(runs[0]), '--from', '3', '--json'])
  rows = json.loads(capsys.readouterr().out)
  assert [(r['seed'], r['label']) for r in rows] == [(0, 'trot'), (1, 'bound')]
  assert all(r['report']['windows'][0]['start'] == pytest.approx(3.0) for r in rows)
  cli.main(['gait', str(runs[0]), '--from', '3'])
  out = capsys.readouterr().out.splitlines()
  assert out[0] == 'flat-modular (flat / modular, generation 3, from 3 s)'


def test_report_from_reads_each_gait_past_the_start_up(runs, tmp_path, capsys, no_simulation):
  out = tmp_path / 'r'
  cli.main(
    ['report', *map(str, runs), '--out', str(out), '--no-hand', '--videos', 'none', '--from', '3']
  )
  assert Path(capsys.readouterr().out.strip()) == out / 'index.html'
  rows = json.loads((out / 'gaits.json').read_text())
  assert [(r['seed'], r['label']) for r in rows[:2]] == [(0, 'trot'), (1, 'bound')]
  assert all(r['report']['windows'][0]['start'] == pytest.approx(3.0) for r in rows if r['report'])
  assert (
    'Gaits read from 3 s of each episode on, past the start-up.' in (out / 'index.md').read_text()
  )
  assert 'Gaits read from 3 s' in (out / 'index.html').read_text()
  with pytest.raises(SystemExit):
    cli.main(['report', str(runs[0]), '--out', str(out), '--no-hand', '--from', '8'])
  assert 'the episode of' in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.usefixtures('gl')
def test_report_end_to_end_from_a_real_run(tmp_path, capsys):
  """Train a tiny run, then `mjxevo report` records, evaluates the hand design and films.

  Each seed's 16 robots are one chunk (a batch of 16, whose lanes 8-15 round otherwise
  than lanes 0-7 on this CPU), and a champion scored at a lane other than 0 is the case
  that eval and the recordings once missed: both give each saved fitness to the bit."""
  from mjxevo import evaluate, loop

  cfg = config.from_dict(
    {
      'evolution': {'population': 16, 'generations': 3},
      'sim': {'episode_s': 3.0},
      'run': {'seeds': [0, 1], 'progress': False, 'eval_chunks': 2},
    }
  )
  run_dir = tmp_path / 'flat-modular'
  loop.run(cfg, run_dir, log=lambda *a: None)
  cli.main(['report', str(run_dir), '--out', str(tmp_path / 'r'), '--video-seconds', '1'])
  index = Path(capsys.readouterr().out.strip().splitlines()[-1])
  rows = json.loads((index.parent / 'gaits.json').read_text())
  assert [r['run'] for r in rows] == ['hand-designed', 'flat-modular', 'flat-modular']
  champs = runio.load_champions(run_dir)
  assert np.any(champs['lanes'] != 0), champs['lanes']
  assert [r['fitness'] for r in rows[1:]] == champs['fitness'].tolist()
  assert evaluate.evaluate_run(run_dir)['fitness'] == champs['fitness'].tolist()
  assert all(math.isfinite(r['fitness']) and r['fitness'] > 0 for r in rows)
  assert len(list(_xml(index).iter('video'))) == 1
  assert sorted(p.name for p in (run_dir / 'recordings').iterdir()) == ['seed0.npz', 'seed1.npz']
