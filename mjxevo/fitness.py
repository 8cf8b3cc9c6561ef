"""Fitness (§3.5, §4.1): what an episode scores, one definition for both simulators.

A fitness is a small object with three methods over a state of its own (a pytree):
``init(start) -> state`` at the start, ``update(state, obs) -> state`` after every control
step and ``final(state, obs) -> value`` at the end, each given the robot's
:class:`Observation`. Both simulators call the same object: the MJX scan
(sim/mjx_rollout.py) traces it under ``vmap`` (one robot: ``qpos`` (nq,)), CPU MuJoCo
(sim/mujoco_cpu.py) calls it on numpy float64 arrays of the whole batch (``qpos`` (N, nq)),
so a method is written against the array API (``xp = namespace(x)``, leading axes free).
What a fitness returns for a diverged robot does not matter: :func:`scored` makes it 0
(§3.5), in both simulators alike.

The paper's fitness is the Chebyshev distance of the body from its start at the end of the
episode (:class:`Chebyshev`, ``sim.fitness=final``); ``sim.fitness=max`` takes its maximum
over the episode (:class:`ChebyshevMax`). Chebyshev rather than Euclidean distance keeps the
bumps of §4.3 fair: walking diagonally between the concentric square walls covers more ground
without crossing more of them, and gains nothing under this measure.

A new fitness is one small class and a name: ``register('name', MyFitness())``, then
``sim.fitness=name``; or, from the command line, ``sim.fitness=my_module:MyFitness`` (:func:`get`).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np


class Observation(NamedTuple):
  """A robot's state after a control step, as a fitness sees it: the last good state (a
  robot that diverged is frozen there, and scores 0 whatever its fitness says, §3.5)."""

  qpos: Any  # (..., nq): body position (0..2), orientation quaternion (3..6), joint angles
  qvel: Any  # (..., nv)


class Fitness:
  """The protocol of a fitness (this module's docstring); stateless: the state it returns
  is all it keeps. Arrays it is given are not changed afterwards."""

  def init(self, start: Observation) -> Any:
    """The state at the start of the episode (``start``: the initial state)."""
    raise NotImplementedError

  def update(self, state: Any, obs: Observation) -> Any:
    """The state after a control step that left the robot in ``obs``."""
    raise NotImplementedError

  def final(self, state: Any, obs: Observation) -> Any:
    """The fitness (larger is better; shape: ``obs.qpos``'s leading axes) of an episode
    that ended in ``obs``."""
    raise NotImplementedError

  def __repr__(self):
    return f'{type(self).__name__}()'


def namespace(*arrays):
  """jax.numpy if any of ``arrays`` is a jax array (or tracer), else numpy."""
  for a in arrays:
    space = getattr(a, '__array_namespace__', None)
    if space is not None and space() is not np:
      return space()
  return np


def chebyshev(xy, xy0):
  """max(|x − x0|, |y − y0|) over the last axis (2,)."""
  xp = namespace(xy, xy0)
  return xp.max(xp.abs(xp.asarray(xy) - xp.asarray(xy0)), axis=-1)


class Chebyshev(Fitness):
  """§4.1: the Chebyshev distance of the body from its start at the end of the episode.
  State: the start's (x, y)."""

  def init(self, start):
    return start.qpos[..., :2]

  def update(self, xy0, obs):
    return xy0

  def final(self, xy0, obs):
    return chebyshev(obs.qpos[..., :2], xy0)


class ChebyshevMax(Fitness):
  """The largest Chebyshev distance from the start reached during the episode (at the
  states after each control step). State: (start's (x, y), the largest so far)."""

  def init(self, start):
    xy0 = start.qpos[..., :2]
    return xy0, namespace(xy0).zeros(xy0.shape[:-1], xy0.dtype)

  def update(self, state, obs):
    xy0, best = state
    return xy0, namespace(best).maximum(best, chebyshev(obs.qpos[..., :2], xy0))

  def final(self, state, obs):
    return state[1]


# sim.fitness → the fitness it names; register adds to it.
FITNESSES: dict[str, Fitness] = {'final': Chebyshev(), 'max': ChebyshevMax()}


def register(name: str, fitness: Fitness) -> Fitness:
  """Makes ``sim.fitness=name`` select ``fitness``; returns it."""
  if not isinstance(fitness, Fitness):
    raise TypeError(f'{fitness!r}: a fitness is a fitness.Fitness (init, update, final)')
  FITNESSES[name] = fitness
  return fitness


def get(name: str) -> Fitness:
  """The fitness ``sim.fitness=name`` selects: a registered name, or ``module:attr``, a
  Fitness subclass (instantiated without arguments) or instance in an importable module,
  found as ``python -m`` finds one (the current directory, then ``sys.path``), so that the
  command line, resume and eval reach a user's fitness by its config value alone. ValueError
  (one line) for an unknown name, a module that does not import, or an attribute that is
  not a fitness."""
  if name in FITNESSES:
    return FITNESSES[name]
  if ':' in name:
    return _imported(name)
  raise ValueError(
    f'sim.fitness={name!r}: allowed: '
    + ', '.join(map(repr, FITNESSES))
    + ', or module:Class (a fitness.Fitness in your own module)'
  )


@functools.cache  # imported once: the config's check and the simulators get the same object
def _imported(name: str) -> Fitness:
  import importlib
  import os
  import sys

  module, _, attr = name.partition(':')
  if os.getcwd() not in sys.path and '' not in sys.path:
    sys.path.append(os.getcwd())
  try:
    obj = getattr(importlib.import_module(module), attr)
  except Exception as e:  # not found, or the module's own error
    raise ValueError(f'sim.fitness={name!r}: cannot import it ({type(e).__name__}: {e})') from None
  if isinstance(obj, type) and issubclass(obj, Fitness):
    obj = obj()
  if not isinstance(obj, Fitness):
    raise ValueError(f'sim.fitness={name!r}: {obj!r} is not a fitness.Fitness')
  return obj


def scored(value, diverged):
  """§3.5: the score of a robot whose fitness is ``value``: 0 if it diverged."""
  return namespace(value, diverged).where(diverged, 0.0, value)
