"""Interactive 3D page of a recorded episode, drawn by brax's HTML viewer (three.js).

The viewer reads `brax.io.json.dumps(sys, states)`: a brax System (geoms per link) and, per
frame, each link's world pose `x.pos` (links, 3) and `x.rot` (links, 4, quaternion w x y z).
Both come from the MuJoCo model of the run: the System by `brax.io.mjcf.load_model` on the
very MjModel whose forward kinematics (mj_kinematics, CPU) turns each recorded qpos into body
poses (xpos, xquat), so links and poses line up by construction. The viewer plays one
state per `sys.opt.timestep`, which is set to the frame interval, so playback is real time.

The page carries everything it runs, so it works offline and from file:// (nothing is
fetched when it opens): three.js, OrbitControls, lil-gui and pako's inflate from
mjxevo/analysis/static/ (versions and licences in its README: those brax's own template
names), brax's viewer modules from the installed brax package, and the trajectory. File
URLs cannot serve ES modules (Chromium refuses them as cross-origin), so each module is
embedded as text and handed to the browser as a blob: URL through an import map that the
page writes before any module loads.
"""

from __future__ import annotations

import base64
import re
import zlib
from importlib import resources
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
  from brax.io import mjcf

  import mjxevo.sim  # noqa: F401  (first: silences mujoco.mjx's import-time print)

  sys_ = mjcf.load_model(model)
  return sys_.replace(opt=sys_.opt.replace(timestep=float(frame_dt)))


def page(
  xml: str,
  qpos: np.ndarray,
  dt: float,
  fps: float = FPS,
  seconds: float | None = None,
  title: str | None = None,
) -> str:
  """HTML page replaying the rows of `qpos` (sampled every `dt` s) at up to `fps`.

  Self-contained: opened without a network it draws the robot (tests/test_render.py
  checks it in headless Chromium).
  """
  import warnings

  import mujoco
  from brax.base import Transform
  from brax.io import json as brax_json

  import mjxevo.sim  # noqa: F401  (first: silences mujoco.mjx's import-time print)
  from mjxevo.analysis.render import frame_indices, video_fps

  fps = video_fps(dt, fps)
  idx = frame_indices(len(qpos), dt, fps, seconds)
  model = mujoco.MjModel.from_xml_string(xml)
  pos, rot = body_poses(model, np.asarray(qpos)[idx])
  with warnings.catch_warnings():
    warnings.simplefilter('ignore', UserWarning)  # brax: "System ... not actively maintained"
    sys_ = brax_system(model, 1.0 / fps)
  states = [_Frame(Transform(pos=p, rot=r)) for p, r in zip(pos, rot)]
  system = base64.b64encode(zlib.compress(brax_json.dumps(sys_, states).encode())).decode()
  heading = f'{title} — mjxevo (brax viewer)' if title else 'mjxevo (brax viewer)'
  return _PAGE.format(title=_escape(heading), scripts=_scripts(), system=system)


# The vendored files (mjxevo/analysis/static/README.md) and what the page calls them: the
# names brax's viewer imports, as brax's own template maps them to these versions.
_CLASSIC = ('three-0.150.1.min.js', 'pako-2.1.0-inflate.min.js')  # window.THREE, window.pako
_MODULES = {
  'three/addons/controls/OrbitControls.js': 'three-0.150.1-OrbitControls.js',
  'lilgui': 'lil-gui-0.18.0.esm.min.js',
}

# 'three' as a module: the names of the global THREE that three.min.js defined.
_BOOT = """(function () {
  var url = function (text) {
    return URL.createObjectURL(new Blob([text], {type: 'text/javascript'}));
  };
  var imports = {three: url(Object.keys(THREE).map(function (k) {
    return 'export const ' + k + ' = window.THREE.' + k + ';';
  }).join('\\n'))};
  document.querySelectorAll('script[data-module]').forEach(function (s) {
    imports[s.dataset.module] = url(s.textContent);
  });
  var map = document.createElement('script');
  map.type = 'importmap';
  map.textContent = JSON.stringify({imports: imports});
  document.head.appendChild(map);
})();"""

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; padding: 0; }}
  #brax-viewer {{ height: 100vh; width: 100vw; overflow: hidden; }}
</style>
{scripts}
<script>
  // The system and trajectory: zlib-compressed brax JSON, base64 (brax.io.html's format).
  var system = "{system}";
  system = JSON.parse(new TextDecoder('utf-8').decode(pako.inflate(
      Uint8Array.from(atob(system), function (c) {{ return c.charCodeAt(0); }}))));
</script>
</head>
<body>
<div id="brax-viewer"></div>
<script type="module">
  import {{Viewer}} from 'brax/viewer.js';
  var viewer = new Viewer(document.getElementById('brax-viewer'), system);
</script>
</body>
</html>
"""


def _static(name: str) -> str:
  return resources.files('mjxevo.analysis').joinpath('static', name).read_text('utf-8')


def _brax_modules() -> dict[str, str]:
  """brax's viewer modules (brax/visualizer/js/), by the names the page imports them as.

  Their relative imports ('./animator.js') become bare names ('brax/animator.js'): a
  module from a blob: URL has no folder to resolve a relative name against.
  """
  folder = resources.files('brax').joinpath('visualizer', 'js')
  mods = {}
  for f in sorted(folder.iterdir(), key=lambda f: f.name):
    if f.name.endswith('.js'):
      text = f.read_text('utf-8')
      mods[f'brax/{f.name}'] = re.sub(
        r"""from (['"])\./([\w.-]+\.js)\1""", r'from \1brax/\2\1', text
      )
  return mods


def _inline(text: str, name: str) -> str:
  """`text` as the body of a <script> element; refused where HTML would end it early."""
  low = text.lower()
  if '</script' in low or '<!--' in low:
    raise ValueError(f'{name}: holds </script or <!--, which cannot be inlined verbatim')
  return text


def _scripts() -> str:
  """The <script> elements that carry every file the viewer runs, then the import map."""
  parts = [f'<script>\n{_inline(_static(n), n)}\n</script>' for n in _CLASSIC]
  mods = {k: _static(n) for k, n in _MODULES.items()} | _brax_modules()
  parts += [
    f'<script type="text/plain" data-module="{k}">\n{_inline(t, k)}\n</script>'
    for k, t in mods.items()
  ]
  parts.append(f'<script>\n{_BOOT}\n</script>')
  return '\n'.join(parts)


def _escape(s: str) -> str:
  import html as html_lib

  return html_lib.escape(str(s), quote=True)


def save_page(
  path: Path,
  xml: str,
  rec,
  fps: float = FPS,
  seconds: float | None = None,
  title: str | None = None,
) -> Path:
  """The page of Recording `rec`, written atomically to `path`."""
  return files.write_text(path, page(xml, rec.qpos, rec.dt, fps, seconds, title))
