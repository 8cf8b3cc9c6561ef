"""The paper's claims (§4, §5) tested on a study: the rules, and each claim's numbers and
verdict at one generation.

Every claim is judged on the ROBUST fitness of each champion, the median over its S perturbed
starts (study_stats.robust_medians), never on its saved score (one lucky float32 lane, shown
beside it). Verdicts are computed here, by the rules in RULES: 'reproduced' (the paper's
direction, p < ALPHA), 'reversed' (the opposite, p < ALPHA), 'not reproduced' (otherwise) and
'not measured' (a generation the study has not reached, or an experiment it lacks). Each
function below that returns a Cell applies one rule to one claim at one generation;
study_verdicts lists the paper's claims and judges each over the milestones.

Gait claims read the gaits of start 0's recordings (study_data.study_gaits); a generation
whose robust file keeps no recording is 'not measured' for them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjxevo.analysis import plots
from mjxevo.analysis.study_data import study_gaits
from mjxevo.analysis.study_gaits import AFTER_S, CENSUS_FROM, SWITCH_WINDOW_S, recorded, wall_rule
from mjxevo.analysis.study_stats import (
  bootstrap_p,
  fisher,
  median,
  mwu,
  ratio,
  robust_medians,
  signed_rank,
)

ALPHA = 0.05
NEAR = 0.25  # '≈' and 'slightly above': medians within 25 % (claims 5, 6b)
RATIO_4X = (3.0, 5.0)  # 'nearly four times' (claim 6a)
STALL_SHARE = 0.9  # claim 7: share of the hand's starts that stop before the second wall
TYPICAL = 0.5  # 'typically': at least half of the champions
OFTEN = 1 / 3  # 'often': at least a third of the champions seen at the first wall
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
  'a wave; each with its front-rear mirror image, as the walk-reverse) or a switch between '
  'named gaits; crippled = irregular or a locked leg; '
  'shares compared by a two-sided Fisher exact test over all experiments measured',
  'typically': f"at least {TYPICAL:.0%} of the modular champions in the paper's gait",
  'often': f'at least {OFTEN:.0%} of the modular champions seen at the first wall (see wall) '
  'with a window on each side of it switch from one named gait to another there',
  'wall': 'the robot reaches the first wall at the first sample where |xy|∞ >= bump_first - '
  '(body_length/2 + leg_length); gait before = the last window ending before it, '
  f'after = the first named window starting after it, within {AFTER_S:g} s '
  f'(windows of {SWITCH_WINDOW_S:g} s, 1 s apart)',
}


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
  p, direction = signed_rank(x, median(y)) if b == 'hand' else mwu(x, y)
  return p, direction, median(x), median(y)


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


def approx(study, experiment, generation, a='nonmodular') -> Cell:
  """'a at the same level as the hand' (RULES['approx']): p is the larger of the two
  one-sided signed-rank tests' (a TOST), so equality must be shown, not failed to refute."""
  got = _need(study, experiment, generation, a, 'hand')
  if isinstance(got, Cell):
    return got
  x, h = got
  ma, mh = median(x), median(h)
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


def four_times(study, experiment, generation) -> Cell:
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


def slightly_above(study, experiment, generation) -> Cell:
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


def widens(study, generation, experiment, against='nonmodular') -> Cell:
  """'The gap (modular/against, a ratio of medians) is wider on ``experiment`` than on flat
  ground' (RULES['widens'])."""
  groups = {}
  for e in ('flat', experiment):
    got = _need(study, e, generation, 'modular', against)
    if isinstance(got, Cell):
      return got
    groups[e] = got
  r = {e: ratio(median(m), median(n)) for e, (m, n) in groups.items()}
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


def stall(study, experiment='bumps') -> Cell:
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
      'final_distance_median': median(final),
    },
    f'{share:.0%} of {final.size} starts end between the first wall ({reach:.2f} m) '
    f'and {limit:g} m, {passed:.0%} beyond (median final distance '
    f'{fmt(median(final))} m)',
  )


def _gait_pool(study, generation):
  """The gaits of the generation's champions over the experiments whose robust file has a
  recording ('used'), the experiments whose file has none ('bare') and those that have not
  reached the generation ('missing')."""
  rows, used, bare, missing = [], [], [], []
  for e in study.spec['experiments']:
    rob = study.robust.get(e, {}).get(generation)
    if rob is not None and recorded(rob):
      rows += study_gaits(study, e, generation)
      used.append(e)
    elif rob is not None:
      bare.append(e)
    else:
      missing.append(e)
  return rows, used, bare, missing


def gait_share(study, generation, attr, a, b, at_least=0.0) -> Cell:
  """Share of controller a's champions with `attr` above b's (Fisher exact, pooled over the
  experiments measured). Where some experiments have not reached the generation, the cell
  is judged on the others and names them in ``values['missing']``: a claim with such a cell
  is not complete (study_verdicts.evaluate_claims)."""
  rows, used, bare, missing = _gait_pool(study, generation)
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
  p = fisher(k[a], n[a], k[b], n[b])
  verdict = 'not reproduced'
  if p < ALPHA and sa > sb and sa >= at_least:
    verdict = 'reproduced'
  elif p < ALPHA and sa < sb:
    verdict = 'reversed'
  return Cell(
    verdict,
    p,
    {a: sa, b: sb, 'experiments': used, **({'missing': missing} if missing else {})},
    f'{NAME[a]} {k[a]}/{n[a]} vs {NAME[b]} {k[b]}/{n[b]} ({", ".join(used)}), p={pfmt(p)}'
    + (f'; not yet reached by {", ".join(missing)}' if missing else ''),
  )


def typical(study, experiment, generation, labels) -> Cell:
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


def switch_claim(study, generation, experiment='bumps') -> Cell:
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
