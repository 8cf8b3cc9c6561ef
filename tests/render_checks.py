"""What the render tests read back from rendered output (test helpers, not the package's):
an mp4's frames, a frame with and without the robot, and the brax system a viewer page
carries."""

import base64
import json
import re
import zlib

import numpy as np

from mjxevo.analysis import render


def read_mp4(path) -> list[np.ndarray]:
  """Decoded (H, W, 3) uint8 frames of an mp4 (render.write_mp4's)."""
  import imageio_ffmpeg

  reader = imageio_ffmpeg.read_frames(str(path))
  with render._forking_ffmpeg():
    meta = next(reader)
  w, h = meta['size']
  return [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in reader]


def robot_pixels(
  xml: str, qpos: np.ndarray | None = None, width: int = 320, height: int = 240
) -> tuple[np.ndarray, np.ndarray]:
  """(with robot, without robot) images of one pose (default the model's qpos0): what the
  robot adds to the scene (render.FrameRenderer, its geom group shown and hidden)."""
  with render.FrameRenderer(xml, width, height) as r:
    q = r.model.qpos0 if qpos is None else qpos
    return r.frame(q, show_robot=True), r.frame(q, show_robot=False)


def embedded_system(text: str) -> dict:
  """The brax system JSON a viewer page carries, decoded as the page's script decodes it."""
  m = re.search(r'var system = "([A-Za-z0-9+/=]*)"', text)
  if m is None:
    raise ValueError('no embedded brax system in the page')
  return json.loads(zlib.decompress(base64.b64decode(m.group(1))).decode())
