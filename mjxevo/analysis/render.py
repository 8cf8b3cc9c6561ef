"""Video of a recorded episode: MuJoCo's renderer, headless, through the tracking camera.

The paper's gaits were judged by watching the champions walk (§4.1 end, §4.2, Fig. 7); this
renders a Recording (mjxevo.analysis.record) to mp4. Frames are drawn from the recorded
qpos by forward kinematics on CPU MuJoCo, so nothing is re-simulated. The model's 'track'
camera (mode trackcom) follows the robot.

Headless OpenGL: MuJoCo picks its GL backend from MUJOCO_GL when `mujoco` is first
imported. `setup_gl` chooses OSMesa (software, Debian's libosmesa6) when the variable is
unset and there is no display; EGL (MUJOCO_GL=egl) is faster on a machine with a GPU. A
missing backend raises GLUnavailable with one line saying what to install.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

CAMERA = 'track'
ROBOT_GROUP = 1  # geom group of the robot's geoms in the render model (world: group 0)
WIDTH, HEIGHT = 640, 480  # multiples of 16, as H.264 encoders want
FPS = 30


class GLUnavailable(RuntimeError):
  """No OpenGL context could be made; the message is one line for the user."""


def _headless() -> bool:
  return sys.platform.startswith('linux') and not (
    os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')
  )


def setup_gl() -> str:
  """Picks the GL backend (MUJOCO_GL) before rendering; returns its name.

  Call before `mujoco` is imported where possible. If it was imported already with
  MUJOCO_GL unset on a headless machine, MuJoCo chose GLFW, which needs a display; then the
  renderer's context class is pointed at OSMesa instead (what MUJOCO_GL=osmesa selects).
  """
  backend = os.environ.get('MUJOCO_GL', '').strip().lower()
  if backend or not _headless():
    return backend or 'glfw'
  os.environ['MUJOCO_GL'] = 'osmesa'
  if 'mujoco' in sys.modules:
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, '_MUJOCO_GL', 'osmesa') == '':
      try:
        from mujoco.osmesa import GLContext
      except (ImportError, OSError, AttributeError) as e:
        raise GLUnavailable(_gl_hint('osmesa', e)) from None
      gl_context.GLContext = GLContext
  return 'osmesa'


def _gl_hint(backend: str, err: BaseException) -> str:
  msg = ' '.join(str(err).split())[:200]
  return (
    f'cannot render: no OpenGL context (MUJOCO_GL={backend}): {type(err).__name__}: '
    f'{msg}; install OSMesa (Debian: apt-get install libosmesa6) or, with a GPU, set '
    f'MUJOCO_GL=egl'
  )


def render_model(xml: str):
  """The MjModel to draw, changed only in what is seen (the physics is never stepped here).

  * Robot geoms go to ROBOT_GROUP, so a scene option can hide them.
  * Lights of the world follow the robot (mode trackcom: the world's subtree is the robot,
    the only thing with mass): a directional light's shadow map covers a few metres around
    the light, so a fixed one leaves a robot that walked 10 m without a shadow.
  * Under software GL (OSMesa) the shadow map is 1024² (MuJoCo's default: 4096²) and
    multisampling is off: most of a software frame is spent on those two, and the picture
    looks nearly the same (benchmarks/NOTES.md §9).
  """
  import mujoco

  spec = mujoco.MjSpec.from_string(xml)
  for light in spec.worldbody.lights:
    light.mode = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
  m = spec.compile()
  m.geom_group[m.geom_bodyid != 0] = ROBOT_GROUP
  if os.environ.get('MUJOCO_GL', '').lower() == 'osmesa':
    m.vis.quality.shadowsize = 1024
    m.vis.quality.offsamples = 0
  return m


class FrameRenderer:
  """mujoco.Renderer around a model and a scratch MjData; use as a context manager."""

  def __init__(self, xml: str, width: int = WIDTH, height: int = HEIGHT, camera: str = CAMERA):
    self._renderer = None
    backend = setup_gl()
    import mujoco

    self._mujoco = mujoco
    self.model = render_model(xml)
    self.data = mujoco.MjData(self.model)
    if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
      raise ValueError(f'camera {camera!r}: not in the model')
    self.camera = camera
    buf = self.model.vis.global_
    if width > buf.offwidth or height > buf.offheight:
      raise ValueError(
        f"{width}x{height}: larger than the model's offscreen buffer {buf.offwidth}x{buf.offheight}"
      )
    try:
      self._renderer = mujoco.Renderer(self.model, height, width)
    except Exception as e:  # noqa: BLE001 - GL failures come as many types
      raise GLUnavailable(_gl_hint(backend, e)) from None
    self.option = mujoco.MjvOption()

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.close()

  def close(self):
    if self._renderer is not None:
      self._renderer.close()
      self._renderer = None

  def frame(self, qpos: np.ndarray, show_robot: bool = True) -> np.ndarray:
    """(H, W, 3) uint8 image of the model posed at `qpos`."""
    mj = self._mujoco
    self.data.qpos[:] = qpos
    self.data.qvel[:] = 0.0
    # Positions, then subtree centres of mass and cameras: what trackcom needs.
    mj.mj_kinematics(self.model, self.data)
    mj.mj_comPos(self.model, self.data)
    mj.mj_camlight(self.model, self.data)
    self.option.geomgroup[ROBOT_GROUP] = 1 if show_robot else 0
    self._renderer.update_scene(self.data, camera=self.camera, scene_option=self.option)
    return self._renderer.render()


def frame_indices(n: int, dt: float, fps: float, seconds: float | None = None) -> np.ndarray:
  """Indices, increasing and distinct, of the samples of a series (n samples every dt s)
  nearest to video frames at `fps` over its first `seconds` (default all); ValueError
  unless fps > 0."""
  if not (fps > 0):
    raise ValueError(f'fps={fps!r}: must be > 0')
  duration = n * dt if seconds is None else min(float(seconds), n * dt)
  t = np.arange(0.0, duration - 1e-9, 1.0 / fps)
  return np.unique(np.clip(np.round(t / dt).astype(int), 0, n - 1))


def video_fps(dt: float, fps: float) -> float:
  """Frames per second the video can really show: at most one recorded sample per frame."""
  return float(min(fps, 1.0 / dt))


@contextlib.contextmanager
def _forking_ffmpeg():
  """JAX warns on every os.fork; subprocess execs ffmpeg at once, which is safe."""
  with warnings.catch_warnings():
    warnings.filterwarnings('ignore', message='os.fork', category=RuntimeWarning)
    yield


def write_mp4(path: Path, frames: Iterable[np.ndarray], fps: float) -> Path:
  """H.264 mp4 (yuv420p, plays in browsers) via imageio-ffmpeg; all or nothing."""
  import imageio_ffmpeg

  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.with_name(f'.{path.name}.tmp.mp4')
  writer = None
  try:
    for img in frames:
      if writer is None:
        h, w = img.shape[:2]
        writer = imageio_ffmpeg.write_frames(
          str(tmp),
          (w, h),
          fps=fps,
          codec='libx264',
          pix_fmt_out='yuv420p',
          macro_block_size=1,
          output_params=['-movflags', '+faststart'],
          ffmpeg_log_level='error',
        )
        with _forking_ffmpeg():
          writer.send(None)  # starts ffmpeg
      writer.send(np.ascontiguousarray(img))
    if writer is None:
      raise ValueError('no frames to write')
    writer.close()
    writer = None
    os.replace(tmp, path)
  finally:
    if writer is not None:
      writer.close()
    tmp.unlink(missing_ok=True)
  return path


def frames(
  xml: str,
  qpos: np.ndarray,
  width: int = WIDTH,
  height: int = HEIGHT,
  camera: str = CAMERA,
  progress: bool = False,
  desc: str = 'render',
) -> Iterator[np.ndarray]:
  """Renders each row of `qpos` (n, nq); a generator, so frames stream to the encoder."""
  from mjxevo import progress as progress_lib

  with FrameRenderer(xml, width, height, camera) as r:
    for q in progress_lib.bar(qpos, desc=desc, unit='frame', enabled=progress):
      yield r.frame(q)


def render_recording(
  xml: str,
  rec,
  out: Path,
  fps: float = FPS,
  seconds: float | None = None,
  width: int = WIDTH,
  height: int = HEIGHT,
  progress: bool = True,
  desc: str = 'render',
) -> Path:
  """mp4 of Recording `rec` (first `seconds`, default all) at up to `fps` frames per second."""
  fps = video_fps(rec.dt, fps)
  idx = frame_indices(len(rec.time), rec.dt, fps, seconds)
  gen = frames(xml, rec.qpos[idx], width, height, progress=progress, desc=desc)
  # Open the GL context before the encoder so a missing GL fails before any file is made.
  first = next(gen)
  return write_mp4(out, _chain(first, gen), fps)


def _chain(first, rest: Iterator) -> Iterator:
  yield first
  yield from rest
