"""Episodes on CPU MuJoCo (``mujoco.batch``): the second, independent evaluator (§4.1).

The same robot (``table.compile_model``), controller, :class:`~mjxevo.sim.episode.EpisodeSpec`
and fitness object as on MJX: the batch steps every robot on a thread pool
(``episode.threads``, 0: all cores), and every step the controller is evaluated for all
robots at once on the host: networks by :func:`numpy_network` (the network of
networks.apply, in float32 numpy, which per step costs less than a jitted JAX call's
dispatch: benchmarks/NOTES.md §6), the hand-designed controller by its own jitted JAX code
on the CPU device. The divergence rule is MJX's (EpisodeSpec.healthy) plus MuJoCo's own
warnings (a bad qacc makes mj_step reset the robot, which would otherwise hide the
blow-up); a robot that fails stops stepping at its last good state and scores 0 (§3.5,
fitness.scored). The fitness is updated with every robot's last good state, in float64.

This is the reference the tests hold MJX to (tests/test_backends.py), usually built at
MuJoCo's converged solver settings, and a training backend in its own right
(``sim.backend=mujoco``).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import fitness
from mjxevo.controllers import Controller
from mjxevo.robots import table
from mjxevo.sim.episode import EpisodeSpec


class Outcome(NamedTuple):
  """As mjx_rollout.Outcome, in numpy."""

  fitness: np.ndarray  # (N,) float32
  diverged: np.ndarray  # (N,) bool
  final_xy: np.ndarray  # (N, 2)


class CpuSimulator(NamedTuple):
  """As mjx_rollout.Simulator, for CPU MuJoCo; ``batches`` is its one mutable part (a
  cache)."""

  model: object  # mujoco.MjModel
  qpos_adr: np.ndarray  # (legs, joints)
  controller: Controller
  episode: EpisodeSpec
  threads: int  # episode.threads, 0 resolved to the cores
  batches: dict  # nsim → mujoco.batch.Batch, made on first use and reused
  policy: object  # (params (N,…), t, angles (N, L, J)) → ctrl (N, nu), on the host


def cpu_device():
  """The JAX CPU device the controllers' JAX code runs on (also beside a GPU)."""
  return jax.devices('cpu')[0]


def make_simulator(
  episode: EpisodeSpec, spec: table.RobotSpec, controller: Controller, mj_model=None
) -> CpuSimulator:
  """The CPU MuJoCo simulator of the robot ``spec`` driven by ``controller`` for
  ``episode``; ``mj_model`` overrides the model built from ``spec`` (e.g. at other solver
  settings)."""
  model = mj_model if mj_model is not None else table.compile_model(spec)
  threads = episode.threads or os.cpu_count() or 1
  if controller.layout is not None:
    policy = numpy_network(controller.layout, controller.max_speed)
  else:
    jitted = jax.jit(jax.vmap(controller.act, in_axes=(0, None, 0)))
    policy = lambda p, t, a: np.asarray(jitted(p, jnp.float32(t), a))
  return CpuSimulator(model, np.asarray(spec.qpos_adr), controller, episode, threads, {}, policy)


def numpy_network(layout, max_speed: float):
  """networks.apply and the controller's output scaling, batched over robots, in numpy."""
  leg = np.asarray(layout.cell_leg)
  perm = np.asarray(layout.perm)
  n_cells = layout.n_cells

  def sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # = 1/(1+e^-x), without overflow

  def policy(net, t, angles):
    del t  # §3.3: the networks see only joint angles
    a = angles.astype(np.float32)
    x = np.arctan2(np.sin(a), np.cos(a))[:, leg]  # (N, C, J)
    inputs = x[:, perm].reshape(x.shape[0], n_cells, -1)  # (N, C, I), eq. (1) order
    pre = np.einsum('ncjhi,nci->ncjh', net.w1, inputs)
    h = sigmoid(net.s1 * (pre + net.b1))
    out = sigmoid(net.s2 * ((net.w2 * h).sum(-1) + net.b2))  # (N, C, J)
    legs = np.empty_like(out)
    legs[:, leg] = out
    return (max_speed * (2.0 * legs - 1.0)).reshape(out.shape[0], -1)

  return policy


def _batch(sim: CpuSimulator, n: int):
  import mujoco.batch

  if n not in sim.batches:
    sim.batches[n] = mujoco.batch.Batch(sim.model, n, sim.threads)
  return sim.batches[n]


class Trajectory(NamedTuple):
  """As mjx_rollout.Trajectory, in numpy, with a leading robot axis."""

  time: np.ndarray  # (N, T), as vmap makes it
  qpos: np.ndarray  # (N, T, nq)
  angles: np.ndarray  # (N, T, legs, joints)
  ctrl: np.ndarray  # (N, T, nu)
  outcome: Outcome


def evaluate(sim: CpuSimulator, genomes, steps: int | None = None, dqvel=None) -> Outcome:
  """(N, G) genomes → Outcome of N robots, each for ``steps`` (default episode.steps) steps,
  started with joint velocities ``qvel + dqvel`` ((N, nv); None: the model's start), the
  perturbed starts of mjx_rollout.from_starts."""
  return _episodes(sim, genomes, sim.episode.steps if steps is None else steps, 0, dqvel)[0]


def record(sim: CpuSimulator, genomes, every: int = 1, dqvel=None) -> Trajectory:
  """The episodes of ``genomes`` (N, G), sampled after every ``every``-th step as on MJX
  (mjx_rollout.record), with their outcome (as :func:`evaluate`'s; ``dqvel`` as there). A
  run trained on CPU MuJoCo is recorded on CPU MuJoCo: the two engines' float32 round-off
  sends chaotic episodes apart."""
  out, (qpos, ctrl) = _episodes(sim, genomes, sim.episode.steps, every, dqvel)
  time = np.arange(1, qpos.shape[1] + 1) * every * sim.episode.dt
  time = np.broadcast_to(time, qpos.shape[:2])
  return Trajectory(time, qpos, qpos[:, :, sim.qpos_adr], ctrl, out)


def _episodes(sim: CpuSimulator, genomes, steps: int, every: int = 0, dqvel=None):
  """(Outcome, samples): samples are (qpos (N, T, nq), ctrl (N, T, nu)) after every
  ``every``-th step when every > 0 (a diverged robot's: its last good state), else None.
  ``dqvel`` (N, nv): added to the start's joint velocities."""
  import mujoco.batch

  ep = sim.episode
  cpu = cpu_device()
  genomes = jax.device_put(jnp.asarray(genomes, jnp.float32), cpu)
  n = genomes.shape[0]
  params = jax.jit(jax.vmap(sim.controller.prepare))(genomes)
  if sim.controller.layout is not None:
    params = jax.tree.map(np.asarray, params)
  b = _batch(sim, n)
  b.reset()
  qpos, qvel, ctrl = b.bind('qpos'), b.bind('qvel'), b.bind('ctrl')
  if dqvel is not None:
    qvel += np.asarray(dqvel, np.float64).reshape(qvel.shape)
  bad = np.zeros(n, bool)
  warn0 = b.warning[..., 1].sum(-1).copy()  # (lastinfo, number) per warning type
  alive = np.arange(n)
  # Each robot's last good state, which the fitness sees (replaced, never written into).
  good = fitness.Observation(qpos.copy(), qvel.copy())
  score = ep.fitness.init(good)
  samples = None
  if every:
    samples = (
      np.zeros((n, steps // every, qpos.shape[1])),
      np.zeros((n, steps // every, ctrl.shape[1]), np.float32),
    )
  for k in range(steps):
    angles = qpos[:, sim.qpos_adr].astype(np.float32)
    ctrl[:] = sim.policy(params, k * ep.dt, angles)
    try:
      b.step(None if len(alive) == n else alive)
    except mujoco.batch.SimulationError as e:  # MuJoCo raised: those robots diverged
      bad[e.ids] = True
    warned = b.warning[..., 1].sum(-1) > warn0
    bad |= ~ep.healthy(qpos, qvel) | warned
    if bad[alive].any():
      # Frozen: a diverged robot is stepped no more; as on MJX its last good position is
      # kept (the failing step's is not used) and it is scored 0.
      alive = np.flatnonzero(~bad)
      if not alive.size:
        if every:  # all frozen: the rest of the recording is their last good state
          samples[0][:, k // every :] = good.qpos[:, None]
          samples[1][:, k // every :] = ctrl[:, None]
        break
    good = fitness.Observation(
      np.where(bad[:, None], good.qpos, qpos), np.where(bad[:, None], good.qvel, qvel)
    )
    score = ep.fitness.update(score, good)
    if every and (k + 1) % every == 0:
      samples[0][:, k // every] = good.qpos
      samples[1][:, k // every] = ctrl
  value = fitness.scored(ep.fitness.final(score, good), bad)
  return Outcome(np.asarray(value).astype(np.float32), bad, good.qpos[:, :2]), samples
