"""Selection and mutation (§4.1): statistics with fixed keys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxevo import evolution, networks

TYPES = np.array([0] * 10 + [1] * 3 + [2] * 3, np.int32)  # the quadruped module's layout
PARAMS = evolution.EvolutionParams(sigma=0.2, prob=0.5)


@pytest.fixture(scope='module')
def mutated():
  n = 20000
  genomes = jnp.ones((n, TYPES.size))
  out = jax.jit(evolution.mutate)(jax.random.PRNGKey(0), genomes, jnp.asarray(TYPES), PARAMS)
  return np.asarray(genomes), np.asarray(out)


def test_each_mutation_touches_one_parameter_type(mutated):
  before, after = mutated
  changed = after != before
  types_hit = [set(TYPES[row]) for row in changed]
  assert all(len(t) <= 1 for t in types_hit)
  # Each of the three operators is chosen with probability 1/3 (§4.1). A genome whose
  # operator hit nothing (probability 0.5^n for its n parameters) shows no type.
  counts = np.zeros(3)
  for t in types_hit:
    for k in t:
      counts[k] += 1
  n = len(before)
  expected = n / 3 * (1 - 0.5 ** np.bincount(TYPES))
  assert np.all(np.abs(counts - expected) < 4 * np.sqrt(expected))


def test_mutation_probability_and_sigma(mutated):
  before, after = mutated
  delta = after - before
  changed = delta != 0
  for k in range(3):
    rows = np.any(changed[:, TYPES == k], axis=1)  # genomes whose operator was k ...
    hits = changed[rows][:, TYPES == k]
    # ... perturb each parameter of type k with p = 0.5, conditioned on at least one hit.
    m = (TYPES == k).sum()
    p_cond = 0.5 / (1 - 0.5**m)
    assert abs(hits.mean() - p_cond) < 0.02
  d = delta[changed]
  assert abs(d.std() - 0.2) < 0.005 and abs(d.mean()) < 0.005


def test_tournament_selection_probabilities():
  n, draws = 10, 200000
  fitness = jnp.arange(n, dtype=jnp.float32)
  idx = np.asarray(evolution.tournament(jax.random.PRNGKey(1), fitness, draws, 2))
  freq = np.bincount(idx, minlength=n) / draws
  # With replacement, rank i wins a 2-way tournament with probability ((i+1)^2 - i^2)/n^2.
  expected = (2 * np.arange(n) + 1) / n**2
  np.testing.assert_allclose(freq, expected, atol=0.004)


def test_elitism_keeps_the_best_unchanged():
  pop = jax.random.normal(jax.random.PRNGKey(2), (16, TYPES.size))
  fit = jax.random.uniform(jax.random.PRNGKey(3), (16,))
  nxt = evolution.next_population(
    jax.random.PRNGKey(4), pop, fit, jnp.asarray(TYPES), PARAMS, tournament_size=2, elitism=1
  )
  assert nxt.shape == pop.shape
  np.testing.assert_array_equal(nxt[0], pop[int(jnp.argmax(fit))])
  # Every offspring descends from a parent by one typed mutation: it differs from some
  # member of the old population only in entries of a single type.
  for child in np.asarray(nxt[1:]):
    diffs = [set(TYPES[np.asarray(child != p)]) for p in np.asarray(pop)]
    assert min(len(d) for d in diffs) <= 1


def test_next_population_is_a_pure_function_of_its_key():
  pop = jax.random.normal(jax.random.PRNGKey(5), (8, TYPES.size))
  fit = jnp.arange(8.0)
  f = jax.jit(lambda k: evolution.next_population(k, pop, fit, jnp.asarray(TYPES), PARAMS))
  np.testing.assert_array_equal(f(jax.random.PRNGKey(6)), f(jax.random.PRNGKey(6)))
  assert not np.array_equal(f(jax.random.PRNGKey(6)), f(jax.random.PRNGKey(7)))


def test_layout_types_match_the_module_used_here():
  from mjxevo import symmetry
  from mjxevo.config import CellSystemConfig
  from mjxevo.robots.table import leg_names

  system = symmetry.from_config(CellSystemConfig(), leg_names(4))
  lay = networks.make_layout(system, leg_names(4), 1, 2, True)
  np.testing.assert_array_equal(np.sort(lay.param_types()), np.sort(TYPES))
