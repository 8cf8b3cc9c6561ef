"""Checkpoints: the whole run state, saved atomically so that a killed run loses nothing.

    RUN_DIR/checkpoints/gen_00000010/
        state.npz    every leaf of the stacked run state (EvoState: PRNG keys, populations,
                     generation counters, champions, their fitness and lanes, the
                     strategy's state), by its pytree path
        meta.json    format, which state of the strategy it holds (STRATEGY_STATE),
                     generation, the run's config.json document (config, hashes),
                     how far metrics.jsonl had been written (lines, bytes, sha256), and
                     shape, dtype and digest of every array
        COMMITTED    written last: the sha256 of meta.json

Atomicity. A checkpoint is built in a hidden folder ``checkpoints/.tmp-…``: each file is
written and fsynced, the folder fsynced, and only then is it renamed to ``gen_N`` in one
``rename(2)`` (atomic on POSIX filesystems) and ``checkpoints/`` fsynced. So a folder named
``gen_N`` is complete whenever it exists, and a killed save leaves only a ``.tmp-`` folder,
which is never read and is removed by the next save. As a second line of defence against a
filesystem that reorders writes across a power loss (or a hand that edits a file), a
checkpoint is used only if COMMITTED matches meta.json and every array matches its digest;
one that fails is reported, never silently skipped. Old checkpoints are pruned (after each
save, and by discard_before) by renaming them to ``.trash-…`` first, so an interrupted prune
never leaves a half-deleted ``gen_N``.

Not orbax: the state is a few small arrays, and a synchronous numpy write with one rename
has no background thread for SIGKILL to cut and no on-disk format that changes under us.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from mjxevo.runio import RunError, WriteError, crash_point, fsync_dir, write_file

FORMAT = 1
DIRNAME = 'checkpoints'
_NAME = re.compile(r'gen_(\d{8,})')


class Checkpoint(NamedTuple):
  path: Path
  generation: int
  meta: dict


def folder(run_dir: Path) -> Path:
  return Path(run_dir) / DIRNAME


def _leaves(state) -> list[tuple[str, Any]]:
  """(name, leaf) by pytree path: '.key', '.population', … for an EvoState."""
  flat, _ = jax.tree_util.tree_flatten_with_path(state)
  return [(jax.tree_util.keystr(path).lstrip('.') or 'leaf', x) for path, x in flat]


def _is_key(x) -> bool:
  return hasattr(x, 'dtype') and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _to_numpy(x) -> tuple[np.ndarray, str | None]:
  """A leaf as plain numpy; typed PRNG keys as their raw data plus the impl's name."""
  if _is_key(x):
    return np.asarray(jax.random.key_data(x)), str(jax.random.key_impl(x))
  return np.asarray(x), None


def _digest(a: np.ndarray) -> str:
  return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


# ---------------------------------------------------------------------------- save


def save(
  run_dir: Path, state, *, generation: int, config_doc: dict, metrics: dict, keep: int
) -> Path:
  """Writes the checkpoint of ``generation`` and keeps the newest ``keep``; returns its path.

  ``config_doc`` is runio.config_doc(cfg); ``metrics`` is MetricsLog.position().
  """
  root = folder(run_dir)
  final = root / f'gen_{generation:08d}'
  tmp = root / f'.tmp-{final.name}-{os.getpid()}'
  arrays, spec = {}, {}
  for name, leaf in _leaves(state):
    a, impl = _to_numpy(leaf)
    arrays[name] = a
    spec[name] = {
      'shape': list(a.shape),
      'dtype': str(a.dtype),
      'sha256': _digest(a),
      'key_impl': impl,
    }
  meta = {
    'checkpoint_format': FORMAT,
    'strategy_state': STRATEGY_STATE,
    'generation': int(generation),
    'run': config_doc,
    'metrics': metrics,
    'arrays': spec,
  }
  meta_bytes = json.dumps(meta, indent=1).encode()
  buf = io.BytesIO()
  np.savez(buf, **arrays)
  try:
    root.mkdir(exist_ok=True)
    _remove_leftovers(root)
    tmp.mkdir()
    write_file(tmp / 'state.npz', buf.getvalue())
    write_file(tmp / 'meta.json', meta_bytes)
    crash_point('checkpoint.commit')  # complete files, no marker, hidden name
    write_file(tmp / 'COMMITTED', hashlib.sha256(meta_bytes).hexdigest().encode())
    fsync_dir(tmp)
    crash_point('checkpoint.rename')  # committed but not yet published
    if final.exists():  # only after the user removed newer ones; replace it whole
      _discard(root, final)
    os.rename(tmp, final)
    fsync_dir(root)
  except OSError as e:
    shutil.rmtree(tmp, ignore_errors=True)
    raise WriteError(
      f'cannot write checkpoint {final}: {e.strerror or e} (errno {e.errno}); '
      'earlier checkpoints are intact'
    ) from None
  _prune(root, keep)
  crash_point('checkpoint.saved')
  return final


def _discard(root: Path, path: Path):
  trash = root / f'.trash-{path.name}-{os.getpid()}'
  os.rename(path, trash)
  crash_point('checkpoint.prune')  # moved aside, not yet deleted
  shutil.rmtree(trash, ignore_errors=True)


def _prune(root: Path, keep: int):
  try:
    for path, _ in _listed(root)[:-keep]:
      _discard(root, path)
    fsync_dir(root)
  except OSError:
    pass  # an old checkpoint left over costs disk space, never correctness


def _remove_leftovers(root: Path):
  for p in root.glob('.*'):
    if p.name.startswith(('.tmp-', '.trash-')):
      shutil.rmtree(p, ignore_errors=True)


def clean(run_dir: Path):
  """Removes what killed saves and prunes left behind (hidden folders only)."""
  root = folder(run_dir)
  if root.is_dir():
    try:
      _remove_leftovers(root)
    except OSError:
      pass


# ---------------------------------------------------------------------------- load


def _listed(root: Path) -> list[tuple[Path, int]]:
  """Published checkpoints, oldest first."""
  if not root.is_dir():
    return []
  out = []
  for p in root.iterdir():
    m = _NAME.fullmatch(p.name)
    if m and p.is_dir():
      out.append((p, int(m.group(1))))
  return sorted(out, key=lambda t: t[1])


def _read(path: Path, name: str) -> bytes:
  try:
    return (path / name).read_bytes()
  except FileNotFoundError:
    raise RunError(
      f'checkpoint {path} is incomplete (no {name}); delete that folder to '
      'resume from the one before it'
    ) from None
  except OSError as e:
    raise RunError(f'checkpoint {path}: cannot read {name} ({e.strerror or e})') from None


def _corrupt(path: Path, why: str) -> RunError:
  return RunError(
    f'checkpoint {path} is corrupt ({why}); delete that folder to resume from the one before it'
  )


def generations(run_dir: Path) -> list[int]:
  """The generations of the run's published checkpoints, oldest first."""
  return [g for _, g in _listed(folder(run_dir))]


def discard_after(run_dir: Path, generation: int):
  """Removes the checkpoints newer than ``generation`` (a run of a batch that ran ahead of
  another before a crash: loop.py resumes all where all were saved)."""
  root = folder(run_dir)
  try:
    for path, g in _listed(root):
      if g > generation:
        _discard(root, path)
    fsync_dir(root)
  except OSError as e:
    raise WriteError(
      f'cannot remove checkpoints of {run_dir} after generation {generation}: {e.strerror or e}'
    ) from None


def discard_before(run_dir: Path, generation: int):
  """Removes the checkpoints older than ``generation``'s, oldest first; none where the run
  has no checkpoint of ``generation`` (the one to resume at). Each is moved aside before it
  is deleted (_discard), so that one cut short leaves the newer ones whole; as with the
  pruning after a save, one that cannot be removed is left: disk space, never correctness."""
  root = folder(run_dir)
  listed = _listed(root)
  if generation not in [g for _, g in listed]:
    return
  try:
    for path, g in listed:
      if g < generation:
        _discard(root, path)
    fsync_dir(root)
  except OSError:
    pass


def latest(run_dir: Path, generation: int | None = None) -> Checkpoint | None:
  """The newest checkpoint of the run (or that of ``generation``), verified; None if there
  is none yet (or none of that generation).

  Hidden folders (saves or prunes that were cut short) are never considered. A published
  checkpoint that fails its checks raises RunError rather than falling back to an older
  one: that is not the trace of a crash but of damage, and the user should know.
  """
  listed = [t for t in _listed(folder(run_dir)) if generation is None or t[1] == generation]
  if not listed:
    return None
  path, generation = listed[-1]
  meta_bytes = _read(path, 'meta.json')
  marker = _read(path, 'COMMITTED').decode(errors='replace').strip()
  if marker != hashlib.sha256(meta_bytes).hexdigest():
    raise _corrupt(path, 'meta.json does not match its COMMITTED digest')
  try:
    meta = json.loads(meta_bytes)
  except (json.JSONDecodeError, UnicodeDecodeError):
    raise _corrupt(path, 'meta.json is not JSON') from None
  if not isinstance(meta, dict) or meta.get('checkpoint_format') != FORMAT:
    fmt = meta.get('checkpoint_format') if isinstance(meta, dict) else None
    raise RunError(
      f'checkpoint {path}: written by an incompatible mjxevo (checkpoint format '
      f'{fmt!r}, this version reads {FORMAT})'
    )
  if meta.get('generation') != generation:
    raise _corrupt(path, f'it says generation {meta.get("generation")!r}')
  for key in ('metrics', 'arrays', 'run'):
    if not isinstance(meta.get(key), dict):
      raise _corrupt(path, f'meta.json has no {key}')
  return Checkpoint(path, generation, meta)


# Leaves added to the run state after checkpoints had been written without them; such a
# checkpoint resumes with the leaf's initial value (the template's), because it changes no
# number of the evolution. champion_lane (train.EvoState): 0, robot 0, where the champions
# were then taken to have scored; it is right again once each seed finds a new champion,
# and until then `mjxevo eval` may not reproduce that seed's saved fitness exactly.
ADDED = ('champion_lane',)
# Likewise, but silently: the paper's GA's state after its last tell (train.EvoState.strategy,
# strategies/paper_ga.py), which its next tell replaces without reading it.
UNREAD = ('strategy.population', 'strategy.fitness', 'strategy.told')


# What train.EvoState.strategy holds, recorded in meta.json: 'asked', the state that the
# strategy's ask returned with the population (strategies/base.py). A checkpoint without the
# key holds 'told': the state after tell, which ask had drawn the population from, its own
# update of the state dropped and redone by the next tell. The two are one state where ask
# leaves the state as it is: the paper's GA, evosax's OpenES, SNES and PGPE
# (tests/test_evosax.py checks), whose old checkpoints resume to the bit. CMA-ES's ask
# loads C and takes its eigen decomposition, which its tell reads: resumed from a 'told'
# state, it would go on otherwise than its run did, so such a checkpoint is refused.
STRATEGY_STATE = 'asked'
ASK_CHANGES_STATE = ('cma_es',)


def _check_strategy_state(ckpt: Checkpoint):
  held = ckpt.meta.get('strategy_state', 'told')
  config = ckpt.meta['run'].get('config')
  evolution = config.get('evolution') if isinstance(config, dict) else None
  name = evolution.get('strategy', 'paper') if isinstance(evolution, dict) else None
  if held != STRATEGY_STATE and name in ASK_CHANGES_STATE:
    raise RunError(
      f'checkpoint {ckpt.path}: its {name} state is the one after tell, as an older mjxevo '
      f'saved it; this one resumes {name} from the state after ask, so the run would not go '
      'on as it would have: resume it with that mjxevo, or train it afresh'
    )


def predates(ckpt: Checkpoint) -> list[str]:
  """The leaves of ``ADDED`` that the checkpoint was written without."""
  return [n for n in ADDED if n not in ckpt.meta['arrays']]


def restore(ckpt: Checkpoint, template):
  """The saved state, as arrays shaped, typed and placed like the leaves of ``template``.

  ``template`` is a freshly initialised state of the current config (train.init_states):
  a leaf missing (but one of ``ADDED`` or ``UNREAD``), extra, or of another shape (a genome
  of the wrong size) raises RunError, as does a strategy state that this mjxevo would resume
  otherwise than the run went on (``STRATEGY_STATE``).
  """
  _check_strategy_state(ckpt)
  path, spec = ckpt.path, ckpt.meta['arrays']
  try:
    with np.load(io.BytesIO(_read(path, 'state.npz')), allow_pickle=False) as z:
      saved = {k: z[k] for k in z.files}
  except RunError:
    raise
  except Exception as e:  # truncated zip, bad header, …
    raise _corrupt(path, f'state.npz unreadable: {type(e).__name__}') from None
  names = [n for n, _ in _leaves(template)]
  absent = [n for n in names if n in ADDED + UNREAD and n not in saved and n not in spec]
  held = sorted(set(names) - set(absent))
  if sorted(saved) != held or sorted(spec) != held:
    raise RunError(
      f'checkpoint {path}: holds {", ".join(sorted(saved))}; this mjxevo needs '
      f'{", ".join(names)} (another version?)'
    )
  flat, treedef = jax.tree_util.tree_flatten(template)
  out = []
  for (name, ref), leaf in zip(_leaves(template), flat):
    if name in absent:
      out.append(leaf)
      continue
    a = saved[name]
    if _digest(a) != spec[name]['sha256']:
      raise _corrupt(path, f'{name} does not match its digest')
    want, impl = _to_numpy(ref)
    if a.shape != want.shape or a.dtype != want.dtype:
      raise RunError(
        f'checkpoint {path}: {name} is {a.dtype}{list(a.shape)}, this config needs '
        f'{want.dtype}{list(want.shape)} (a genome of another size, or another '
        'population or seeds?)'
      )
    if impl is not None:
      a = jax.random.wrap_key_data(a, impl=impl)
    # Committed where the template is (placed on a mesh), else not, as a fresh state: the
    # compiled step's parameters carry the inputs' placement, so a resumed run then loads
    # the program of a fresh one instead of compiling another.
    out.append(jax.device_put(a, leaf.sharding if getattr(leaf, 'committed', False) else None))
  return jax.tree_util.tree_unflatten(treedef, out)
