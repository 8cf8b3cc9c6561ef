"""Video (mjxevo.analysis.render) and the interactive page (mjxevo.analysis.viewer).

Headless OpenGL through OSMesa (Debian libosmesa6; conftest sets MUJOCO_GL=osmesa). A test
that renders takes conftest's `gl` fixture, which skips it with the reason only where the
OSMesa library is not installed. Frames and pages are made from recorded qpos, so these
tests need no simulation; recordings are planted (test_report.fake_recording).
"""

import html.parser
import json
import os

os.environ.setdefault('MUJOCO_GL', 'osmesa')

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import render_checks  # noqa: E402
from test_report import fake_config, fake_recording, fake_run  # noqa: E402

from mjxevo import cli, config, runio  # noqa: E402
from mjxevo.analysis import record, render, viewer  # noqa: E402
from mjxevo.robots import table  # noqa: E402

XML = table.build(config.RobotConfig()).xml


@pytest.fixture(scope='module')
def rec():
  return fake_recording(fake_config(), 0, 3, period=1.0, speed=0.5)


def _robot_mask(with_robot, without):
  return np.any(np.abs(with_robot.astype(int) - without.astype(int)) > 30, axis=-1)


@pytest.mark.usefixtures('gl')
def test_frame_shows_the_robot():
  """Pixels differ measurably where the robot's geoms are drawn (group hidden vs shown)."""
  shown, hidden = render_checks.robot_pixels(XML)
  assert shown.shape == hidden.shape == (240, 320, 3) and shown.dtype == np.uint8
  mask = _robot_mask(shown, hidden)
  assert 0.02 < mask.mean() < 0.5, mask.mean()  # the robot, not the whole scene
  rows, cols = np.nonzero(mask)
  assert 0.2 < cols.mean() / 320 < 0.8 and 0.2 < rows.mean() / 240 < 0.8  # near the centre
  # The torso (rgba 0.3 0.5 0.8) is the bluest thing drawn: blue over red, inside the mask.
  blue = shown[..., 2].astype(int) - shown[..., 0] > 80
  assert (blue & mask).sum() > 0.3 * blue.sum()
  assert hidden.std() > 5  # the floor's checker is still there without the robot


@pytest.mark.usefixtures('gl')
def test_tracking_camera_follows_the_robot():
  q0 = mujoco_qpos0()
  far = q0.copy()
  far[:2] += (6.0, -3.0)  # the robot moved away; trackcom keeps it in view
  near_mask = _robot_mask(*render_checks.robot_pixels(XML, q0))
  far_mask = _robot_mask(*render_checks.robot_pixels(XML, far))
  assert far_mask.mean() == pytest.approx(near_mask.mean(), rel=0.1)


def mujoco_qpos0():
  import mujoco

  return mujoco.MjModel.from_xml_string(XML).qpos0.copy()


def test_frame_indices_sample_the_recording_at_the_video_rate():
  idx = render.frame_indices(500, 0.02, 10)  # 10 s recorded at 50 Hz, 10 fps
  assert len(idx) == 100 and np.all(np.diff(idx) == 5)
  assert len(render.frame_indices(500, 0.02, 10, seconds=2.5)) == 25
  assert render.video_fps(0.1, 30) == 10  # a coarse recording can't give more frames
  with pytest.raises(ValueError, match='fps'):
    render.frame_indices(10, 0.1, 0)


@pytest.mark.usefixtures('gl')
def test_mp4_holds_the_rendered_frames(rec, tmp_path):
  out = render.render_recording(
    XML,
    rec,
    tmp_path / 'v' / 'walk.mp4',
    fps=10,
    seconds=1.5,
    width=320,
    height=240,
    progress=False,
  )
  frames = render_checks.read_mp4(out)
  assert len(frames) == 15 and frames[0].shape == (240, 320, 3)
  idx = render.frame_indices(len(rec.time), rec.dt, 10, 1.5)
  with render.FrameRenderer(XML, 320, 240) as r:
    direct = [r.frame(rec.qpos[i]) for i in idx[[0, -1]]]
  for got, want in zip([frames[0], frames[-1]], direct):  # H.264 loses a little
    assert np.abs(got.astype(int) - want).mean() < 6
  assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1  # the legs have moved
  assert sorted(p.name for p in out.parent.iterdir()) == ['walk.mp4']  # no temporary left


@pytest.mark.usefixtures('gl')
def test_headless_default_works_even_after_mujoco_was_imported(tmp_path):
  """No MUJOCO_GL and no display: OSMesa is chosen, also when mujoco came first (GLFW)."""
  import subprocess
  import sys

  env = {
    k: v for k, v in os.environ.items() if k not in ('MUJOCO_GL', 'DISPLAY', 'WAYLAND_DISPLAY')
  }
  code = (
    'import mujoco\n'
    'from mjxevo import config\n'
    'from mjxevo.robots import table\n'
    f'import sys; sys.path.insert(0, {os.path.dirname(__file__)!r})\n'
    'import render_checks\n'
    'shown, hidden = render_checks.robot_pixels(table.build(config.RobotConfig()).xml)\n'
    'import os; print(os.environ["MUJOCO_GL"], int((shown != hidden).any(-1).sum()))\n'
  )
  out = subprocess.run(
    [sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path
  )
  assert out.returncode == 0, out.stderr[-2000:]
  backend, changed = out.stdout.split()
  assert backend == 'osmesa' and int(changed) > 1000


def test_no_gl_is_one_clear_line(monkeypatch):
  import mujoco

  def broken(*a, **k):
    raise RuntimeError('Failed to create OSMesa context\nsecond line')

  monkeypatch.setattr(mujoco, 'Renderer', broken)
  with pytest.raises(render.GLUnavailable) as e:
    render.FrameRenderer(XML)
  msg = str(e.value)
  assert '\n' not in msg and 'MUJOCO_GL=' in msg and 'libosmesa6' in msg
  assert 'Failed to create OSMesa context second line' in msg


class _Balanced(html.parser.HTMLParser):
  """Checks that every element opened is closed, in order (void elements aside)."""

  VOID = {'meta', 'link', 'br', 'img', 'input', 'hr'}

  def __init__(self):
    super().__init__()
    self.stack, self.tags = [], []

  def handle_starttag(self, tag, attrs):
    self.tags.append(tag)
    if tag not in self.VOID:
      self.stack.append(tag)

  def handle_endtag(self, tag):
    assert self.stack and self.stack[-1] == tag, (tag, self.stack)
    self.stack.pop()


def test_viewer_page_is_well_formed_and_holds_the_rollout(rec, tmp_path):
  path = viewer.save_page(
    tmp_path / 'walk.html', XML, rec, fps=10, seconds=4.0, title='fake <run> seed 0'
  )
  text = path.read_text()
  parser = _Balanced()
  parser.feed(text)
  parser.close()
  assert parser.stack == [] and {'html', 'head', 'body', 'script'} <= set(parser.tags)
  assert '<title>fake &lt;run&gt; seed 0 — mjxevo (brax viewer)</title>' in text
  system = render_checks.embedded_system(text)
  assert system['opt']['timestep'] == pytest.approx(0.1)  # real-time playback at 10 fps
  assert set(system['geoms']) == {'world', 'torso', 'LF', 'RF', 'LR', 'RR'}
  states = system['states']['x']
  idx = render.frame_indices(len(rec.time), rec.dt, 10, 4.0)
  assert len(states) == len(idx) == 40
  torso = np.array([s['pos'][0] for s in states])
  np.testing.assert_allclose(torso, rec.qpos[idx, :3], atol=1e-6)  # the free joint's pose
  rot = np.array([s['rot'][0] for s in states])
  np.testing.assert_allclose(rot, rec.qpos[idx, 3:7], atol=1e-6)
  legs = np.array([s['rot'][1] for s in states])  # LF turns about its hinge: it changes
  assert np.ptp(legs, axis=0).max() > 0.5


def test_body_poses_agree_with_mujoco_forward_kinematics(rec):
  import mujoco

  m = mujoco.MjModel.from_xml_string(XML)
  pos, rot = viewer.body_poses(m, rec.qpos[:3])
  d = mujoco.MjData(m)
  d.qpos[:] = rec.qpos[2]
  mujoco.mj_forward(m, d)
  np.testing.assert_allclose(pos[2], d.xpos[1:], atol=1e-9)
  np.testing.assert_allclose(rot[2], d.xquat[1:], atol=1e-9)


@pytest.fixture
def run(tmp_path, monkeypatch):
  def refuse(*a, **k):
    raise AssertionError('should not simulate: the recordings are fresh')

  monkeypatch.setattr(record, 'simulate', refuse)
  return fake_run(
    tmp_path / 'flat-modular', seeds=(0, 1), gaits={0: {'speed': 0.5}, 1: {'speed': 0.7}}
  )


@pytest.mark.usefixtures('gl')
def test_cli_render_writes_mp4_and_page_of_the_best_champion(run, capsys):
  cli.main(['render', str(run), '--seconds', '1', '--fps', '5'])
  out = capsys.readouterr().out.split()
  assert out == [str(run / 'videos' / 'seed1.mp4'), str(run / 'videos' / 'seed1.html')]
  assert len(render_checks.read_mp4(out[0])) == 5
  assert len(render_checks.embedded_system(open(out[1]).read())['states']['x']) == 5


@pytest.mark.usefixtures('gl')
def test_cli_render_seed_and_out(run, tmp_path, capsys):
  cli.main(
    [
      'render',
      str(run),
      '--seed',
      '0',
      '--out',
      str(tmp_path / 'a.mp4'),
      '--seconds',
      '0.5',
      '--fps',
      '4',
      '--no-html',
    ]
  )
  assert capsys.readouterr().out.split() == [str(tmp_path / 'a.mp4')]
  assert len(render_checks.read_mp4(tmp_path / 'a.mp4')) == 2


@pytest.mark.parametrize(
  'argv, message',
  [
    (['render', '{run}', '--seed', '7'], 'seed 7: not a seed of this run; seeds: 0, 1'),
    (['render', '{run}', '--seconds', '-1'], "argument --seconds: '-1': expected a positive"),
    (['render', '{run}', '--out', '{run}/v.gif'], 'expected a path ending in .mp4'),
    (['render', '{run}/missing'], 'missing: no such run folder'),
    (['render', '{nochamps}'], 'no champions.npz'),
  ],
)
def test_cli_render_mistakes_are_one_line(run, tmp_path, capsys, argv, message):
  nochamps = tmp_path / 'nochamps'
  nochamps.mkdir()
  runio.write_config(nochamps, fake_config(), XML)
  argv = [a.format(run=run, nochamps=nochamps) for a in argv]
  with pytest.raises(SystemExit) as e:
    cli.main(argv)
  assert e.value.code == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and err[0].startswith('mjxevo: error: ') and message in err[0], err


def test_cli_render_without_gl_is_one_line(run, capsys, monkeypatch):
  import mujoco

  monkeypatch.setattr(mujoco, 'Renderer', lambda *a, **k: 1 / 0)
  with pytest.raises(SystemExit) as e:
    cli.main(['render', str(run), '--seconds', '0.5'])
  assert e.value.code == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and err[0].startswith('mjxevo: error: cannot render: no OpenGL'), err
  assert not (run / 'videos' / 'seed1.mp4').exists()
  json.dumps(err)  # plain text


def test_viewer_page_draws_the_robot_offline_in_headless_chromium(rec, tmp_path):
  """The page carries its scripts: Chromium with every host unresolvable draws the robot.

  The scripts are the versions brax's own template names (checked first, without Chromium).
  The scene is grey (sky, fog, checker floor); the robot is its only colour: a blue torso on
  orange legs. A blank page (what the CDN scripts give offline) has none.
  """
  import shutil
  import subprocess
  from importlib import resources

  from PIL import Image

  template = resources.files('brax').joinpath('visualizer', 'index.html').read_text()
  for pinned in ('three@0.150.1/', 'lil-gui@0.18.0/', 'pako@2.1.0/'):
    assert pinned in template, f'brax names other script versions than mjxevo ships: {pinned}'
  chromium = shutil.which('chromium') or shutil.which('chromium-browser')
  if chromium is None:
    pytest.skip('no chromium to open the page in (Debian: apt-get install chromium)')
  path = viewer.save_page(tmp_path / 'walk.html', XML, rec, fps=10, seconds=2.0)
  text = path.read_text()
  assert ' src=' not in text and '<link' not in text and 'unpkg' not in text
  shot = tmp_path / 'shot.png'
  cmd = [
    chromium,
    '--headless',
    '--no-sandbox',
    '--disable-gpu',
    '--enable-unsafe-swiftshader',
    '--host-resolver-rules=MAP * ~NOTFOUND',
    '--disable-background-networking',
    '--disable-component-update',
    '--no-first-run',
    f'--user-data-dir={tmp_path / "profile"}',
    '--window-size=800,600',
    '--virtual-time-budget=3000',
    f'--screenshot={shot}',
    path.as_uri(),
  ]
  out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
  assert shot.is_file(), out.stderr[-3000:]
  img = np.asarray(Image.open(shot).convert('RGB')).astype(int)
  assert img.shape == (600, 800, 3) and img.std() > 10  # a scene, not a blank page
  scene = img[40:]  # below lil-gui's bar; the camera follows the robot, a little behind
  coloured = (scene.max(-1) - scene.min(-1)) > 40
  assert coloured.sum() > 800, coloured.sum()  # the robot's pixels (a blank page: none)
  torso = (scene[..., 2] - scene[..., 0]) > 60
  legs = (scene[..., 0] - scene[..., 2]) > 60
  assert torso.sum() > 300 and legs.sum() > 100, (torso.sum(), legs.sum())
