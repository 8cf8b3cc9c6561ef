"""The run folder: what a run leaves behind, written so that a crash never corrupts it.

    config.json     the resolved, validated Config (plus format version and results hash)
    model.xml       the generated MJCF of the robot and terrain
    metrics.jsonl   one JSON object per generation and seed
    champions.npz   champion genome and fitness of each seed (replaced atomically)

Hydra, when it launched the run, adds its own ``.hydra/`` folder beside these.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mjxevo import config as config_lib
from mjxevo.config import Config

FORMAT_VERSION = 1


class RunError(RuntimeError):
  """A run folder that cannot be used; its message is one line for the user."""


def atomic_write_bytes(path: Path, data: bytes):
  """Writes via a temporary file in the same folder, fsync and rename: all or nothing."""
  path = Path(path)
  fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
  try:
    with os.fdopen(fd, 'wb') as f:
      f.write(data)
      f.flush()
      os.fsync(f.fileno())
    os.replace(tmp, path)
  except BaseException:
    Path(tmp).unlink(missing_ok=True)
    raise


def write_config(run_dir: Path, cfg: Config, xml: str):
  doc = {'format': FORMAT_VERSION, 'results_hash': cfg.results_hash(), 'config': cfg.to_dict()}
  atomic_write_bytes(run_dir / 'config.json', json.dumps(doc, indent=2).encode())
  atomic_write_bytes(run_dir / 'model.xml', xml.encode())


def read_config(run_dir: Path) -> Config:
  path = Path(run_dir) / 'config.json'
  if not path.is_file():
    raise RunError(f'{run_dir}: not a run folder (no config.json)')
  try:
    doc = json.loads(path.read_text())
  except (json.JSONDecodeError, UnicodeDecodeError) as e:
    raise RunError(f'{path}: corrupt ({e.msg if hasattr(e, "msg") else e})') from None
  if not isinstance(doc, dict) or doc.get('format') != FORMAT_VERSION:
    raise RunError(f'{path}: written by an incompatible mjxevo (format '
                   f'{doc.get("format") if isinstance(doc, dict) else "?"}, '
                   f'this version reads {FORMAT_VERSION})')
  return config_lib.from_dict(doc['config'])


def append_metrics(run_dir: Path, rows: Iterable[dict[str, Any]]):
  with open(Path(run_dir) / 'metrics.jsonl', 'a') as f:
    for r in rows:
      f.write(json.dumps(r) + '\n')
    f.flush()
    os.fsync(f.fileno())


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
  path = Path(run_dir) / 'metrics.jsonl'
  if not path.is_file():
    return []
  return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def save_champions(run_dir: Path, seeds, genomes: np.ndarray, fitness: np.ndarray,
                   generation: int):
  import io
  buf = io.BytesIO()
  np.savez(buf, seeds=np.asarray(seeds, np.int64), genomes=np.asarray(genomes, np.float32),
           fitness=np.asarray(fitness, np.float32), generation=np.int64(generation))
  atomic_write_bytes(Path(run_dir) / 'champions.npz', buf.getvalue())


def load_champions(run_dir: Path, genome_size: int | None = None) -> dict[str, np.ndarray]:
  path = Path(run_dir) / 'champions.npz'
  if not path.is_file():
    raise RunError(f'{run_dir}: no champions.npz (has the run finished a generation?)')
  try:
    with np.load(path) as z:
      out = {k: z[k] for k in ('seeds', 'genomes', 'fitness', 'generation')}
  except Exception as e:  # zipfile/pickle/format errors of a truncated or foreign file
    raise RunError(f'{path}: corrupt or truncated ({type(e).__name__})') from None
  g = out['genomes']
  if g.ndim != 2 or (genome_size is not None and g.shape[1] != genome_size):
    raise RunError(f'{path}: genomes of shape {g.shape}, the config needs '
                   f'(seeds, {genome_size})')
  return out
