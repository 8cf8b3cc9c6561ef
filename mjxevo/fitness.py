"""Fitness (§4.1): the Chebyshev distance travelled, max(|dx|, |dy|).

Chebyshev rather than Euclidean distance keeps the bumps of §4.3 fair: walking diagonally
between the concentric square walls covers more ground without crossing more of them, and
gains nothing under this measure.
"""
from __future__ import annotations

import jax.numpy as jnp


def chebyshev(xy, xy0):
  """max(|x − x0|, |y − y0|) over the last axis (2,)."""
  return jnp.max(jnp.abs(jnp.asarray(xy) - jnp.asarray(xy0)), axis=-1)


def score(final, best, diverged, mode: str):
  """The robot's fitness: final or episode-maximum distance; 0 for a diverged robot."""
  value = final if mode == 'final' else best
  return jnp.where(diverged, 0.0, value)
