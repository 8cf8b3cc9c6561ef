"""Episodes on MJX (§4.1): each genome drives one robot for ``sim.steps`` steps.

The whole population is stepped in lockstep by ``vmap`` under one ``lax.scan``; nothing
per step leaves the scan. MJX never checks for divergence, so every step each robot's
state is tested (NaN/inf, |qvel| > diverge_speed, |z| > diverge_height); a robot that
fails is frozen at its last good state and scored 0 (fitness.score).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjxevo import fitness
from mjxevo.config import Config
from mjxevo.controllers import Controller
from mjxevo.robots import table


class Outcome(NamedTuple):
  fitness: jax.Array  # (N,)
  diverged: jax.Array  # (N,) bool
  final_xy: jax.Array  # (N, 2)


class Trajectory(NamedTuple):
  """One recorded episode, sampled every ``record_every`` steps."""

  time: jax.Array  # (T,)
  qpos: jax.Array  # (T, nq): body pose (0..6) and joint angles
  angles: jax.Array  # (T, legs, joints), unwrapped
  ctrl: jax.Array  # (T, nu)
  outcome: Outcome


class Simulator(NamedTuple):
  """What an evaluator needs, built once per config: static model and initial state."""

  model: mjx.Model
  data0: mjx.Data
  qpos_adr: np.ndarray
  controller: Controller
  cfg: Config


def make_simulator(cfg: Config, spec: table.RobotSpec, controller: Controller) -> Simulator:
  mj_model = table.compile_model(spec)
  model = mjx.put_model(mj_model)
  data0 = mjx.forward(model, mjx.make_data(model))
  return Simulator(model, data0, spec.qpos_adr, controller, cfg)


def _healthy(sim: Simulator, d: mjx.Data) -> jax.Array:
  s = sim.cfg.sim
  finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
  sane = (jnp.max(jnp.abs(d.qvel)) < s.diverge_speed) & (jnp.abs(d.qpos[2]) < s.diverge_height)
  return finite & sane


def _episode_step(sim: Simulator, params):
  """One control step of one robot: act, step, test, freeze, track distance."""
  dt = sim.cfg.sim.dt
  xy0 = sim.data0.qpos[:2]

  def step(carry, k):
    d, best, bad = carry
    angles = d.qpos[sim.qpos_adr]
    ctrl = sim.controller.act(params, k * dt, angles)
    new = mjx.step(sim.model, d.replace(ctrl=ctrl))
    bad = bad | ~_healthy(sim, new)
    d = jax.tree.map(lambda old, n: jnp.where(bad, old, n), d, new)
    best = jnp.maximum(best, fitness.chebyshev(d.qpos[:2], xy0))
    return (d, best, bad), ctrl

  return step


def _outcome(sim: Simulator, d, best, bad) -> Outcome:
  final = fitness.chebyshev(d.qpos[:2], sim.data0.qpos[:2])
  return Outcome(fitness.score(final, best, bad, sim.cfg.sim.fitness), bad, d.qpos[:2])


def episode(sim: Simulator, genome: jax.Array) -> Outcome:
  """Fitness of one genome; vmap it over a population."""
  params = sim.controller.prepare(genome)
  step = _episode_step(sim, params)

  def body(carry, k):
    carry, _ = step(carry, k)
    return carry, None

  init = (sim.data0, jnp.float32(0.0), jnp.bool_(False))
  (d, best, bad), _ = jax.lax.scan(body, init, jnp.arange(sim.cfg.sim.steps),
                                   unroll=1)
  return _outcome(sim, d, best, bad)


def evaluate(sim: Simulator, genomes: jax.Array) -> Outcome:
  """(N, G) genomes → Outcome of N robots stepped in lockstep."""
  return jax.vmap(lambda g: episode(sim, g))(genomes)


def record(sim: Simulator, genome: jax.Array, record_every: int = 1) -> Trajectory:
  """One episode with its trajectory (for gait analysis, plots and video)."""
  params = sim.controller.prepare(genome)
  step = _episode_step(sim, params)
  n_out = sim.cfg.sim.steps // record_every

  def outer(carry, i):
    def inner(c, j):
      c, ctrl = step(c, i * record_every + j)
      return c, ctrl
    carry, ctrls = jax.lax.scan(inner, carry, jnp.arange(record_every))
    d = carry[0]
    return carry, ((i + 1) * record_every * sim.cfg.sim.dt, d.qpos, ctrls[-1])

  init = (sim.data0, jnp.float32(0.0), jnp.bool_(False))
  (d, best, bad), (t, qpos, ctrl) = jax.lax.scan(outer, init, jnp.arange(n_out))
  return Trajectory(t, qpos, qpos[:, sim.qpos_adr], ctrl, _outcome(sim, d, best, bad))
