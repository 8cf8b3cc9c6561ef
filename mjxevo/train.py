"""The compiled generation and the run loop (§4.1).

One generation — evaluate every genome on MJX, select, mutate — is one jitted function of
the evolution state. Independent runs (seeds) are vmapped into the same call, so ten
populations of 200 are 2,000 robots in lockstep; ``run.generations_per_call`` generations
are scanned inside one call so the host is visited rarely.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import controllers, evolution
from mjxevo.config import Config, ConfigError
from mjxevo.robots import table
from mjxevo.sim import mjx_rollout


class EvoState(NamedTuple):
  """Everything the next generation needs; one per seed (leading axis when vmapped)."""

  key: jax.Array
  population: jax.Array  # (P, G)
  generation: jax.Array  # int32: generations completed
  champion: jax.Array  # (G,) best genome evaluated so far
  champion_fitness: jax.Array  # float32


class GenMetrics(NamedTuple):
  best: jax.Array  # best fitness of this generation's population
  mean: jax.Array
  std: jax.Array
  diverged: jax.Array  # robots that diverged this generation
  champion_fitness: jax.Array  # best so far


@dataclass(frozen=True)
class Experiment:
  """The static pieces of a run, built once from a Config."""

  cfg: Config
  spec: table.RobotSpec
  controller: controllers.Controller
  sim: mjx_rollout.Simulator


def make_experiment(cfg: Config) -> Experiment:
  s = cfg.sim
  spec = table.build(cfg.robot, cfg.terrain, dt=s.dt, solver=s.solver, iterations=s.iterations,
                     ls_iterations=s.ls_iterations, integrator=s.integrator, cone=s.cone)
  controller = controllers.make_controller(cfg, spec)
  return Experiment(cfg, spec, controller, mjx_rollout.make_simulator(cfg, spec, controller))


def init_state(exp: Experiment, seed: int) -> EvoState:
  key = jax.random.PRNGKey(seed)
  k_init, key = jax.random.split(key)
  pop = exp.controller.init(k_init, exp.cfg.evolution.population)
  return EvoState(key, pop, jnp.int32(0), pop[0], jnp.float32(-jnp.inf))


def init_states(exp: Experiment) -> EvoState:
  states = [init_state(exp, s) for s in exp.cfg.run.seeds]
  return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


def make_generation(exp: Experiment) -> Callable[[EvoState], tuple[EvoState, GenMetrics]]:
  """One seed's generation: evaluate, record, select and mutate (§4.1)."""
  e = exp.cfg.evolution
  types = jnp.asarray(exp.controller.param_types)
  params = evolution.EvolutionParams(e.sigma, e.mutation_prob)

  def generation(state: EvoState) -> tuple[EvoState, GenMetrics]:
    key, k_next = jax.random.split(state.key)
    out = mjx_rollout.evaluate(exp.sim, state.population)
    fit = out.fitness
    i = jnp.argmax(fit)
    better = fit[i] > state.champion_fitness
    champion = jnp.where(better, state.population[i], state.champion)
    champion_fitness = jnp.where(better, fit[i], state.champion_fitness)
    pop = evolution.next_population(k_next, state.population, fit, types, params,
                                    tournament_size=e.tournament, elitism=e.elitism)
    metrics = GenMetrics(fit[i], jnp.mean(fit), jnp.std(fit),
                         jnp.sum(out.diverged).astype(jnp.int32), champion_fitness)
    return EvoState(key, pop, state.generation + 1, champion, champion_fitness), metrics

  return generation


def make_step(exp: Experiment, generations: int):
  """jit(vmap over seeds(scan over ``generations`` generations)); donates the old state."""
  gen = make_generation(exp)

  def many(state):
    return jax.lax.scan(lambda s, _: gen(s), state, None, length=generations)

  return jax.jit(jax.vmap(many), donate_argnums=0)


class CallResult(NamedTuple):
  state: EvoState
  metrics: dict  # name → (seeds, generations) numpy arrays
  seconds: float


def compile_step(exp: Experiment, state: EvoState, generations: int):
  """AOT-compiles the step for this state's shapes; returns (compiled, seconds)."""
  t = time.perf_counter()
  compiled = make_step(exp, generations).lower(state).compile()
  return compiled, time.perf_counter() - t


def run_call(compiled, state: EvoState) -> CallResult:
  t = time.perf_counter()
  state, m = compiled(state)
  m = jax.tree.map(np.asarray, m)  # blocks until the call is done
  return CallResult(state, m._asdict(), time.perf_counter() - t)


def check_trainable(cfg: Config):
  if cfg.controller.kind == 'hand':
    raise ConfigError("controller=hand: the hand-designed controller has nothing to evolve; "
                      "evaluate it with `mjxevo eval controller=hand`")
