"""The strategy protocol: ``init`` / ``ask`` / ``tell``, pure and jittable (evosax's shape).

A strategy is a NamedTuple of three functions; its static choices (the genome layout, the
population size's consumers, operator settings) are fixed when it is built, so what it
carries from one generation to the next is only its state, a pytree:

    state = strategy.init(key, n)               # n genomes' worth of state
    genomes = strategy.ask(key, state)          # (n, G) float32 genomes to evaluate
    state = strategy.tell(state, genomes, fitness, diverged)

``fitness`` is the paper's (§3.5: larger is better; a diverged robot scores 0) and
``diverged`` flags the robots whose episode blew up. ``ask`` on the state that ``init``
returns yields the first generation; ``ask`` on a told state, the next one. Each function
takes its PRNG key first and never reuses it; ``tell`` draws nothing.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax


class Strategy(NamedTuple):
  init: Callable[[jax.Array, int], Any]  # (key, n) -> state
  ask: Callable[[jax.Array, Any], jax.Array]  # (key, state) -> (n, G) genomes
  tell: Callable[[Any, jax.Array, jax.Array, jax.Array], Any]  # (state, genomes, fitness,
  #                                                               diverged) -> state
