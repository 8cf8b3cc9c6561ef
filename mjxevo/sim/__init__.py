"""Evaluators: MJX (mjx_step, mjx_rollout) and, as its peer, CPU MuJoCo.

mjx_step, solver and walls use MJX's private ``mujoco.mjx._src`` modules and inline its
forward pass as one release writes them, and the tests compare their step with ``mj_step``
of the C engine of the same release. So the supported versions are one minor release of
each, :data:`SUPPORTED` (pyproject.toml's bounds); importing this package with another
raises :class:`UnsupportedVersion` rather than let a changed private module give a wrong
number. To check an upgrade (benchmarks/NOTES.md §3 says what to compare), set
``MJXEVO_ANY_MUJOCO=1`` to import anyway, then run the tests.
"""

import contextlib as _contextlib
import importlib.metadata as _md
import io as _io
import os as _os
import re as _re

# (distribution, (lowest supported, first unsupported)) as (major, minor): pyproject.toml's.
SUPPORTED = (('mujoco', ((4, 1), (4, 2))), ('mujoco-mjx', ((4, 1), (4, 2))))


class UnsupportedVersion(ImportError):
  """An installed mujoco or mujoco-mjx outside :data:`SUPPORTED`."""


def _minor(version: str) -> tuple[int, int] | None:
  """(major, minor) of a version string such as '4.1.0' or '4.1.0.dev1', else None."""
  found = _re.match(r'(\d+)\.(\d+)', version)
  return (int(found[1]), int(found[2])) if found else None


def check_versions(installed=None) -> None:
  """Raises UnsupportedVersion (one line: what is installed, what is supported, the pip
  command) unless every distribution of SUPPORTED is in its range. ``installed``:
  {distribution: version} (default: the installed distributions' metadata)."""
  if _os.environ.get('MJXEVO_ANY_MUJOCO') == '1':
    return
  bad = []
  for dist, (lo, hi) in SUPPORTED:
    try:
      version = installed[dist] if installed is not None else _md.version(dist)
    except (KeyError, _md.PackageNotFoundError):
      version = 'none'
    minor = _minor(version)
    if minor is None or not lo <= minor < hi:
      bad.append((dist, version, lo, hi))
  if bad:
    have = ', '.join(f'{d} {v}' for d, v, _, _ in bad)
    want = [f'{d}>={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}' for d, _, lo, hi in bad]
    fix = ' '.join(f"'{w}'" for w in want)
    raise UnsupportedVersion(
      f'mjxevo needs {", ".join(want)} (it uses private MJX modules); '
      f'installed: {have}. Fix: pip install {fix}'
    )


check_versions()

# mujoco.mjx prints "Failed to import warp" to stdout when the optional Warp backend is
# absent; that would corrupt `--json` output, so the first import is made silent here.
with _contextlib.redirect_stdout(_io.StringIO()):
  from mujoco import mjx as _mjx  # noqa: F401
