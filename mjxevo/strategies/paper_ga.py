"""The paper's genetic algorithm (§4.1) as a strategy, built from mjxevo/evolution.py.

Each generation after the first: the best ``elitism`` genomes (the paper: one) pass
unchanged; every other offspring is the winner of a ``tournament``-way tournament (two),
mutated by one of the three operators (weights, biases, slopes) chosen with equal
probability, which adds Gaussian noise of std ``sigma`` (0.2) to each parameter of its
type with probability ``prob`` (0.5). The first generation is §4.1's initialisation:
weights uniform in [-init_weight, init_weight], biases 0, slopes 1.

The offspring are drawn in ``ask`` (the one function with a key after ``init``), from the
population and fitness that ``tell`` recorded; ``ask`` returns the state it was given, as
it is (nothing it computes is needed again), and ``tell`` keeps nothing of the state it is
given, so the GA's memory is exactly its last evaluated generation.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxevo import evolution, networks
from mjxevo.strategies.base import Strategy


class GAState(NamedTuple):
  population: jax.Array  # (n, G): the genomes last told (init: the first generation)
  fitness: jax.Array  # (n,) float32: their fitness (init: zeros, unused)
  told: jax.Array  # bool: whether ``population`` has been evaluated


def paper_ga(
  layout: networks.Layout,
  *,
  tournament: int = 2,
  elitism: int = 1,
  sigma: float = 0.2,
  prob: float = 0.5,
  init_weight: float = 2.0,
) -> Strategy:
  """The §4.1 GA on genomes of ``layout`` (modular or non-modular: networks.make_layout)."""
  types = jnp.asarray(layout.param_types())
  params = evolution.EvolutionParams(sigma, prob)

  def init(key: jax.Array, n: int) -> GAState:
    pop = networks.init_genomes(key, layout, n, init_weight)
    return GAState(pop, jnp.zeros(n, jnp.float32), jnp.asarray(False))

  def ask(key: jax.Array, state: GAState) -> tuple[jax.Array, GAState]:
    children = evolution.next_population(
      key,
      state.population,
      state.fitness,
      types,
      params,
      tournament_size=tournament,
      elitism=elitism,
    )
    return jnp.where(state.told, children, state.population), state

  def tell(state: GAState, genomes: jax.Array, fitness: jax.Array, diverged: jax.Array) -> GAState:
    del state, diverged  # a diverged robot competes with its fitness, 0 (§3.5)
    return GAState(genomes, fitness, jnp.asarray(True))

  return Strategy(init, ask, tell)


def from_config(evolution_cfg, layout: networks.Layout) -> Strategy:
  """The GA of a Config's ``evolution`` section (config.EvolutionConfig)."""
  e = evolution_cfg
  return paper_ga(
    layout,
    tournament=e.tournament,
    elitism=e.elitism,
    sigma=e.sigma,
    prob=e.mutation_prob,
    init_weight=e.init_weight,
  )
