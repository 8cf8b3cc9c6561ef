"""The strategy protocol: ``init`` / ``ask`` / ``tell``, pure and jittable (evosax's shape).

A strategy is a NamedTuple of three functions; its static choices (the genome layout, the
population size's consumers, operator settings) are fixed when it is built, so what it
carries from one generation to the next is only its state, a pytree:

    state = strategy.init(key, n)                    # n genomes' worth of state
    genomes, state = strategy.ask(key, state)        # (n, G) float32 genomes to evaluate
    state = strategy.tell(state, genomes, fitness, diverged)

The state flows through both: ``tell`` is given the state that ``ask`` returned with the
genomes it asked for, so whatever ``ask`` computes for them (CMA-ES: the eigen
decomposition its samples are drawn with, which its ``tell`` reads) is computed once, and
no strategy redoes it. ``fitness`` is the paper's (§3.5: larger is better; a diverged robot
scores 0) and ``diverged`` flags the robots whose episode blew up. ``ask`` on the state
that ``init`` returns yields the first generation; ``ask`` on a told state, the next one.
The state ``ask`` returns has the leaves (shapes, dtypes) of the one it was given, so a
scan can carry either. Each function takes its PRNG key first and never reuses it;
``tell`` draws nothing, so it takes no key (evosax's ``tell`` takes one that its
distribution-based algorithms never draw from).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax


class Strategy(NamedTuple):
  init: Callable[[jax.Array, int], Any]  # (key, n) -> state
  ask: Callable[[jax.Array, Any], tuple[jax.Array, Any]]  # (key, state) -> ((n, G), state)
  tell: Callable[[Any, jax.Array, jax.Array, jax.Array], Any]  # (state, genomes, fitness,
  #                                                               diverged) -> state
