"""Evaluators: MJX (mjx_rollout) and, as its peer, CPU MuJoCo."""
import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" to stdout when the optional Warp backend is
# absent; that would corrupt `--json` output, so the first import is made silent here.
with _contextlib.redirect_stdout(_io.StringIO()):
  from mujoco import mjx as _mjx  # noqa: F401
