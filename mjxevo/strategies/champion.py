"""Champion tracking, shared by every strategy: the best non-diverged genome evaluated so far.

A diverged robot scores 0 but is never the champion, even when all of them diverge; until
one has been found the champion's fitness is -inf and its genome a placeholder.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Champion(NamedTuple):
  genome: jax.Array  # (G,)
  fitness: jax.Array  # float32; -inf while there is none
  # int32: the population index (lane) at which it scored ``fitness``; 0 while there is
  # none. A lane's round-off is its own (train.evaluate_population): re-simulated
  # elsewhere, even as the elite at robot 0, the champion may score otherwise.
  lane: jax.Array


def init(genomes: jax.Array) -> Champion:
  """No champion yet; the placeholder genome is ``genomes[0]`` (of the first population)."""
  return Champion(genomes[0], jnp.float32(-jnp.inf), jnp.int32(0))


def update(
  champion: Champion, genomes: jax.Array, fitness: jax.Array, diverged: jax.Array
) -> Champion:
  """The champion after one population's evaluation: its best non-diverged genome where that
  beats the champion strictly (so a re-evaluated elite keeps the lane it scored at)."""
  alive = jnp.where(diverged, -jnp.inf, fitness)
  j = jnp.argmax(alive)
  better = alive[j] > champion.fitness
  return Champion(
    jnp.where(better, genomes[j], champion.genome),
    jnp.where(better, alive[j], champion.fitness),
    jnp.where(better, j, champion.lane).astype(jnp.int32),
  )
