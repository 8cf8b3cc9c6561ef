"""Named gaits as phase patterns: the legs' names, each robot's table of named patterns,
and the distance of measured phases from them (§1 Fig. 1, §2.2 Table 1, §4.4).

A pattern is a phase per leg, a fraction of a period in [0, 1) (larger is ahead in time:
mjxevo.symmetry's convention). The tables are read from the cell systems' files
(configs/cell_system/, config.stock_cell_system), their only statement, and closed under
the body's front-rear mirror (`_reversed`). mjxevo.analysis.gait measures phases and names
them with `nearest`. Pure numpy.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mjxevo import config

QUADRUPED_LEGS = ('LF', 'RF', 'LR', 'RR')
HEXAPOD_LEGS = ('LF', 'RF', 'LM', 'RM', 'LR', 'RR')
IRREGULAR = 'irregular'


def _leg_patterns(system: str, legs: Sequence[str]) -> dict[str, tuple[float, ...]]:
  """The named patterns of the shipped cell system ``system`` (configs/cell_system/, their
  only statement: §2.2 Table 1 and §1 Fig. 1 for the quadruped, §4.4 for the hexapod), as
  phases of ``legs`` in order (each leg's is the phase of the cell that controls it), with
  their front–rear mirror images (`_reversed`)."""
  cs = config.stock_cell_system(system)
  cell = [cs.legs.index(leg) for leg in legs]
  return _reversed({name: tuple(phases[c] for c in cell) for name, phases in cs.patterns}, legs)


def _reversed(patterns: dict, legs: Sequence[str]) -> dict[str, tuple[float, ...]]:
  """`patterns` closed under the body's front–rear mirror, each missing image named
  '<name>-reverse'. Which end of the body is its front is the direction it walks, which
  the fitness (a Chebyshev distance, §4.1) ignores, so a gait and its mirror image are one
  gait walked the other way: the hexapod's waves come in both directions (§4.4), and the
  quadruped's four-beat walk (LR, RF, RR, LF in turn) gains its image, the same walk in
  the other footfall sequence (RR, RF, LR, LF). Legs are named side then row ('LF', 'RM')."""
  rows = {'F': 'R', 'M': 'M', 'R': 'F'}
  mirror = [legs.index(leg[0] + rows[leg[1]]) for leg in legs]
  out = dict(patterns)
  for name, phases in patterns.items():
    image = tuple(phases[j] - phases[mirror[0]] for j in mirror)  # leg i as its mirror leg
    image = tuple(float(p % 1.0) for p in image)
    if not any(distance(image, p) < 1e-9 for p in out.values()):
      out[f'{name}-reverse'] = image
  return out


def circ(d):
  """Signed circular difference of phases in fractions of a period, in [-0.5, 0.5)."""
  return (np.asarray(d) + 0.5) % 1.0 - 0.5


def distance(a, b) -> float:
  """Max circular difference of two phase patterns (fractions of a period) after the best
  (circular-mean) common shift."""
  d = np.asarray(a, float) - np.asarray(b, float)
  shift = np.angle(np.mean(np.exp(2j * np.pi * d))) / (2 * np.pi)
  return float(np.max(np.abs(circ(d - shift))))


QUADRUPED_PATTERNS = _leg_patterns('quadruped', QUADRUPED_LEGS)
HEXAPOD_PATTERNS = _leg_patterns('hexapod', HEXAPOD_LEGS)
PHASE_TOL = 0.1  # max circular phase error (fraction of a period) to carry a pattern's name


def patterns_for(n_legs: int) -> dict[str, tuple[float, ...]]:
  """The named patterns for a robot with `n_legs` legs (only 'pronk' beyond 4 and 6)."""
  table = {4: QUADRUPED_PATTERNS, 6: HEXAPOD_PATTERNS}.get(n_legs)
  return dict(table) if table else {'pronk': (0.0,) * n_legs}


def nearest(phases, patterns):
  """Nearest pattern and its max circular error after the best (circular-mean) global shift."""
  best, best_err = IRREGULAR, math.inf
  for name, pattern in patterns.items():
    err = distance(phases, pattern)
    if err < best_err:
      best, best_err = name, err
  return best, best_err


def check_patterns(patterns, n_legs):
  """`patterns` as {name: tuple of n_legs float phases}; one-line ValueError otherwise."""
  out = {}
  for name, pattern in patterns.items():
    pattern = tuple(float(p) for p in pattern)
    if name == IRREGULAR or len(pattern) != n_legs or not all(map(math.isfinite, pattern)):
      raise ValueError(f'pattern {name!r} must be {n_legs} finite phases; got {pattern}')
    out[str(name)] = pattern
  return out
