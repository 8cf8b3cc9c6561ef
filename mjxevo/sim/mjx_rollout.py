"""Episodes on MJX (§4.1): each genome drives one robot for ``episode.steps`` control steps.

The whole population is stepped in lockstep by ``vmap`` under one ``lax.scan``; nothing per
step leaves the scan. The :class:`~mjxevo.sim.episode.EpisodeSpec` says what an episode is:
after every step each robot's state is tested by its divergence rule
(``EpisodeSpec.healthy``: MJX never checks for divergence itself), and a robot that fails is
frozen at its last good state and scores 0 (§3.5, fitness.scored); its fitness object
(fitness.py, the same one CPU MuJoCo calls) is updated in the scan with the last good state.

The step is mjx_step.py's: ``mjx.step`` with two corrections of MJX where it differs from
MuJoCo's C engine, and sim/solver.py's and sim/walls.py's pieces where chosen.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjxevo import fitness
from mjxevo.controllers import Controller
from mjxevo.robots import table
from mjxevo.sim import deterministic as _deterministic
from mjxevo.sim.episode import EpisodeSpec
from mjxevo.sim.mjx_step import make_step


class Outcome(NamedTuple):
  """What an episode gives a strategy (§3.5): the score, and where the robot ended."""

  fitness: jax.Array  # (N,): the EpisodeSpec's fitness; 0 for a diverged robot
  diverged: jax.Array  # (N,) bool: failed EpisodeSpec.healthy at some step
  final_xy: jax.Array  # (N, 2): the body's (x, y) at its last good state


class Trajectory(NamedTuple):
  """One recorded episode, sampled every ``record_every`` steps."""

  time: jax.Array  # (T,)
  qpos: jax.Array  # (T, nq): body pose (0..6) and joint angles
  angles: jax.Array  # (T, legs, joints), unwrapped
  ctrl: jax.Array  # (T, nu)
  outcome: Outcome


class Simulator(NamedTuple):
  """What an evaluator needs, built once: static model, initial state, step and episode.

  Closed over by the jitted evaluation (never its argument): every field is a constant of
  the compiled program. ``_replace`` makes a variant (another step, another episode).
  """

  model: mjx.Model
  data0: mjx.Data  # the initial state: qpos0 at rest, as mjx.make_data makes it
  qpos_adr: np.ndarray  # (legs, joints): the joint angles' qpos addresses
  controller: Controller
  episode: EpisodeSpec
  step: object  # (model, data) -> data: physics_step or mjx.step
  # n -> the initial state of a batch of n robots, where it depends on n (MuJoCo Warp's
  # contacts are allocated for the whole batch); None: data0 serves every batch.
  batch_data0: object = None


def make_simulator(
  episode: EpisodeSpec, spec: table.RobotSpec, controller: Controller, mj_model=None, device=None
) -> Simulator:
  """The MJX simulator of the robot ``spec`` driven by ``controller`` for ``episode``.

  ``mj_model`` overrides the model compiled from ``spec`` (e.g. other solver settings).
  ``device``: where the model and initial state are made (default: MJX's choice,
  ``jax.devices()[0]``). In a run of several processes that is process 0's device, which
  the others cannot write, so train.make_experiment passes this process's own; the model
  and initial state are constants of the compiled step, so where they are made does not
  change results (tests/test_distributed.py compares two processes with one).

  ``episode.deterministic`` ('auto': on a GPU) makes the step sum the kinematic tree in a
  fixed order (sim/deterministic.py), so that a GPU repeats it bit for bit.
  ``episode.impl='warp'``: MuJoCo Warp's step (:func:`make_warp_simulator`).
  """
  mj_model = table.compile_model(spec) if mj_model is None else mj_model
  fixed = _deterministic.resolve(
    episode.deterministic, device.platform if device is not None else None
  )
  if episode.impl == 'warp':
    return make_warp_simulator(episode, spec, controller, mj_model, device, fixed)
  model = mjx.put_model(mj_model, device=device)
  # The model at rest (qpos0), its derived quantities not computed: the step reads only
  # _STATE and recomputes the rest, so a forward pass here would change no result.
  data0 = mjx.make_data(model, device=device)
  step = make_step(mj_model, episode.linesearch, episode.linsolve, episode.broadphase, fixed)
  return Simulator(model, data0, spec.qpos_adr, controller, episode, step)


WARP_MISSING = (
  'sim.backend=warp needs the warp-lang package (MuJoCo Warp, vendored in mujoco-mjx), '
  'which is not importable here: pip install warp-lang on a CUDA machine, or use '
  'sim.backend=mjx'
)


def make_warp_simulator(
  episode: EpisodeSpec, spec: table.RobotSpec, controller: Controller, mj_model, device, fixed
) -> Simulator:
  """The simulator of ``sim.backend=warp``: MuJoCo Warp's step (``mjx.put_model(m,
  impl='warp')``, ``mjx.step``) on the same robot, controller and episode.

  MuJoCo Warp is its own engine, nearer the C engine than MJX: mjxevo's corrections of MJX
  (capsule–plane frames, clamped actuators), its exact line search and its wall broad
  phase do not apply, so ``episode.linesearch``, ``linsolve`` and ``broadphase`` are not
  read; the solver settings are the model's (``sim.iterations`` …). ``fixed``: MuJoCo
  Warp's own determinism (``opt.deterministic``: sorted contacts, canonical constraint
  rows, order-invariant atomics). Its per-step warning that the solver reached its
  iteration cap is switched off (the cap is the setting, as for MJX). Its contacts are
  allocated for the whole batch, so the initial state is made per batch size
  (``batch_data0``), with room for as many contacts and constraint rows per robot as MJX
  allots. ConfigError (one line, :data:`WARP_MISSING`) if warp-lang cannot be imported.
  """
  from mujoco.mjx import warp as mjxw

  from mjxevo.errors import ConfigError

  if not mjxw.WARP_INSTALLED:
    raise ConfigError(WARP_MISSING)
  # MJX's slots, per robot: contacts and constraint rows.
  shape = mjx.make_data(mj_model, impl='jax')._impl
  ncon, njmax = int(shape.contact.geom.shape[0]), max(int(shape.efc_J.shape[0]), 1)
  types = mjxw.mjwp_types
  model = mjx.put_model(mj_model, device=device, impl='warp')
  opt = model.opt._impl
  model = model.tree_replace(
    {
      'opt._impl.warn_overflow': int(opt.warn_overflow) & ~int(types.OverflowType.ITERATIONS),
      'opt._impl.deterministic': int(
        types.DeterminismType.ALL if fixed else types.DeterminismType.NONE
      ),
    }
  )

  def batch_data0(n: int) -> mjx.Data:
    return mjx.make_data(
      mj_model, device=device, impl='warp', naconmax=max(n * ncon, 1), njmax=njmax
    )

  return Simulator(model, batch_data0(1), spec.qpos_adr, controller, episode, mjx.step, batch_data0)


# The state mjx.step reads (besides ctrl and the model): all else it recomputes.
_STATE = ('qpos', 'qvel', 'act', 'qacc_warmstart', 'time')


def _select(bad, a: mjx.Data, b: mjx.Data) -> mjx.Data:
  """b's state where bad, else a's; only the fields of _STATE (all mjx.step reads)."""
  return a.replace(**{f: jnp.where(bad, getattr(b, f), getattr(a, f)) for f in _STATE})


def _observe(d: mjx.Data) -> fitness.Observation:
  return fitness.Observation(d.qpos, d.qvel)


def _start(sim: Simulator, d0: mjx.Data):
  """The scan's carry at the start of one robot's episode from ``d0``: (state, fitness
  state, diverged)."""
  return d0, sim.episode.fitness.init(_observe(d0)), jnp.bool_(False)


def _episode_step(sim: Simulator, params):
  """One control step of one robot: act, step, test (EpisodeSpec.healthy), freeze, update
  the fitness with the last good state. (carry, k) -> (carry, ctrl); carry as :func:`_start`.

  A diverged robot keeps its last good state in the carry, but is stepped from the initial
  state instead (a benign, converging solve, while re-stepping the failing state would keep
  the batch's solver loops at their iteration limit), and its result is discarded.
  """
  ep = sim.episode

  def step(carry, k):
    d, score, bad = carry
    angles = d.qpos[sim.qpos_adr]
    ctrl = sim.controller.act(params, k * ep.dt, angles)
    new = sim.step(sim.model, _select(bad, d, sim.data0).replace(ctrl=ctrl))
    bad = bad | ~ep.healthy(new.qpos, new.qvel)
    d = _select(bad, new, d)
    score = ep.fitness.update(score, _observe(d))
    return (d, score, bad), ctrl

  return step


def _outcome(sim: Simulator, d, score, bad) -> Outcome:
  """One robot's Outcome from its carry at the end of the episode."""
  value = sim.episode.fitness.final(score, _observe(d))
  return Outcome(fitness.scored(value, bad), bad, d.qpos[:2])


def _scan(sim: Simulator, body, init):
  return jax.lax.scan(body, init, jnp.arange(sim.episode.steps), unroll=sim.episode.unroll)


def _broadcast(tree, n: int):
  return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), tree)


def _lockstep(sim: Simulator, genomes: jax.Array, sample, init=None):
  """The robots of ``genomes`` (N, G) stepped in lockstep from the carry ``init`` (as
  :func:`_start`, every leaf with a leading N axis; default: each robot's start from
  ``sim.data0``): one scan of the vmapped step. Returns
  (the last carry, the scan's stack of ``sample(carry, ctrl)`` after each step).

  Every evaluation, recording and start of the study steps its batch so: the step is traced
  once, batched as it is traced. (A vmap of the scan instead traced the step and then
  batched its 5,200 equations three times, to find which carry the batch reaches: 2.5× the
  trace for the same numbers; benchmarks/NOTES.md §11e.)
  """
  if init is None:
    init = _broadcast(_start(sim, sim.data0), genomes.shape[0])
  params = jax.vmap(sim.controller.prepare)(genomes)
  step = jax.vmap(lambda p, carry, k: _episode_step(sim, p)(carry, k), in_axes=(0, 0, None))

  def body(carry, k):
    carry, ctrl = step(params, carry, k)
    return carry, sample(carry, ctrl)

  return _scan(sim, body, init)


def _outcomes(sim: Simulator, carry) -> Outcome:
  return jax.vmap(lambda *c: _outcome(sim, *c))(*carry)


def episode(sim: Simulator, genome: jax.Array) -> Outcome:
  """The Outcome of one genome's episode (§4.1: ``sim.episode.steps`` control steps from
  ``sim.data0``); :func:`evaluate` steps a population."""
  params = sim.controller.prepare(genome)
  step = _episode_step(sim, params)

  def body(carry, k):
    carry, _ = step(carry, k)
    return carry, None

  carry, _ = _scan(sim, body, _start(sim, sim.data0))
  return _outcome(sim, *carry)


def evaluate(sim: Simulator, genomes: jax.Array) -> Outcome:
  """(N, G) genomes → Outcome of N robots stepped in lockstep from ``sim.data0``
  (:func:`_lockstep`); each robot's numbers are those of its :func:`episode` under a vmap.
  MuJoCo Warp's initial state is allocated for the whole batch (``batch_data0``): its
  episodes are vmapped as they are."""
  if sim.batch_data0 is not None:
    sim = sim._replace(data0=sim.batch_data0(genomes.shape[0]))
    return jax.vmap(lambda g: episode(sim, g))(genomes)
  carry, _ = _lockstep(sim, genomes, lambda carry, ctrl: None)
  return _outcomes(sim, carry)


def record(sim: Simulator, genomes: jax.Array, lane, record_every: int = 1) -> Trajectory:
  """The episode of lane ``lane`` of the batch ``genomes`` (N, G), with its trajectory (for
  gait analysis, plots and video), sampled after every ``record_every``-th step.

  Why a whole batch for one robot: XLA compiles the episode for a batch size, and its
  float32 round-off differs between batch sizes and between lanes of one batch (vectorized
  and remainder code paths); episodes are chaotic and contacts amplify the difference.
  Stepped in the batch it was scored in, at its lane, a robot repeats that episode bit for
  bit; alone it may walk elsewhere. So the batch is stepped as :func:`evaluate` steps it
  (:func:`_lockstep`, unrolled alike) and only the lane's pose and commands leave the scan.
  ``lane`` may be traced: one compile per batch size serves every lane. The outcome is of
  the whole episode, also when ``record_every`` does not divide it.
  """
  carry, (qpos, ctrl) = _lockstep(
    sim, genomes, lambda carry, ctrl: (carry[0].qpos[lane], ctrl[lane])
  )
  out = jax.tree.map(lambda x: x[lane], _outcomes(sim, carry))
  t = jnp.arange(1, qpos.shape[0] + 1) * sim.episode.dt
  return thin(Trajectory(t, qpos, qpos[:, sim.qpos_adr], ctrl, out), record_every)


def from_starts(
  sim: Simulator, genomes: jax.Array, dqvel: jax.Array, keep: jax.Array, record_every: int = 1
) -> Trajectory:
  """N robots (genomes (N, G)) started from ``data0`` with joint velocities ``qvel + dqvel``
  ((N, nv)), stepped in lockstep as :func:`evaluate` steps them; the outcome of every robot,
  and the trajectories of the lanes ``keep`` (K,) sampled after every ``record_every``-th
  step (Trajectory fields with a leading K axis; ``outcome`` is of all N).

  The robust champion fitness of the study (study_robust.py): a float32 episode is chaotic, so a
  champion's saved score is one draw; its median over starts 1e-6 apart says what the
  controller does, whatever batch, lane or backend it runs in. Only ``qvel`` differs
  between the starts: mjx.step recomputes every derived quantity from the state.
  """
  d0 = _broadcast(sim.data0, genomes.shape[0])
  d0 = d0.replace(qvel=d0.qvel + dqvel.astype(d0.qvel.dtype))
  carry, (qpos, ctrl) = _lockstep(
    sim,
    genomes,
    lambda carry, ctrl: (carry[0].qpos[keep], ctrl[keep]),
    jax.vmap(lambda d: _start(sim, d))(d0),
  )
  out = _outcomes(sim, carry)
  t = jnp.arange(1, qpos.shape[0] + 1) * sim.episode.dt
  qpos, ctrl = jnp.swapaxes(qpos, 0, 1), jnp.swapaxes(ctrl, 0, 1)  # (K, T, ·)
  traj = Trajectory(t, qpos, qpos[:, :, sim.qpos_adr], ctrl, out)
  kept = slice(record_every - 1, None, record_every)
  return traj._replace(
    time=t[kept], qpos=qpos[:, kept], angles=traj.angles[:, kept], ctrl=ctrl[:, kept]
  )


def thin(traj: Trajectory, every: int) -> Trajectory:
  """The samples after every ``every``-th step of an every-step trajectory (jax or numpy
  arrays); the outcome is the whole episode's. The times are those the thinned record
  computes: step k's is k · dt in float32 either way."""
  kept = slice(every - 1, None, every)
  return traj._replace(
    time=traj.time[kept], qpos=traj.qpos[kept], angles=traj.angles[kept], ctrl=traj.ctrl[kept]
  )
