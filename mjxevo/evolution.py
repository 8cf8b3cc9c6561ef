"""Selection and mutation (§4.1): pure functions of (key, population, fitness).

Each offspring: a parent chosen by a ``tournament``-way tournament, then exactly one of
the three mutation operators (weights, biases, slopes), chosen with equal probability;
the operator perturbs each parameter of its type with probability ``prob`` by Gaussian
noise of std ``sigma``. The ``elitism`` best genomes pass unchanged (the paper: one).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class EvolutionParams(NamedTuple):
  """The mutation's numeric knobs (§4.1): the Gaussian noise's std ``sigma`` and the
  probability ``prob`` that the chosen operator perturbs a parameter of its type.

  Floats or arrays alike: passed to a jitted function they are traced; the paper's GA
  (strategies/paper_ga.py) closes over them, so there they are constants of the compiled
  generation, and another value compiles another one."""

  sigma: float = 0.2
  prob: float = 0.5


def tournament(key: jax.Array, fitness: jax.Array, n: int, size: int) -> jax.Array:
  """Indices of ``n`` parents, each the fittest of ``size`` uniform draws (with replacement).

  Ties go to the first drawn; fitness is assumed finite (diverged robots score 0).
  """
  cand = jax.random.randint(key, (n, size), 0, fitness.shape[0])
  best = jnp.argmax(fitness[cand], axis=1)
  return jnp.take_along_axis(cand, best[:, None], axis=1)[:, 0]


def mutate(
  key: jax.Array, genomes: jax.Array, types: jax.Array, params: EvolutionParams
) -> jax.Array:
  """§4.1: each genome (row of (n, G)) with one of the three operators, chosen uniformly:
  every entry whose ``types`` code (networks.WEIGHT/BIAS/SLOPE) is the operator's gets
  N(0, sigma²) noise with probability ``prob``; the rest are unchanged."""
  k_op, k_mask, k_noise = jax.random.split(key, 3)
  n, g = genomes.shape
  op = jax.random.randint(k_op, (n, 1), 0, 3)  # weights, biases or slopes, equally likely
  hit = (types[None, :] == op) & jax.random.bernoulli(k_mask, params.prob, (n, g))
  noise = params.sigma * jax.random.normal(k_noise, (n, g), genomes.dtype)
  return genomes + jnp.where(hit, noise, 0.0)


def next_population(
  key: jax.Array,
  population: jax.Array,
  fitness: jax.Array,
  types: jax.Array,
  params: EvolutionParams,
  *,
  tournament_size: int = 2,
  elitism: int = 1,
) -> jax.Array:
  """§4.1: the next generation (n, G): the ``elitism`` fittest genomes unchanged first (ties
  to the lower index), then n − elitism offspring, each a :func:`tournament` winner
  :func:`mutate`-d. A pure function of ``key`` and its arrays."""
  k_sel, k_mut = jax.random.split(key)
  n = population.shape[0]
  elite = jnp.argsort(-fitness, stable=True)[:elitism]
  parents = tournament(k_sel, fitness, n - elitism, tournament_size)
  children = mutate(k_mut, population[parents], types, params)
  return jnp.concatenate([population[elite], children], axis=0)
