"""The run folder: what a run leaves behind, written so that a crash never corrupts it.

    config.json     the resolved, validated Config (plus format version and results hash;
                    a run of a batch of several: its record of the batch, batch.Membership)
    model.xml       the generated MJCF of the robot and terrain
    metrics.jsonl   one JSON object per generation and seed, appended after every call
    champions.npz   champion genome, fitness and lane of each seed (replaced atomically)
    checkpoints/    the whole run state every ``run.checkpoint_every`` generations (checkpoint.py)

Hydra, when it launched the run, adds its own ``.hydra/`` folder beside these.

Every file but metrics.jsonl is replaced whole (temporary file, fsync, rename), so it is
either the old or the new version. metrics.jsonl only grows; a checkpoint records how many
bytes of it were written (and their digest), and a resumed run cuts it back to that length,
so a line half-written by a killed process, or lines of generations the checkpoint does not
cover, are dropped and then written again. A failed write (disk full, folder not writable)
raises :class:`WriteError`, one line for the user, and leaves the earlier content in place.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mjxevo import batch as batch_lib
from mjxevo import config as config_lib
from mjxevo.batch import Membership
from mjxevo.config import Config, ConfigError

# 2: run.checkpoint_every/keep_checkpoints/resume, checkpoints/. Folders of format 1 can
# still be read (eval, analysis), but not resumed: they hold no checkpoint.
FORMAT_VERSION = 2
READABLE_FORMATS = (1, 2)
METRICS = 'metrics.jsonl'


class RunError(RuntimeError):
  """A run folder that cannot be used; its message is one line for the user."""


class WriteError(RunError):
  """Writing the run folder failed (disk full, no permission); earlier content is intact."""


def _os_error(path: Path, e: OSError) -> WriteError:
  why = e.strerror or type(e).__name__
  return WriteError(f'cannot write {path}: {why} (errno {e.errno})')


# ---------------------------------------------------------------------------- crash points


_crash_hits: dict[str, int] = {}


def crash_point(name: str):
  """Test hook: ``MJXEVO_CRASH_AT=name`` (or ``name@k``) SIGKILLs this process here.

  Killing a process from outside cannot land inside a given write reliably; the resume
  tests name the moment instead (e.g. ``metrics.append`` with half a line on disk,
  ``checkpoint.rename`` with a complete but unpublished checkpoint). Nothing happens unless
  the variable is set; SIGKILL, not an exception, so no cleanup code runs.
  """
  spec = os.environ.get('MJXEVO_CRASH_AT')
  if not spec:
    return
  target, _, count = spec.partition('@')
  if target != name:
    return
  _crash_hits[name] = _crash_hits.get(name, 0) + 1
  if _crash_hits[name] >= int(count or 1):
    os.kill(os.getpid(), signal.SIGKILL)


# ---------------------------------------------------------------------------- atomic writes


def fsync_dir(path: Path):
  """Makes a rename or a new entry in ``path`` durable (POSIX; a no-op where unsupported)."""
  try:
    fd = os.open(path, os.O_RDONLY)
  except OSError:
    return
  try:
    os.fsync(fd)
  except OSError:
    pass  # some filesystems cannot fsync a directory; the rename is still atomic
  finally:
    os.close(fd)


def write_file(path: Path, data: bytes):
  """Writes and fsyncs a new file (no rename: for files inside a temporary folder)."""
  with open(path, 'wb') as f:
    f.write(data)
    f.flush()
    os.fsync(f.fileno())


def atomic_write_bytes(path: Path, data: bytes):
  """Writes via a temporary file in the same folder, fsync and rename: all or nothing."""
  path = Path(path)
  tmp = path.parent / f'.{path.name}.{os.getpid()}.tmp'
  try:
    with open(tmp, 'wb') as f:
      f.write(data[: len(data) // 2])
      f.flush()
      crash_point(f'write:{path.name}')  # a kill here leaves only the temporary file
      f.write(data[len(data) // 2 :])
      f.flush()
      os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)
  except OSError as e:
    tmp.unlink(missing_ok=True)
    raise _os_error(path, e) from None
  except BaseException:
    tmp.unlink(missing_ok=True)
    raise


def clean_temporaries(run_dir: Path):
  """Removes the temporary files of writes that a killed process left unfinished."""
  for p in Path(run_dir).glob('.*.tmp'):
    p.unlink(missing_ok=True)


def ensure_dir(path: Path) -> Path:
  path = Path(path)
  try:
    path.mkdir(parents=True, exist_ok=True)
  except OSError as e:
    raise WriteError(
      f'cannot create run folder {path}: {e.strerror or e} (errno {e.errno})'
    ) from None
  if not os.access(path, os.W_OK | os.X_OK):
    raise WriteError(f'cannot write run folder {path}: permission denied')
  return path


# ---------------------------------------------------------------------------- config


def config_doc(cfg: Config, membership: Membership | None = None) -> dict:
  """config.json's document (also every checkpoint's ``run``): the config, its hashes and,
  for a run of a batch of several, its record of the batch."""
  doc = {
    'format': FORMAT_VERSION,
    'results_hash': cfg.results_hash(),
    'resume_hash': cfg.resume_hash(),
    'config': cfg.to_dict(),
  }
  if membership is not None:
    doc['batch'] = membership.to_doc()
  return doc


def write_config(run_dir: Path, cfg: Config, xml: str, membership: Membership | None = None):
  atomic_write_bytes(
    Path(run_dir) / 'config.json', json.dumps(config_doc(cfg, membership), indent=2).encode()
  )
  atomic_write_bytes(Path(run_dir) / 'model.xml', xml.encode())


# Keys added after runs were written: a saved config without one ran as the value here, not
# as today's default (sim.linesearch: MJX's own solver until 2026-12-12, benchmarks/NOTES.md
# §2c; sim.broadphase: MJX's sort over every wall segment, before sim/walls.py;
# terrain.contacts_per_leg: 6, i.e. 32 contact slots for the quadruped on the bumps), so that
# such a run resumes and re-evaluates on the physics it was trained on.
SETTINGS_BEFORE_KEY = {
  ('sim', 'linesearch'): 'mjx',
  ('sim', 'broadphase'): 'mjx',
  ('terrain', 'contacts_per_leg'): 6,
}


def run_from_doc(
  doc: Any, where: Path, formats=READABLE_FORMATS
) -> tuple[Config, Membership | None]:
  """The Config of a config.json (or checkpoint) document and, for a run of a batch of
  several, its record of the batch (a controller=pair half written before batches: read as
  the pair's batch, batch.legacy_pair); RunError if it is not one."""
  fmt = doc.get('format') if isinstance(doc, dict) else None
  if fmt not in formats:
    raise RunError(
      f'{where}: written by an incompatible mjxevo (format {fmt!r}; this '
      f'version reads {", ".join(map(str, formats))})'
    )
  if not isinstance(doc.get('config'), dict):
    raise RunError(f'{where}: corrupt (no config)')
  raw = doc['config']
  for (section, key), then in SETTINGS_BEFORE_KEY.items():
    if isinstance(raw.get(section), dict) and key not in raw[section]:
      raw = {**raw, section: {**raw[section], key: then}}
  membership = None
  paired = isinstance(raw.get('controller'), dict) and raw['controller'].get('paired') is True
  try:
    if 'batch' in doc:
      membership = Membership.from_doc(doc['batch'])
    elif paired:
      raw, membership = batch_lib.legacy_pair(raw)
  except ValueError as e:
    what = 'a controller=pair half' if 'batch' not in doc else 'a run of a batch'
    raise RunError(f'{where}: {what} this mjxevo cannot read ({e})') from None
  try:
    cfg = config_lib.from_dict(raw)
  except ConfigError as e:
    raise RunError(f'{where}: its config is not valid for this mjxevo ({e})') from None
  if membership is not None:
    mine = membership.members[membership.index]
    if not cfg.controller.paired or mine != batch_lib.Member.of(cfg, mine.dir):
      raise RunError(f'{where}: corrupt (its batch record does not describe its config)')
  elif cfg.controller.paired:
    raise RunError(f'{where}: corrupt (controller.paired without a batch record)')
  return cfg, membership


def read_json(path: Path) -> Any:
  try:
    return json.loads(Path(path).read_bytes())
  except (json.JSONDecodeError, UnicodeDecodeError) as e:
    raise RunError(f'{path}: corrupt or truncated ({getattr(e, "msg", e)})') from None
  except OSError as e:
    raise RunError(f'{path}: cannot read ({e.strerror or e})') from None


def read_run(run_dir: Path, formats=READABLE_FORMATS) -> tuple[Config, Membership | None]:
  """A run folder's Config and, if it is a run of a batch of several, its batch record."""
  path = Path(run_dir) / 'config.json'
  if not path.is_file():
    _refuse_batch_root(run_dir)
    raise RunError(f'{run_dir}: not a run folder (no config.json)')
  return run_from_doc(read_json(path), path, formats)


def read_config(run_dir: Path, formats=READABLE_FORMATS) -> Config:
  return read_run(run_dir, formats)[0]


def membership(run_dir: Path) -> Membership | None:
  """The batch record of the run in ``run_dir``, None where there is none or no run."""
  path = Path(run_dir) / 'config.json'
  if not path.is_file():
    return None
  try:
    return read_run(run_dir)[1]
  except RunError:
    return None


def batches_at(root: Path) -> list[list[Path]]:
  """The batches whose root is ``root`` (a sweep's folder may hold several): each a list of
  its run folders in the batch's order, the batches in the order of their first folder."""
  root = Path(root)
  if not root.is_dir() or (root / 'config.json').is_file():
    return []
  seen, out = set(), []
  for child in sorted(p for p in root.iterdir() if p.is_dir()):
    try:  # (runs in folders below the root's children are not found)
      m = read_run(child)[1] if (child / 'config.json').is_file() else None
    except RunError:
      if _claims_batch(child / 'config.json'):
        raise  # a run of a batch that cannot be read: say why, not 'no run here'
      continue
    if m is None or m.root_of(child) != Path(os.path.normpath(root.absolute())):
      continue
    key = m.members
    if key not in seen:
      seen.add(key)
      out.append([root / mem.dir for mem in m.members])
  return out


def _claims_batch(path: Path) -> bool:
  """config.json ``path`` says its run is of a batch (readable or not)."""
  try:
    doc = json.loads(Path(path).read_bytes())
  except (OSError, ValueError):
    return False
  ctrl = (doc.get('config') or {}).get('controller') if isinstance(doc, dict) else None
  return isinstance(doc, dict) and (
    'batch' in doc or (isinstance(ctrl, dict) and ctrl.get('paired') is True)
  )


def _refuse_batch_root(run_dir: Path):
  """A command that takes one run, given a batch's root folder: name one of its runs."""
  batches = batches_at(run_dir)
  if batches:
    runs = [d for b in batches for d in b]
    names = ' or '.join(map(str, runs)) if len(runs) <= 3 else f'e.g. {runs[0]}'
    raise RunError(
      f'{run_dir} holds a batch of {len(runs)} runs trained together: name one, {names}'
    )


def run_folders(paths) -> list[Path]:
  """Run folders named by ``paths``, a batch's root folder standing for its runs."""
  out = []
  for p in map(Path, paths):
    batches = batches_at(p)
    out += [d for b in batches for d in b] if batches else [p]
  return out


def holds_run(run_dir: Path) -> str | None:
  """What shows that ``run_dir`` already holds a run (a file name), or None."""
  run_dir = Path(run_dir)
  if (run_dir / 'config.json').exists():
    return 'config.json'
  for b in batches_at(run_dir):  # the root of a batch: its runs' folders (loop.py)
    return f'{b[0].relative_to(run_dir).as_posix()}/config.json'
  if (run_dir / 'checkpoints').exists():
    return 'checkpoints/'
  m = run_dir / METRICS
  if m.exists() and m.stat().st_size > 0:
    return METRICS
  return None


# ---------------------------------------------------------------------------- metrics


class MetricsLog:
  """Appends to metrics.jsonl and knows its position: lines, bytes and their sha256.

  The position goes into every checkpoint; :meth:`resume` cuts the file back to it.
  """

  def __init__(self, run_dir: Path):
    self.path = Path(run_dir) / METRICS
    self.lines, self.bytes, self._sha = 0, 0, hashlib.sha256()

  def position(self) -> dict:
    return {'lines': self.lines, 'bytes': self.bytes, 'sha256': self._sha.hexdigest()}

  def start(self):
    """An empty log for a run that starts at generation 0."""
    atomic_write_bytes(self.path, b'')
    self.lines, self.bytes, self._sha = 0, 0, hashlib.sha256()

  def verify(self, pos: dict, generation: int):
    """RunError unless the file still begins with what the checkpoint saw; reads only.

    Returns the sha256 of that beginning (None if the file and the position are empty).
    """
    n, digest, lines = int(pos['bytes']), pos['sha256'], int(pos['lines'])
    at = f'the checkpoint of generation {generation} recorded {lines} lines ({n} bytes)'
    if not self.path.is_file():
      if n:
        raise RunError(f'{self.path}: missing; {at}; cannot resume without losing them')
      return None
    size = self.path.stat().st_size
    if size < n:
      raise RunError(
        f'{self.path}: {size} bytes, but {at}: it was truncated or replaced; '
        'cannot resume without losing lines'
      )
    with open(self.path, 'rb') as f:
      head = f.read(n)
    sha = hashlib.sha256(head)
    if sha.hexdigest() != digest or head.count(b'\n') != lines:
      raise RunError(
        f'{self.path}: its first {n} bytes differ from what {at} (edited or '
        'replaced?); cannot resume safely'
      )
    return sha

  def resume(self, pos: dict, generation: int):
    """Checks that the file still begins with what the checkpoint saw, then cuts it there."""
    n, lines = int(pos['bytes']), int(pos['lines'])
    sha = self.verify(pos, generation)
    if sha is None:
      return self.start()
    size = self.path.stat().st_size
    try:
      if size > n:
        os.truncate(self.path, n)
        with open(self.path, 'rb+') as f:
          os.fsync(f.fileno())
    except OSError as e:
      raise _os_error(self.path, e) from None
    self.lines, self.bytes, self._sha = lines, n, sha

  def append(self, rows: Iterable[dict[str, Any]]):
    data = b''.join(json.dumps(r).encode() + b'\n' for r in rows)
    # Two writes split inside the last line (never at a line boundary), so that the
    # crash_point test hook leaves a torn line on disk, as a real kill mid-write would.
    last = data.rfind(b'\n', 0, len(data) - 1) + 1
    cut = last + (len(data) - last) // 2
    try:
      with open(self.path, 'ab') as f:
        try:
          f.write(data[:cut])
          f.flush()
          crash_point('metrics.append')  # a kill here leaves half a line on disk
          f.write(data[cut:])
          f.flush()
          os.fsync(f.fileno())
        except OSError:
          f.truncate(self.bytes)  # no half line left behind where we can help it
          raise
    except OSError as e:
      raise _os_error(self.path, e) from None
    self.lines += data.count(b'\n')
    self.bytes += len(data)
    self._sha.update(data)


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
  path = Path(run_dir) / METRICS
  if not path.is_file():
    return []
  out = []
  for i, line in enumerate(path.read_text().splitlines()):
    if line.strip():
      try:
        out.append(json.loads(line))
      except json.JSONDecodeError:
        raise RunError(f'{path}: line {i + 1} is corrupt or truncated') from None
  return out


# ---------------------------------------------------------------------------- champions


def save_champions(
  run_dir: Path, seeds, genomes: np.ndarray, fitness: np.ndarray, generation: int, lanes
):
  """``lanes``: each champion's population index where it scored ``fitness``
  (EvoState.champion_lane), which `mjxevo eval` and the recordings re-simulate it at."""
  buf = io.BytesIO()
  np.savez(
    buf,
    seeds=np.asarray(seeds, np.int64),
    genomes=np.asarray(genomes, np.float32),
    fitness=np.asarray(fitness, np.float32),
    generation=np.int64(generation),
    lanes=np.asarray(lanes, np.int64),
  )
  atomic_write_bytes(Path(run_dir) / 'champions.npz', buf.getvalue())


CHAMPION_KEYS = ('seeds', 'genomes', 'fitness', 'generation')


def load_champions(
  run_dir: Path, genome_size: int | None = None, population: int | None = None
) -> dict[str, np.ndarray]:
  """seeds, genomes, fitness, generation and lanes of champions.npz; ``genome_size`` and
  ``population`` (the lanes' bound), where given, are checked."""
  path = Path(run_dir) / 'champions.npz'
  if not path.is_file():
    _refuse_batch_root(run_dir)
    raise RunError(f'{run_dir}: no champions.npz (has the run finished a generation?)')
  try:
    with np.load(path, allow_pickle=False) as z:
      missing = [k for k in CHAMPION_KEYS if k not in z]
      if missing:
        raise RunError(f'{path}: not a champions file (no {", ".join(missing)})')
      out = {k: z[k] for k in CHAMPION_KEYS}
      # Files written before the lanes were kept have none: read as 0 (robot 0, the elite,
      # where eval and recordings then re-simulated every champion), so that older runs
      # still evaluate and record; a champion that scored its saved fitness at another
      # lane may then re-evaluate to another value (README, "Re-evaluation and round-off").
      out['lanes'] = z['lanes'] if 'lanes' in z else np.zeros(len(out['seeds']), np.int64)
  except RunError:
    raise
  except Exception as e:  # zipfile/pickle/format errors of a truncated or foreign file
    raise RunError(f'{path}: corrupt or truncated ({type(e).__name__})') from None
  g = out['genomes']
  if g.ndim != 2 or (genome_size is not None and g.shape[1] != genome_size):
    raise RunError(f'{path}: genomes of shape {g.shape}, the config needs (seeds, {genome_size})')
  n = g.shape[0]
  if out['seeds'].shape != (n,) or out['fitness'].shape != (n,) or out['lanes'].shape != (n,):
    raise RunError(
      f'{path}: {n} genomes but seeds {out["seeds"].shape}, fitness '
      f'{out["fitness"].shape} and lanes {out["lanes"].shape}: corrupt'
    )
  lanes = out['lanes']
  if (
    lanes.dtype.kind not in 'iu'
    or np.any(lanes < 0)
    or (population is not None and np.any(lanes >= population))
  ):
    raise RunError(
      f'{path}: lanes {lanes.tolist()} are not population indices'
      + (f' in 0..{population - 1}' if population is not None else '')
      + ': corrupt'
    )
  return out
