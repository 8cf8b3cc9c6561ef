"""What a study piece records of itself (STUDY/pieces.jsonl) and what it reads back from the
pieces before it: the machine and software it ran on, and each job's seconds on a kind of
device, from which a piece decides whether a job fits its budget and how much is left.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import socket
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

from mjxevo import runio

if TYPE_CHECKING:
  from mjxevo.study import StudyConfig


# /proc/cpuinfo flag → the name host_cpu gives it, widest first
_ISAS = (('avx512f', 'avx512'), ('avx2', 'avx2'), ('avx', 'avx'), ('sse4_2', 'sse4_2'))


def host_cpu() -> str:
  """The host CPU's vendor and widest x86 vector extension, e.g. 'AuthenticAMD avx2'
  (Linux; elsewhere platform.processor()). XLA's CPU code and numpy's kernels are chosen
  for it, so two CPUs of different classes round float32 (and float64) work differently,
  and a chaotic episode ends elsewhere: CPU results are bit-identical only on one class."""
  try:
    info = Path('/proc/cpuinfo').read_text()
  except OSError:
    return platform.processor() or platform.machine()
  fields = dict(
    (k.strip(), v.strip()) for k, _, v in (line.partition(':') for line in info.splitlines())
  )
  flags = set(fields.get('flags', '').split())
  isa = next((name for flag, name in _ISAS if flag in flags), 'other')
  return f'{fields.get("vendor_id", platform.machine())} {isa}'


def environment() -> dict:
  """Where this piece runs: device, software versions, code revision, host and its CPU."""
  import importlib.metadata as md

  import jax

  dev = jax.devices()[0]

  def version(name):
    try:
      return md.version(name)
    except md.PackageNotFoundError:
      return None

  rev = os.environ.get('MJXEVO_REVISION')
  if not rev:
    try:
      rev = subprocess.run(
        ['git', 'rev-parse', '--short=12', 'HEAD'],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
        timeout=5,
      ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
      rev = ''
  return {
    'device': getattr(dev, 'device_kind', str(dev)),
    'backend': jax.default_backend(),
    'jax': jax.__version__,
    'mujoco': version('mujoco'),
    'mujoco_mjx': version('mujoco-mjx'),
    'revision': rev or 'unknown',
    'host': socket.gethostname(),
    'cpu': host_cpu(),
  }


def now() -> str:
  return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


class Pieces:
  """pieces.jsonl, this piece's line rewritten as it advances (a killed piece keeps what it
  had done by its last job, marked 'running')."""

  def __init__(self, root: Path, record: dict):
    self.path = Path(root) / 'pieces.jsonl'
    self.before = self.path.read_text().splitlines() if self.path.is_file() else []
    self.record = record
    self.write()

  def write(self):
    lines = self.before + [json.dumps(self.record)]
    runio.atomic_write_bytes(self.path, ('\n'.join(lines) + '\n').encode())


def _jobs_on(root: Path, experiment: str, device: str) -> list[tuple[float, float, int]]:
  """(compile s, seconds, generations) of each of the experiment's jobs on this kind of
  device, from pieces.jsonl: its robust evaluations are in its seconds, and a job of none
  but robust evaluations (after a killed piece) advanced 0 generations."""
  path = Path(root) / 'pieces.jsonl'
  out = []
  for line in path.read_text().splitlines() if path.is_file() else []:
    try:
      rec = json.loads(line)
    except json.JSONDecodeError:
      continue
    if rec.get('device') != device:
      continue
    for j in rec.get('jobs', []):
      if j.get('experiment') == experiment:
        out.append(
          (j.get('compile_s', 0.0), j.get('seconds', 0.0), j.get('to', 0) - j.get('from', 0))
        )
  return out


def least_cost(root: Path, experiment: str, device: str) -> float:
  """Seconds the experiment's last job on this kind of device took for its compile and one
  generation (0 when none ran yet): a piece starts no job that cannot fit that."""
  ran = [j for j in _jobs_on(root, experiment, device) if j[2] > 0]
  if not ran:
    return 0.0
  compile_s, seconds, n = ran[-1]
  return compile_s + (seconds - compile_s) / n


def seconds_left(s: StudyConfig, root: Path, device: str, reached: dict) -> float | None:
  """Seconds of generations the study still needs on this kind of device: each unfinished
  job's generations left (``s.generations`` less ``reached[experiment]``, reached_generation's)
  at its seconds per generation there over all its pieces (their robust evaluations in, as
  often as those pieces met them; compiles out); None while an unfinished job has advanced
  no generation there."""
  total = 0.0
  for e in s.experiments:
    todo = s.generations - reached[e]
    if todo <= 0:
      continue
    jobs = _jobs_on(root, e, device)
    generations = sum(n for *_, n in jobs)
    if generations <= 0:
      return None
    total += todo * sum(sec - c for c, sec, _ in jobs) / generations
  return total
