"""Interactive 3D page of a recorded episode, drawn by brax's HTML viewer (three.js).

`brax.io.html.render(sys, states)` needs a brax System (geoms per link) and, per frame, each
link's world pose `x.pos` (links, 3) and `x.rot` (links, 4, quaternion w x y z). Both come
from the MuJoCo model of the run: the System by `brax.io.mjcf.load_model` on the very
MjModel whose forward kinematics (mj_kinematics, CPU) turns each recorded qpos into body
poses (xpos, xquat), so links and poses line up by construction. The viewer plays one
state per `sys.opt.timestep`, which is set to the frame interval, so playback is real time.

The page loads three.js and brax's viewer script from public CDNs (unpkg, jsDelivr) when
opened; the trajectory itself is embedded in the page.
"""
from __future__ import annotations

import base64
import json
import re
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjxevo.analysis import files

FPS = 30


class _Frame(NamedTuple):
  """What brax.io.json reads of a brax State: the link transforms `x`."""

  x: object  # brax.base.Transform with pos (links, 3), rot (links, 4)


def body_poses(model, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """(pos (n, nbody-1, 3), quat (n, nbody-1, 4)) of every body but the world, per qpos row."""
  import mujoco
  d = mujoco.MjData(model)
  pos = np.empty((len(qpos), model.nbody - 1, 3))
  rot = np.empty((len(qpos), model.nbody - 1, 4))
  for i, q in enumerate(qpos):
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    pos[i], rot[i] = d.xpos[1:], d.xquat[1:]
  return pos, rot


def brax_system(model, frame_dt: float):
  """brax System of an MjModel, its timestep set to the interval between frames."""
  import mjxevo.sim  # noqa: F401  (first: silences mujoco.mjx's import-time print)
  from brax.io import mjcf
  sys_ = mjcf.load_model(model)
  return sys_.replace(opt=sys_.opt.replace(timestep=float(frame_dt)))


def page(xml: str, qpos: np.ndarray, dt: float, fps: float = FPS,
         seconds: float | None = None, title: str | None = None) -> str:
  """HTML page replaying the rows of `qpos` (sampled every `dt` s) at up to `fps`."""
  import warnings
  import mjxevo.sim  # noqa: F401  (first: silences mujoco.mjx's import-time print)
  import mujoco
  from brax.base import Transform
  from brax.io import html
  from mjxevo.analysis.render import frame_indices, video_fps
  fps = video_fps(dt, fps)
  idx = frame_indices(len(qpos), dt, fps, seconds)
  model = mujoco.MjModel.from_xml_string(xml)
  pos, rot = body_poses(model, np.asarray(qpos)[idx])
  with warnings.catch_warnings():
    warnings.simplefilter('ignore', UserWarning)  # brax: "System ... not actively maintained"
    sys_ = brax_system(model, 1.0 / fps)
  states = [_Frame(Transform(pos=p, rot=r)) for p, r in zip(pos, rot)]
  text = html.render(sys_, states, height='100vh', colab=False)
  if title:
    text = text.replace('<title>Brax visualizer</title>',
                        f'<title>{_escape(title)} — mjxevo (brax viewer)</title>', 1)
  return text


def _escape(s: str) -> str:
  import html as html_lib
  return html_lib.escape(str(s), quote=True)


def save_page(path: Path, xml: str, rec, fps: float = FPS, seconds: float | None = None,
              title: str | None = None) -> Path:
  """The page of Recording `rec`, written atomically to `path`."""
  return files.write_text(path, page(xml, rec.qpos, rec.dt, fps, seconds, title))


def embedded_system(text: str) -> dict:
  """The system JSON a page carries (decoded as the page's script does); for checks."""
  m = re.search(r'var system = "([A-Za-z0-9+/=]*)"', text)
  if m is None:
    raise ValueError('no embedded brax system in the page')
  return json.loads(zlib.decompress(base64.b64decode(m.group(1))).decode())
