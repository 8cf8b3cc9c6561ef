"""The numbers the study's claims are judged on: each champion's robust figures in a robust
file, and the tests that compare the seeds' figures.

Pure functions of arrays (and of a Study read by study_data.load_study); nothing is
simulated. The tests are two-sided unless told: Mann-Whitney U between two controllers'
seeds, Wilcoxon signed-rank of the seeds against one value (the hand-designed controller's
median), a bootstrap over the seeds of a ratio of medians (repeatable: PRNG seed 0), and
Fisher's exact test of two shares. study_claims picks the test each rule names.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjxevo.analysis.study_data import Study

BOOTSTRAP = 2000  # resamples of the seeds for claims 4b-4d (fixed PRNG seed 0)


class Champions(NamedTuple):
  """One controller's champions in one robust file: per-seed robust figures."""

  seeds: np.ndarray
  saved: np.ndarray
  median: np.ndarray  # over the S starts
  iqr: np.ndarray
  diverged: np.ndarray  # share of starts


def champions(rob: dict, controller: str) -> Champions:
  """The champions of ``controller`` in robust file ``rob`` (its arrays), one row a seed in
  the file's order; empty arrays where it has none."""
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


def median(x) -> float:
  """The median of ``x``, NaN if it is empty."""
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


def fisher(k1, n1, k2, n2) -> float:
  """Two-sided Fisher exact p of the shares k1/n1 and k2/n2."""
  from scipy.stats import fisher_exact

  return float(fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue)
