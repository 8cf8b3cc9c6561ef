"""A study folder read: what `mjxevo study` wrote, as arrays and dicts; nothing is simulated.

Reads the folder that `mjxevo study` writes (mjxevo/study.py: study.json, pieces.jsonl,
jobs/<experiment>/{modular,nonmodular}/, robust/<experiment>/gNNNN.npz, hand/<experiment>.npz)
into a Study, once; study_stats draws the robust figures from it, study_claims judges them.
A folder that is not a study, or a corrupt or foreign file in it, is a StudyError (one line).

Gaits are read from start 0's recording, which a robust file keeps at the study's milestones
and its last generation only (study.StudyConfig.recorded); a file without one counts for the
fitness (Figure 6, the robust table, the claims on fitness) and for no gait. load_study
analyses the gaits of the milestones' and the last recorded files once (Study.gaits,
Study.switch); study_gaits and last_switching read them back.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjxevo import runio
from mjxevo.analysis import plots
from mjxevo.analysis.study_gaits import RECORDING, ChampionGait, gaits_of_file, recorded, switching

FORMATS = (1,)
PAPER_LETTERS = dict(zip(plots.FIGURE6_PANELS, 'abcd'))  # Figure 6 (a)-(d)


class StudyError(runio.RunError):
  """A study folder that cannot be read; its message is one line for the user."""


class Study(NamedTuple):
  """What a study folder holds, read once: nothing is simulated."""

  root: Path
  spec: dict  # study.json
  pieces: list  # pieces.jsonl rows
  champion: dict  # (experiment, controller) -> (seeds, generations) NaN-padded 'champion'
  reached: dict  # (experiment, controller) -> generations completed by every seed
  configs: dict  # experiment -> the modular half's config.json 'config' (or {})
  robust: dict  # experiment -> {generation: dict of arrays}
  hand: dict  # experiment -> dict of arrays
  gaits: dict = {}  # (experiment, generation) -> [ChampionGait] (filled by load_study)
  switch: dict = {}  # (experiment, generation) -> switching() on bumps (filled by load_study)


def paper_order(experiments) -> list[str]:
  """The paper's panel order (a flat, b bumps, c hexapod, d universal), others after."""
  known = [e for e in PAPER_LETTERS if e in experiments]
  return known + [e for e in experiments if e not in PAPER_LETTERS]


# ------------------------------------------------------------------------------- reading


def _npz(path: Path, keys: tuple[str, ...]) -> dict:
  try:
    with np.load(path, allow_pickle=False) as z:
      out = {k: z[k] for k in z.files}
  except Exception as e:  # zipfile/format errors of a truncated or foreign file
    raise StudyError(f'{path}: corrupt or truncated ({type(e).__name__})') from None
  missing = [k for k in keys if k not in out]
  if missing:
    raise StudyError(f'{path}: missing {", ".join(missing)} (not written by `mjxevo study`?)')
  return out


HAND_KEYS = (
  'fitness',
  'diverged',
  'final_xy',
  'time',
  'angles',
  'xy',
  'dt_record',
  'leg_names',
  'joint_names',
)
# a robust file's recording (RECORDING) is optional: the milestones' and the last one's
ROBUST_KEYS = (
  'generation',
  'controllers',
  'seeds',
  'saved',
  *(k for k in HAND_KEYS if k not in RECORDING),
)


def _champion_table(run_dir: Path) -> tuple[np.ndarray, int]:
  """((seeds, generations) 'champion' fitness, NaN where none; generations every seed has)."""
  rows = runio.read_metrics(run_dir)
  if not rows:
    return np.zeros((0, 0)), 0
  seeds = sorted({int(r['seed']) for r in rows})
  out = np.full((len(seeds), max(int(r['generation']) for r in rows) + 1), np.nan)
  have = np.zeros(out.shape, bool)
  for r in rows:
    i, g, c = seeds.index(int(r['seed'])), int(r['generation']), r.get('champion')
    out[i, g], have[i, g] = (np.nan if c is None else float(c)), True
  return out, int(np.min(np.sum(np.cumprod(have, axis=1), axis=1)))


def load_study(root: Path) -> Study:
  """Reads a study folder; StudyError (one line) if it is not one or is corrupt."""
  root = Path(root)
  if not root.is_dir():
    raise StudyError(f'{root}: no such study folder')
  if not (root / 'study.json').is_file():
    raise StudyError(f'{root}: not a study folder (no study.json; `mjxevo study` makes one)')
  spec = runio.read_json(root / 'study.json')
  if not isinstance(spec, dict) or spec.get('format') not in FORMATS:
    fmt = spec.get('format') if isinstance(spec, dict) else None
    raise StudyError(
      f'{root / "study.json"}: format {fmt!r}; this mjxevo reads {", ".join(map(str, FORMATS))}'
    )
  for key in ('experiments', 'controllers', 'seeds', 'generations', 'milestones'):
    if key not in spec:
      raise StudyError(f'{root / "study.json"}: missing key {key!r}')
  pieces = []
  if (root / 'pieces.jsonl').is_file():
    for i, line in enumerate((root / 'pieces.jsonl').read_text().splitlines()):
      if line.strip():
        try:
          pieces.append(json.loads(line))
        except json.JSONDecodeError:
          raise StudyError(f'{root / "pieces.jsonl"}: line {i + 1} is corrupt') from None
  champion, done, configs, robust, hand = {}, {}, {}, {}, {}
  for e in spec['experiments']:
    for c in spec['controllers']:
      champion[e, c], done[e, c] = _champion_table(root / 'jobs' / e / c)
    cfg_path = root / 'jobs' / e / spec['controllers'][0] / 'config.json'
    if not cfg_path.is_file():  # no job yet: the hand-designed controller's, same robot
      cfg_path = root / 'hand' / f'{e}.config.json'
    doc = runio.read_json(cfg_path) if cfg_path.is_file() else {}
    configs[e] = doc.get('config', {}) if isinstance(doc, dict) else {}
    robust[e] = {}
    for p in sorted((root / 'robust' / e).glob('g*.npz')):
      z = _npz(p, ROBUST_KEYS)
      if 0 < sum(k in z for k in RECORDING) < len(RECORDING):
        missing = ', '.join(k for k in RECORDING if k not in z)
        raise StudyError(
          f'{p}: missing {missing} of its recording (not written by `mjxevo study`?)'
        )
      robust[e][int(z['generation'])] = z
    if (root / 'hand' / f'{e}.npz').is_file():
      hand[e] = _npz(root / 'hand' / f'{e}.npz', HAND_KEYS)
  study = Study(root, spec, pieces, champion, done, configs, robust, hand)
  # The gaits, once: of the milestones' champions (claims) and the last recorded ones
  # (census); the files between them keep no recording.
  milestones = {int(g) for g in spec['milestones']}
  last = {e: _last_recorded(robust[e]) for e in robust}
  keys = [
    (e, g)
    for e in robust
    for g in robust[e]
    if recorded(robust[e][g]) and (g in milestones or g == last[e])
  ]
  gaits = {(e, g): gaits_of_file(robust[e][g]) for e, g in keys}
  switch = {
    (e, g): sw for e, g in keys if (sw := switching(robust[e][g], configs[e], spec['controllers']))
  }
  return study._replace(
    gaits=gaits, switch={k: {'experiment': k[0], **v} for k, v in switch.items()}
  )


def _last_recorded(files: dict) -> int | None:
  return max((g for g, rob in files.items() if recorded(rob)), default=None)


def last_recorded(study: Study, experiment: str) -> int | None:
  """The experiment's latest robust generation that keeps start 0's recording (the gait
  census's and the switch section's), or None."""
  return _last_recorded(study.robust.get(experiment, {}))


def reached(study: Study, experiment: str, controller: str) -> int:
  """Generations completed by every seed of a job (0 before the first)."""
  return study.reached[experiment, controller]


# ------------------------------------------------------------------------------------ gaits


def study_gaits(study: Study, experiment: str, generation: int) -> list[ChampionGait]:
  """Gaits of every champion of a robust file (those load_study analysed); none for a file
  without a recording."""
  key = (experiment, generation)
  return (
    study.gaits[key] if key in study.gaits else gaits_of_file(study.robust[experiment][generation])
  )


def last_switching(study: Study, experiment: str) -> dict | None:
  """The gait switch at the first wall at the experiment's last recorded robust generation
  (last_recorded), or None."""
  g = last_recorded(study, experiment)
  return None if g is None else study.switch.get((experiment, g))
