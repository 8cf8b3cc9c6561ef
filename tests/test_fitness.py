"""Chebyshev fitness (§4.1) on scripted body motions."""
import jax.numpy as jnp
import numpy as np

from mjxevo import fitness


def test_chebyshev_on_scripted_motions():
  xy0 = jnp.zeros(2)
  assert float(fitness.chebyshev(jnp.array([3.0, -1.0]), xy0)) == 3.0
  assert float(fitness.chebyshev(jnp.array([-0.5, -4.0]), xy0)) == 4.0
  # A diagonal walk gains nothing over a straight one of the same longest leg (§4.3).
  assert float(fitness.chebyshev(jnp.array([2.0, 2.0]), xy0)) == 2.0
  assert float(fitness.chebyshev(jnp.array([5.0, 1.0]), jnp.array([4.0, 3.0]))) == 2.0


def test_chebyshev_over_a_trajectory():
  t = np.linspace(0, 1, 11)
  circle = np.stack([np.cos(2 * np.pi * t) - 1, np.sin(2 * np.pi * t)], -1)
  d = np.asarray(fitness.chebyshev(circle, jnp.zeros(2)))
  assert d.shape == (11,)
  assert abs(d.max() - 2.0) < 1e-6 and abs(d[-1]) < 1e-6


def test_score_final_max_and_diverged():
  final, best = jnp.array([1.0, 2.0]), jnp.array([3.0, 2.5])
  bad = jnp.array([False, True])
  assert fitness.score(final, best, bad, 'final').tolist() == [1.0, 0.0]
  assert fitness.score(final, best, bad, 'max').tolist() == [3.0, 0.0]
