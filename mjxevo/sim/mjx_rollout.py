"""Episodes on MJX (§4.1): each genome drives one robot for ``sim.steps`` steps.

The whole population is stepped in lockstep by ``vmap`` under one ``lax.scan``; nothing
per step leaves the scan. MJX never checks for divergence, so every step each robot's
state is tested (NaN/inf, |qvel| > diverge_speed, |z| > diverge_height); a robot that
fails is frozen at its last good state and scored 0 (fitness.score).

The step is ``mjx.step`` except for one correction (:func:`physics_step`): MJX's
implicitfast integrator keeps the velocity derivative of a force-limited actuator even
when its force is clamped, where MuJoCo's C engine drops it (a clamped force does not
depend on velocity). Our servos saturate most of the time under random controllers, so
uncorrected MJX was different physics: mean distance of 200 random genomes 33% above CPU
MuJoCo's, rank correlation 0.57 (benchmarks/NOTES.md). Corrected, one step matches the C
engine to 1e-15 in float64 (tests/test_backends.py).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import mujoco
from mujoco import mjx
# Private MJX pieces reused by physics_step, so that it differs from mjx.step only in the
# derivative it corrects (checked against the C engine in tests/test_backends.py).
from mujoco.mjx._src import derivative as _mjx_derivative
from mujoco.mjx._src import forward as _mjx_forward
from mujoco.mjx._src import support as _mjx_support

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
  step: object  # (model, data) -> data: physics_step or mjx.step


def make_simulator(cfg: Config, spec: table.RobotSpec, controller: Controller,
                   mj_model=None) -> Simulator:
  """``mj_model`` overrides the model compiled from ``spec`` (e.g. other solver settings)."""
  mj_model = table.compile_model(spec) if mj_model is None else mj_model
  model = mjx.put_model(mj_model)
  # Jitted: eager mjx.forward dispatches op by op and took 38–100 s on a 2-core CPU.
  data0 = jax.jit(mjx.forward)(model, mjx.make_data(model))
  return Simulator(model, data0, spec.qpos_adr, controller, cfg, make_step(mj_model))


def make_step(mj_model):
  """physics_step where it corrects mjx.step (implicitfast, force-limited actuators)."""
  implicit = mj_model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
  if not (implicit and mj_model.nu and np.any(mj_model.actuator_forcelimited)):
    return mjx.step
  limited = np.asarray(mj_model.actuator_forcelimited, bool)
  lo, hi = (np.where(limited, mj_model.actuator_forcerange[:, i], np.nan) for i in (0, 1))

  def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    return physics_step(m, d, lo, hi)

  return step


def physics_step(m: mjx.Model, d: mjx.Data, force_lo, force_hi) -> mjx.Data:
  """mjx.step with implicitfast as in MuJoCo's C engine (mjd_actuator_vel).

  A clamped actuator force (at or beyond its forcerange; NaN bounds: not limited) has no
  velocity derivative, so its row of the actuator moment is left out of qDeriv.
  """
  d = mjx.forward(m, d)
  f = d.actuator_force
  clamped = (f <= force_lo) | (f >= force_hi)  # False where the bounds are NaN
  moment = d._impl.actuator_moment
  free = d.tree_replace({'_impl.actuator_moment': jnp.where(clamped[:, None], 0.0, moment)})
  qderiv = _mjx_derivative.deriv_smooth_vel(m, free)
  qm = _mjx_support.full_m(m, d) if _mjx_support.is_sparse(m) else d._impl.M
  qh, _ = jax.scipy.linalg.cho_factor(qm - m.opt.timestep * qderiv)
  qacc = jax.scipy.linalg.cho_solve((qh, False), d.qfrc_smooth + d.qfrc_constraint)
  return _mjx_forward._advance(m, d, d.act_dot, qacc)


def _healthy(sim: Simulator, d: mjx.Data) -> jax.Array:
  s = sim.cfg.sim
  finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
  sane = (jnp.max(jnp.abs(d.qvel)) < s.diverge_speed) & (jnp.abs(d.qpos[2]) < s.diverge_height)
  return finite & sane


# The state mjx.step reads (besides ctrl and the model): all else it recomputes.
_STATE = ('qpos', 'qvel', 'act', 'qacc_warmstart', 'time')


def _select(bad, a: mjx.Data, b: mjx.Data) -> mjx.Data:
  """b's state where bad, else a's; only the fields of _STATE (benchmarks/NOTES.md)."""
  return a.replace(**{f: jnp.where(bad, getattr(b, f), getattr(a, f)) for f in _STATE})


def _episode_step(sim: Simulator, params, freeze: str = 'state'):
  """One control step of one robot: act, step, test, freeze, track distance.

  ``freeze='state'``: a diverged robot keeps its last good state in the carry, but is
  stepped from the initial state instead (a benign, converging solve, while re-stepping the
  failing state would keep the batch's solver loops at their iteration limit), and its
  result is discarded. ``'all'``: the whole Data is selected every step (the first
  version, kept for benchmarks).
  """
  dt = sim.cfg.sim.dt
  xy0 = sim.data0.qpos[:2]

  def step(carry, k):
    d, best, bad = carry
    angles = d.qpos[sim.qpos_adr]
    ctrl = sim.controller.act(params, k * dt, angles)
    if freeze == 'all':
      new = sim.step(sim.model, d.replace(ctrl=ctrl))
      bad = bad | ~_healthy(sim, new)
      d = jax.tree.map(lambda old, n: jnp.where(bad, old, n), d, new)
    else:
      new = sim.step(sim.model, _select(bad, d, sim.data0).replace(ctrl=ctrl))
      bad = bad | ~_healthy(sim, new)
      d = _select(bad, new, d)
    best = jnp.maximum(best, jnp.where(bad, 0.0, fitness.chebyshev(d.qpos[:2], xy0)))
    return (d, best, bad), ctrl

  return step


def _outcome(sim: Simulator, d, best, bad) -> Outcome:
  final = fitness.chebyshev(d.qpos[:2], sim.data0.qpos[:2])
  return Outcome(fitness.score(final, best, bad, sim.cfg.sim.fitness), bad, d.qpos[:2])


def episode(sim: Simulator, genome: jax.Array, freeze: str = 'state') -> Outcome:
  """Fitness of one genome; vmap it over a population."""
  params = sim.controller.prepare(genome)
  step = _episode_step(sim, params, freeze)

  def body(carry, k):
    carry, _ = step(carry, k)
    return carry, None

  init = (sim.data0, jnp.zeros((), sim.data0.qpos.dtype), jnp.bool_(False))
  (d, best, bad), _ = jax.lax.scan(body, init, jnp.arange(sim.cfg.sim.steps),
                                   unroll=sim.cfg.sim.unroll)
  return _outcome(sim, d, best, bad)


def evaluate(sim: Simulator, genomes: jax.Array, freeze: str = 'state') -> Outcome:
  """(N, G) genomes → Outcome of N robots stepped in lockstep."""
  return jax.vmap(lambda g: episode(sim, g, freeze))(genomes)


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

  init = (sim.data0, jnp.zeros((), sim.data0.qpos.dtype), jnp.bool_(False))
  (d, best, bad), (t, qpos, ctrl) = jax.lax.scan(outer, init, jnp.arange(n_out))
  return Trajectory(t, qpos, qpos[:, sim.qpos_adr], ctrl, _outcome(sim, d, best, bad))
