"""Atomic writes of analysis outputs (recordings, plots, pages, reports).

All or nothing through runio.atomic_write_bytes (temporary file, fsync, rename), with the
parent folders made first: outputs go into folders (recordings/, angles/, videos/) that a
run folder does not have yet.
"""

from __future__ import annotations

from pathlib import Path

from mjxevo import runio


def write_bytes(path: Path, data: bytes) -> Path:
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  runio.atomic_write_bytes(path, data)
  return path


def write_text(path: Path, text: str) -> Path:
  return write_bytes(path, text.encode('utf-8'))
