"""evosax strategies (OpenES, SNES, CMA-ES, PGPE) as drop-in optimisers of the run's genomes.

Each wraps one of evosax 0.3's distribution-based algorithms into the init/ask/tell protocol
(base.py) on the genomes the paper's GA evolves: flat float32 arrays of a modular or
non-modular layout (networks.py), tied over the cells or not. The state is evosax's own
(a flax dataclass of arrays: mean, std, covariance, optimiser state, ...), so it is
checkpointed leaf by leaf like the GA's; champion tracking stays train.py's (champion.py).

Sign. evosax minimises; the paper's fitness is maximised (§3.5: the distance walked, ≥ 0,
and 0 for a robot whose episode diverged). Each strategy is told ``-fitness``: a better
robot has the lower value, and a diverged one is told 0, the worst value there is (tied
with a robot that never left its start). As in the GA, a diverged robot thus competes with
its fitness 0; it is never told NaN. Every strategy here shapes fitness by rank (centered
ranks or CMA-ES's weights), so only the order of the told values matters.

The first mean is one genome of §4.1's initialisation (weights uniform in ±init_weight,
biases 0, slopes 1) drawn from init's key, so seeds start from different networks, as the
GA's seeds do; ``sigma`` is the initial search std of every parameter (OpenES keeps it).

Which evosax pieces are used, and why (read in evosax 0.3.2's source):
- openes: ``Open_ES`` with antithetic sampling and Adam on the mean (Salimans et al. 2017
  used Adam; evosax's default is SGD at 1e-3); std fixed at ``sigma``.
- snes: ``SNES`` as evosax builds it (SGD at 1.0 on the mean, the std's learning rate
  (3 + ln d) / (5 √d), rank weights); std_init ``sigma``.
- cma_es: ``CMA_ES`` with evosax's defaults (weights, learning rates from the dimension);
  std_init ``sigma``.
- pgpe: ``PGPE`` with ClipUp at learning rate ``lr`` and max speed 2·lr (evosax's ratio).

The protocol is evosax's own loop: ``ask`` returns evosax's population and the state its
``ask`` returns, and ``tell`` tells evosax that state. So the run state between generations
(train.EvoState.strategy) is evosax's state after its ask, the one its tell reads: for
CMA-ES, C made symmetric and loaded and its eigen decomposition B, D, which the next
population was drawn with; for the other three, the told state itself (their ask leaves it
as it is, so their checkpoints of before, which held the told state, resume alike; CMA-ES's
are refused: checkpoint.STRATEGY_STATE). evosax's ``tell`` takes a key that none of NAMES
draws from (it reaches only its metrics), so a fixed one is passed: ``tell`` draws nothing,
as the protocol says.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from evosax import algorithms

from mjxevo import networks
from mjxevo.strategies.base import Strategy

NAMES = ('openes', 'snes', 'cma_es', 'pgpe')


def _algorithm(name: str, genome_size: int, population: int, sigma: float, lr: float):
  """(evosax algorithm, its params) for ``name``; the params are constants of the run."""
  solution = jnp.zeros(genome_size, jnp.float32)
  sigma = jnp.float32(sigma)
  if name == 'openes':
    es = algorithms.Open_ES(
      population,
      solution,
      use_antithetic_sampling=True,
      optimizer=optax.adam(lr),
      std_schedule=optax.constant_schedule(sigma),
    )
    return es, es.default_params
  if name == 'snes':
    es = algorithms.SNES(population, solution)
  elif name == 'cma_es':
    es = algorithms.CMA_ES(population, solution)
  elif name == 'pgpe':
    from evosax.core.optimizer import clipup

    es = algorithms.PGPE(population, solution, optimizer=clipup(lr, max_velocity=2 * lr))
  else:
    raise ValueError(f'strategy {name!r}: allowed: {", ".join(NAMES)}')
  return es, es.default_params.replace(std_init=sigma)


def _strong(state):
  """The state with every leaf a plain (not weakly typed) array: evosax's Python scalars
  (generation_counter, best_fitness, std) come out of jit weakly typed, a checkpoint's
  arrays do not, and a resumed run must trace the same program as a fresh one."""
  return jax.tree.map(lambda x: jnp.asarray(x, jnp.asarray(x).dtype), state)


def evosax_strategy(
  name: str,
  layout: networks.Layout,
  population: int,
  *,
  sigma: float = 0.2,
  lr: float = 0.01,
  init_weight: float = 2.0,
) -> Strategy:
  """The evosax strategy ``name`` (NAMES) on genomes of ``layout``, ``population`` at a
  time (fixed here: evosax's algorithms are built for one population size)."""
  es, params = _algorithm(name, layout.genome_size, population, sigma, lr)

  def init(key: jax.Array, n: int) -> Any:
    if n != population:
      raise ValueError(f'{name} was built for populations of {population}, not {n}')
    k_mean, k_es = jax.random.split(key)
    mean = networks.init_genomes(k_mean, layout, 1, init_weight)[0]
    return _strong(es.init(k_es, mean, params))

  def ask(key: jax.Array, state) -> tuple[jax.Array, Any]:
    genomes, state = es.ask(key, state, params)
    return genomes.astype(jnp.float32), _strong(state)

  def tell(state, genomes: jax.Array, fitness: jax.Array, diverged: jax.Array):
    del diverged  # scored 0 (§3.5), told 0: the worst value (see the module's docstring)
    unused = jax.random.PRNGKey(0)  # drawn from by none of NAMES (the module's docstring)
    state, _ = es.tell(unused, genomes, -fitness, state, params)
    return _strong(state)

  return Strategy(init, ask, tell)


def from_config(evolution_cfg, layout: networks.Layout) -> Strategy:
  """The strategy of a Config's ``evolution`` section whose ``strategy`` is one of NAMES."""
  e = evolution_cfg
  return evosax_strategy(
    e.strategy, layout, e.population, sigma=e.sigma, lr=e.lr, init_weight=e.init_weight
  )
