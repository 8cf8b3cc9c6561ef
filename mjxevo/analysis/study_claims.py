"""A study folder read, and the paper's claims (§4, §5) tested on it: numbers and verdicts.

Reads the folder that `mjxevo study` writes (mjxevo/study.py: study.json, pieces.jsonl,
jobs/<experiment>/{modular,nonmodular}/, robust/<experiment>/gNNNN.npz, hand/<experiment>.npz);
simulates nothing. mjxevo.analysis.study_report draws and writes the report from it.

Every claim is judged on the ROBUST fitness of each champion, the median over its S perturbed
starts (robust/), never on its saved score (one lucky float32 lane, shown beside it).
Verdicts are computed here, by the rules in RULES: 'reproduced' (the paper's direction,
p < ALPHA), 'reversed' (the opposite, p < ALPHA), 'not reproduced' (otherwise) and
'not measured' (a generation the study has not reached, or an experiment it lacks).

Gaits are read from start 0's recording, which a robust file keeps at the study's milestones
and its last generation only (study.StudyConfig.recorded); a file without one counts for the
fitness (Figure 6, the robust table, the claims on fitness) and for no gait.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from mjxevo import runio
from mjxevo.analysis import plots
from mjxevo.analysis.study_gaits import (
  AFTER_S,
  CENSUS_FROM,
  RECORDING,
  SWITCH_WINDOW_S,
  ChampionGait,
  gaits_of_file,
  recorded,
  switching,
  wall_rule,
)

FORMATS = (1,)
ALPHA = 0.05
NEAR = 0.25  # '≈' and 'slightly above': medians within 25 % (claims 5, 6b)
RATIO_4X = (3.0, 5.0)  # 'nearly four times' (claim 6a)
STALL_SHARE = 0.9  # claim 7: share of the hand's starts that stop before the second wall
TYPICAL = 0.5  # 'typically': at least half of the champions
OFTEN = 1 / 3  # 'often': at least a third of the champions seen at the first wall
BOOTSTRAP = 2000  # resamples of the seeds for claims 4b-4d (fixed PRNG seed 0)
PAPER_LETTERS = dict(zip(plots.FIGURE6_PANELS, 'abcd'))  # Figure 6 (a)-(d)
VERDICTS = ('reproduced', 'reversed', 'not reproduced', 'not measured')
NAME = plots.CONTROLLER_NAMES
RULES = {
  'robust': 'per champion: median fitness over its S starts (start 0 unperturbed, the rest '
  'with joint velocities perturbed by eps·N(0,1)); per controller: median over seeds',
  'greater': "two-sided Mann-Whitney U of the two controllers' seeds (exact without ties); "
  'against the hand-designed controller, one deterministic controller whose S starts are '
  "not S samples of a population, a two-sided Wilcoxon signed-rank test of the seeds' "
  f"figures against the hand's median: reproduced if p < {ALPHA} in the paper's direction, "
  f'reversed if p < {ALPHA} the other way, else not reproduced',
  'through all generations': 'reproduced at every measured milestone; reversed if reversed at '
  'any; other claims are judged at the latest measured milestone',
  'widens': 'the gap is a ratio of medians (modular/non-modular, or modular/hand where the '
  "paper's gap is the hand's); it widens if it is larger than on flat ground by a two-sided "
  f'bootstrap over the seeds (p < {ALPHA}); reversed if significantly smaller',
  'approx': f"equivalence: the seeds' figures within ±{NEAR:.0%} of the hand's median by two "
  f'one-sided Wilcoxon signed-rank tests (TOST, both p < {ALPHA}; a failure to differ is '
  'not shown equality)',
  'four times': f'modular > non-modular (MWU, p < {ALPHA}) and the ratio of medians in '
  f'[{RATIO_4X[0]:g}, {RATIO_4X[1]:g}]; reversed if modular is significantly below',
  'slightly above': f'modular > hand by the signed-rank test (p < {ALPHA}) with its median at '
  f"most {NEAR:.0%} above the hand's; not reproduced if far above; reversed if "
  'significantly below',
  'stall': f">= {STALL_SHARE:.0%} of the hand's starts end (final |xy|∞) at the first or "
  'second bump: past the reach of the first wall (see wall) and not past the second '
  '(second wall + the same reach); reversed if more than half end beyond it',
  'named': f'gait.analyze on start 0 from {CENSUS_FROM:.0%} of its episode on (its steady '
  'state; study_gaits.steady_gait) names the gait (pronk, pace, bound, trot, walk, tripod, '
  'a wave) or a switch between named gaits; crippled = irregular or a locked leg; '
  'shares compared by a two-sided Fisher exact test over all experiments measured',
  'typically': f"at least {TYPICAL:.0%} of the modular champions in the paper's gait",
  'often': f'at least {OFTEN:.0%} of the modular champions seen at the first wall (see wall) '
  'with a window on each side of it switch from one named gait to another there',
  'wall': 'the robot reaches the first wall at the first sample where |xy|∞ >= bump_first - '
  '(body_length/2 + leg_length); gait before = the last window ending before it, '
  f'after = the first named window starting after it, within {AFTER_S:g} s '
  f'(windows of {SWITCH_WINDOW_S:g} s, 1 s apart)',
}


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


# ---------------------------------------------------------------------------- statistics


class Champions(NamedTuple):
  """One controller's champions in one robust file: per-seed robust figures."""

  seeds: np.ndarray
  saved: np.ndarray
  median: np.ndarray  # over the S starts
  iqr: np.ndarray
  diverged: np.ndarray  # share of starts


def champions(rob: dict, controller: str) -> Champions:
  m = np.asarray(rob['controllers']).astype(str) == controller
  fit = np.asarray(rob['fitness'], float)[m]
  q25, med, q75 = np.percentile(fit, [25, 50, 75], axis=1) if fit.size else np.zeros((3, 0))
  return Champions(
    np.asarray(rob['seeds'])[m],
    np.asarray(rob['saved'], float)[m],
    med,
    q75 - q25,
    np.mean(np.asarray(rob['diverged'])[m], axis=1),
  )


def robust_medians(study: Study, experiment: str, generation: int, controller: str):
  """Per-seed robust medians, the hand's S start fitnesses for 'hand', or None if unmeasured."""
  if controller == 'hand':
    h = study.hand.get(experiment)
    return None if h is None else np.asarray(h['fitness'], float)
  rob = study.robust.get(experiment, {}).get(generation)
  if rob is None:
    return None
  med = champions(rob, controller).median
  return med if med.size else None


def mwu(a, b) -> tuple[float, int]:
  """Two-sided Mann-Whitney U: (p, direction) with direction +1 if a tends larger, -1 if b.
  Exact where no value is tied (scipy's 'auto' is exact only up to 8 a side), else the
  normal approximation with the tie correction."""
  from scipy.stats import mannwhitneyu

  a, b = np.asarray(a, float), np.asarray(b, float)
  both = np.concatenate([a, b])
  exact = np.unique(both).size == both.size
  res = mannwhitneyu(a, b, alternative='two-sided', method='exact' if exact else 'asymptotic')
  u = float(res.statistic)
  half = 0.5 * a.size * b.size
  return float(res.pvalue), (u > half) - (u < half)


def signed_rank(x, m: float, alternative: str = 'two-sided') -> tuple[float, int]:
  """Wilcoxon signed-rank test of the seeds' figures ``x`` against one value ``m`` (the
  hand-designed controller's median): (p, direction), direction +1 if x tends above m.
  Exact where no difference is zero or tied, else the normal approximation; a zero
  difference is dropped (as Wilcoxon's test does); p = 1 if none is left."""
  from scipy.stats import rankdata, wilcoxon

  d = np.asarray(x, float) - m
  d = d[d != 0]
  if not d.size:
    return 1.0, 0
  exact = np.unique(np.abs(d)).size == d.size
  res = wilcoxon(d, alternative=alternative, method='exact' if exact else 'approx')
  up = float(np.sum(rankdata(np.abs(d))[d > 0]))  # the sum of the positive ranks
  half = 0.25 * d.size * (d.size + 1)
  return float(res.pvalue), (up > half) - (up < half)


def _median(x) -> float:
  return float(np.median(x)) if len(x) else math.nan


def ratio(a: float, b: float) -> float:
  """a/b of two medians (inf where b is 0 and a is not)."""
  if b == 0:
    return math.inf if a > 0 else math.nan
  return a / b


def bootstrap_p(num_a, den_a, num_b, den_b, n=BOOTSTRAP) -> float:
  """Two-sided bootstrap p-value of median(num_a)/median(den_a) = median(num_b)/median(den_b):
  each group's seeds resampled with replacement `n` times (PRNG seed 0: repeatable)."""
  rng = np.random.default_rng(0)

  def ratios(num, den):
    num, den = np.asarray(num, float), np.asarray(den, float)
    mn = np.median(num[rng.integers(0, num.size, (n, num.size))], axis=1)
    md = np.median(den[rng.integers(0, den.size, (n, den.size))], axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
      return mn / md

  d = ratios(num_a, den_a) - ratios(num_b, den_b)
  d = d[~np.isnan(d)]  # an infinite ratio (a zero median below it) still counts on its side
  if not d.size:
    return math.nan
  tail = min(np.sum(d <= 0), np.sum(d >= 0))
  return float(min(1.0, 2 * (tail + 1) / (d.size + 1)))  # +1: never 0 from n resamples


def _fisher(k1, n1, k2, n2) -> float:
  from scipy.stats import fisher_exact

  return float(fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue)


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


# --------------------------------------------------------------------------------- claims


class Cell(NamedTuple):
  """A claim at one generation: its verdict, the numbers behind it and their text."""

  verdict: str
  p: float | None
  values: dict
  text: str


def _unmeasured(why: str) -> Cell:
  return Cell('not measured', None, {}, why)


UNRECORDED = (
  "no recording kept (robust files keep start 0's at the milestones and the last generation)"
)


def _unrecorded(study, experiment, generation) -> Cell | None:
  """'not measured' where the generation's robust file has no recording to read gaits from
  (a generation made a milestone after it was evaluated), else None."""
  rob = study.robust.get(experiment, {}).get(generation)
  if rob is None or recorded(rob):
    return None
  return _unmeasured(f'{experiment}, generation {generation}: {UNRECORDED}')


def fmt(x, digits=2) -> str:
  if x is None or (isinstance(x, float) and not math.isfinite(x)):
    return '∞' if x == math.inf else '–'
  return f'{x:.{digits}f}'


def pfmt(p) -> str:
  return '–' if p is None or not math.isfinite(p) else (f'{p:.2g}' if p >= 1e-3 else f'{p:.1e}')


def _need(study, experiment, generation, *controllers):
  """The groups' robust numbers, or a 'not measured' Cell naming why."""
  out = []
  for c in controllers:
    x = robust_medians(study, experiment, generation, c)
    if x is None:
      if experiment not in study.spec['experiments']:
        return _unmeasured(f'{experiment} is not in this study')
      if c == 'hand':
        return _unmeasured(f'no hand/{experiment}.npz')
      got = max((g for g in study.robust.get(experiment, {}) if g <= generation), default=None)
      return _unmeasured(
        f'{experiment}: generation {generation} not reached'
        + (f' (robust at {got})' if got else '')
      )
    out.append(x)
  return out


def _compare(study, experiment, generation, a, b):
  """(p, direction, median of a, median of b) of a against b over their robust medians
  (RULES['greater']: two-sided Mann–Whitney U, or the signed-rank test against the hand's
  median where b is 'hand'), or the unmeasured Cell that says why not."""
  got = _need(study, experiment, generation, a, b)
  if isinstance(got, Cell):
    return got
  x, y = got
  p, direction = signed_rank(x, _median(y)) if b == 'hand' else mwu(x, y)
  return p, direction, _median(x), _median(y)


def greater(study, experiment, generation, a='modular', b='nonmodular') -> Cell:
  """'a > b' on one experiment (RULES['greater'])."""
  got = _compare(study, experiment, generation, a, b)
  if isinstance(got, Cell):
    return got
  p, direction, ma, mb = got
  verdict = 'not reproduced'
  if p < ALPHA:
    verdict = 'reproduced' if direction > 0 else 'reversed'
  return Cell(
    verdict,
    p,
    {a: ma, b: mb},
    f'{NAME.get(a, a)} {fmt(ma)} vs {NAME.get(b, b)} {fmt(mb)} m, p={pfmt(p)}',
  )


def _approx(study, experiment, generation, a='nonmodular') -> Cell:
  """'a at the same level as the hand' (RULES['approx']): p is the larger of the two
  one-sided signed-rank tests' (a TOST), so equality must be shown, not failed to refute."""
  got = _need(study, experiment, generation, a, 'hand')
  if isinstance(got, Cell):
    return got
  x, h = got
  ma, mh = _median(x), _median(h)
  p = max(signed_rank(x, mh * (1 - NEAR), 'greater')[0], signed_rank(x, mh * (1 + NEAR), 'less')[0])
  rel = (ma - mh) / abs(mh) if mh else math.inf
  return Cell(
    'reproduced' if p < ALPHA else 'not reproduced',
    p,
    {a: ma, 'hand': mh, 'relative_difference': rel},
    f'{NAME[a]} {fmt(ma)} vs {NAME["hand"]} {fmt(mh)} m ({rel:+.0%}); '
    f'within ±{NEAR:.0%}: TOST p={pfmt(p)}',
  )


def _verdict(met: bool, p: float, direction: int) -> str:
  """'reproduced' where the claim's rule is ``met``; else 'reversed' where the paper's
  winner is significantly below (p < ALPHA, ``direction`` < 0), else 'not reproduced'."""
  if met:
    return 'reproduced'
  return 'reversed' if p < ALPHA and direction < 0 else 'not reproduced'


def _four_times(study, experiment, generation) -> Cell:
  """§4.5, 'nearly four times' (RULES['four times'])."""
  got = _compare(study, experiment, generation, 'modular', 'nonmodular')
  if isinstance(got, Cell):
    return got
  p, direction, mm, mn = got
  r = ratio(mm, mn)
  return Cell(
    _verdict(p < ALPHA and direction > 0 and RATIO_4X[0] <= r <= RATIO_4X[1], p, direction),
    p,
    {'modular': mm, 'nonmodular': mn, 'ratio': r},
    f'ratio {fmt(r)} (modular {fmt(mm)} / non-modular {fmt(mn)} m), p={pfmt(p)}',
  )


def _slightly_above(study, experiment, generation) -> Cell:
  """§4.5, 'slightly better than the hand-designed controller' (RULES['slightly above'])."""
  got = _compare(study, experiment, generation, 'modular', 'hand')
  if isinstance(got, Cell):
    return got
  p, direction, mm, mh = got
  rel = (mm - mh) / abs(mh) if mh else math.inf
  above = p < ALPHA and direction > 0
  return Cell(
    _verdict(above and 0 < rel <= NEAR, p, direction),
    p,
    {'modular': mm, 'hand': mh, 'relative_difference': rel},
    f'modular {fmt(mm)} vs hand {fmt(mh)} m ({rel:+.0%}'
    + (', far above' if above and rel > NEAR else '')
    + f'), p={pfmt(p)}',
  )


def _widens(study, generation, experiment, against='nonmodular') -> Cell:
  """'The gap (modular/against, a ratio of medians) is wider on ``experiment`` than on flat
  ground' (RULES['widens'])."""
  groups = {}
  for e in ('flat', experiment):
    got = _need(study, e, generation, 'modular', against)
    if isinstance(got, Cell):
      return got
    groups[e] = got
  r = {e: ratio(_median(m), _median(n)) for e, (m, n) in groups.items()}
  p = bootstrap_p(*groups[experiment], *groups['flat'])
  verdict = 'not reproduced'
  if p < ALPHA:
    verdict = 'reproduced' if r[experiment] > r['flat'] else 'reversed'
  return Cell(
    verdict,
    p,
    {'ratio': r, 'against': against},
    f'modular/{NAME[against]}: flat {fmt(r["flat"])}, {experiment} {fmt(r[experiment])}, '
    f'bootstrap p={pfmt(p)}',
  )


def _stall(study, experiment='bumps') -> Cell:
  h, cfg = study.hand.get(experiment), study.configs.get(experiment, {})
  if h is None or wall_rule(cfg) is None:
    return _unmeasured(f'no hand-designed run on {experiment}')
  t = cfg['terrain']
  first, reach = wall_rule(cfg)
  limit = first + float(t.get('bump_spacing', 5.0)) + (first - reach)  # past the second wall
  final = np.max(np.abs(np.asarray(h['final_xy'], float)), axis=1)
  share = float(np.mean((final >= reach) & (final < limit)))
  passed = float(np.mean(final >= limit))
  verdict = (
    'reproduced' if share >= STALL_SHARE else 'reversed' if passed > 0.5 else 'not reproduced'
  )
  return Cell(
    verdict,
    None,
    {
      'share': share,
      'passed_share': passed,
      'limit_m': limit,
      'reach_m': reach,
      'final_distance_median': _median(final),
    },
    f'{share:.0%} of {final.size} starts end between the first wall ({reach:.2f} m) '
    f'and {limit:g} m, {passed:.0%} beyond (median final distance '
    f'{fmt(_median(final))} m)',
  )


def _gait_pool(study, generation):
  """The gaits of the generation's champions over the experiments whose robust file has a
  recording ('used'), and the experiments whose file has none."""
  rows, used, bare = [], [], []
  for e in study.spec['experiments']:
    rob = study.robust.get(e, {}).get(generation)
    if rob is not None and recorded(rob):
      rows += study_gaits(study, e, generation)
      used.append(e)
    elif rob is not None:
      bare.append(e)
  return rows, used, bare


def _gait_share(study, generation, attr, a, b, at_least=0.0) -> Cell:
  """Share of controller a's champions with `attr` above b's (Fisher exact, pooled)."""
  rows, used, bare = _gait_pool(study, generation)
  if not used:
    return _unmeasured(
      f'generation {generation}: {UNRECORDED}' if bare else f'generation {generation} not reached'
    )
  rows = [r for r in rows if r.analysed]
  k = {c: sum(getattr(r, attr) for r in rows if r.controller == c) for c in (a, b)}
  n = {c: sum(r.controller == c for r in rows) for c in (a, b)}
  if not n[a] or not n[b]:
    return _unmeasured("no champion's gait could be analysed")
  sa, sb = k[a] / n[a], k[b] / n[b]
  p = _fisher(k[a], n[a], k[b], n[b])
  verdict = 'not reproduced'
  if p < ALPHA and sa > sb and sa >= at_least:
    verdict = 'reproduced'
  elif p < ALPHA and sa < sb:
    verdict = 'reversed'
  return Cell(
    verdict,
    p,
    {a: sa, b: sb, 'experiments': used},
    f'{NAME[a]} {k[a]}/{n[a]} vs {NAME[b]} {k[b]}/{n[b]} ({", ".join(used)}), p={pfmt(p)}',
  )


def _typical(study, experiment, generation, labels) -> Cell:
  if generation not in study.robust.get(experiment, {}):
    return _need(study, experiment, generation, 'modular')
  if bare := _unrecorded(study, experiment, generation):
    return bare
  rows = [
    r
    for r in study_gaits(study, experiment, generation)
    if r.controller == 'modular' and r.analysed
  ]
  k = sum(r.label in labels or (r.named and r.label.split('→')[-1] in labels) for r in rows)
  share = k / len(rows) if rows else math.nan
  verdict = 'reproduced' if rows and share >= TYPICAL else 'not reproduced'
  return Cell(
    verdict,
    None,
    {'share': share},
    f'{k}/{len(rows)} modular champions: {", ".join(sorted(set(labels)))}',
  )


def _switch_claim(study, generation, experiment='bumps') -> Cell:
  sw = study.switch.get((experiment, generation))
  if sw is None:
    got = _need(study, experiment, generation, 'modular')
    if isinstance(got, Cell):
      return got
    return _unrecorded(study, experiment, generation) or _unmeasured(
      f'{experiment} is not on bumps'
    )
  k = sw['switches'].get('modular', 0)
  n = seen_at_wall(sw, 'modular')
  if not n:
    return _unmeasured(
      'no modular champion reaches the first wall with a gait window on each side of it'
    )
  verdict = 'reproduced' if k / n >= OFTEN else 'not reproduced'
  return Cell(
    verdict,
    None,
    {'modular': k, 'n': n},
    f'{k} of {n} modular champions seen at the first wall switch between named gaits',
  )


OBSERVED = ('switch', 'same gait', 'loses its gait', 'finds a gait')  # study_gaits.switch_at_wall


def seen_at_wall(sw: dict, controller: str) -> int:
  """How many of a switching() result's champions of ``controller`` reach the first wall
  with a gait window on each side of it (claim 12's denominator)."""
  return sum(r['controller'] == controller and r['status'] in OBSERVED for r in sw['rows'])


WAVES = ('wave', 'wave-antiphase', 'wave-reverse', 'wave-antiphase-reverse')


class Claim(NamedTuple):
  id: str
  section: str
  experiments: tuple[str, ...]
  statement: str  # the paper's words
  rule: str  # a key of RULES
  cell: Callable  # (study, generation) -> Cell
  judge: str = 'last'  # 'all': through all generations; 'last': at the latest measured; 'once'


CLAIMS = (
  Claim(
    '1',
    '§4.2',
    ('flat',),
    'The modular networks performed significantly better than '
    'the non-modular networks through all generations (Fig. 6a).',
    'greater',
    lambda s, g: greater(s, 'flat', g),
    'all',
  ),
  Claim(
    '2',
    '§4.2',
    ('flat',),
    'The modular controllers have higher fitness than the hand-designed controller (Fig. 6a).',
    'greater',
    lambda s, g: greater(s, 'flat', g, 'modular', 'hand'),
  ),
  Claim(
    '3a',
    '§4.3',
    ('bumps',),
    'The modular controllers have a clear advantage over non-modular ... controllers (Fig. 6b).',
    'greater',
    lambda s, g: greater(s, 'bumps', g),
  ),
  Claim(
    '3b',
    '§4.3',
    ('bumps',),
    '... and hand-designed controllers (Fig. 6b).',
    'greater',
    lambda s, g: greater(s, 'bumps', g, 'modular', 'hand'),
  ),
  Claim(
    '4b',
    '§4.3, §5',
    ('flat', 'bumps'),
    'The performance gap between modular controllers and hand-designed controllers increases '
    'significantly when obstacles are added (Fig. 6b; §5: particularly on an obstacle terrain).',
    'widens',
    lambda s, g: _widens(s, g, 'bumps', 'hand'),
  ),
  Claim(
    '4c',
    '§4.4, §5',
    ('flat', 'hexapod'),
    'The modular controllers outperform the non-modular ones with a wider performance gap '
    'than in the quadruped case (Fig. 6c; §5: the gap widens with the number of legs).',
    'widens',
    lambda s, g: _widens(s, g, 'hexapod'),
  ),
  Claim(
    '4d',
    '§4.5, §5',
    ('flat', 'universal'),
    'The performance gap between modular and non-modular evolution has widened '
    "significantly (Fig. 6d; §5: with the legs' angular degrees of freedom).",
    'widens',
    lambda s, g: _widens(s, g, 'universal'),
  ),
  Claim(
    '5',
    '§4.4',
    ('hexapod',),
    'The non-modular controllers perform at the same level as the hand-designed controllers.',
    'approx',
    lambda s, g: _approx(s, 'hexapod', g),
  ),
  Claim(
    '6',
    '§4.5, §5',
    ('universal',),
    'Modular evolution performs better than non-modular evolution with two-axis hips (Fig. 6d; '
    '§5: better fitness in all the experiments).',
    'greater',
    lambda s, g: greater(s, 'universal', g),
  ),
  Claim(
    '6a',
    '§4.5',
    ('universal',),
    'Modular evolution now performs nearly four times better than non-modular evolution.',
    'four times',
    lambda s, g: _four_times(s, 'universal', g),
  ),
  Claim(
    '6b',
    '§4.5',
    ('universal',),
    '... and slightly better than the hand-designed controller.',
    'slightly above',
    lambda s, g: _slightly_above(s, 'universal', g),
  ),
  Claim(
    '7',
    '§4.3',
    ('bumps',),
    'The hand-designed controller is unable to get past the first or second bump.',
    'stall',
    lambda s, g: _stall(s),
    'once',
  ),
  Claim(
    '8a',
    '§4.2, §5',
    (),
    'Modular networks produce regular and symmetric gaits '
    '(pronk, pace, bound, trot) ... similar to those found in nature.',
    'named',
    lambda s, g: _gait_share(s, g, 'named', 'modular', 'nonmodular'),
  ),
  Claim(
    '8b',
    '§4.2, §4.5',
    (),
    'Non-modular networks typically produce asymmetric gaits '
    'in which one or two legs have limited mobility (crippled).',
    'named',
    lambda s, g: _gait_share(s, g, 'crippled', 'nonmodular', 'modular', TYPICAL),
  ),
  Claim(
    '9a',
    '§4.4',
    ('hexapod',),
    'The modular controllers now outperform the non-modular ... controllers (Fig. 6c).',
    'greater',
    lambda s, g: greater(s, 'hexapod', g),
  ),
  Claim(
    '9b',
    '§4.4',
    ('hexapod',),
    '... and hand-designed controllers (Fig. 6c).',
    'greater',
    lambda s, g: greater(s, 'hexapod', g, 'modular', 'hand'),
  ),
  Claim(
    '10',
    '§4.4',
    ('hexapod',),
    'The modular controllers typically produce a '
    'longitudinal wave with same-row legs in phase or half a period out of phase.',
    'typically',
    lambda s, g: _typical(s, 'hexapod', g, WAVES),
  ),
  Claim(
    '11',
    '§4.5',
    ('universal',),
    'The modular controllers typically produce regular trot gaits.',
    'typically',
    lambda s, g: _typical(s, 'universal', g, ('trot',)),
  ),
  Claim(
    '12',
    '§4.3, Fig. 8',
    ('bumps',),
    'Evolution often discovers controllers that change '
    'to a more favorable gait when bumps are encountered (bound to trot).',
    'often',
    lambda s, g: _switch_claim(s, g),
  ),
)


def overall(claim: Claim, cells: dict) -> tuple[str, list]:
  """The claim's verdict from its cells, and the generations it was judged at."""
  measured = {g: c for g, c in cells.items() if c.verdict != 'not measured'}
  if not measured:
    return 'not measured', []
  if claim.judge == 'all':
    vs = [c.verdict for c in measured.values()]
    v = (
      'reversed'
      if 'reversed' in vs
      else 'reproduced'
      if set(vs) == {'reproduced'}
      else 'not reproduced'
    )
    return v, sorted(measured)
  last = max(measured)
  return measured[last].verdict, [last]


def evaluate_claims(study: Study) -> list[dict]:
  """Every claim at every milestone, and its verdict (RULES)."""
  out = []
  milestones = [int(g) for g in study.spec['milestones']]
  for claim in CLAIMS:
    if claim.judge == 'once':
      cells = {0: claim.cell(study, 0)}
    else:
      cells = {g: claim.cell(study, g) for g in milestones}
    verdict, at = overall(claim, cells)
    out.append(
      {
        'id': claim.id,
        'section': claim.section,
        'experiments': claim.experiments,
        'statement': claim.statement,
        'rule_name': claim.rule,
        'rule': RULES[claim.rule],
        'verdict': verdict,
        'judged_at': at,
        'complete': bool(at) and all(c.verdict != 'not measured' for c in cells.values()),
        'cells': {
          ('hand' if claim.judge == 'once' else str(g)): c._asdict() for g, c in cells.items()
        },
      }
    )
  return out
