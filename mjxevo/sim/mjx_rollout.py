"""Episodes on MJX (§4.1): each genome drives one robot for ``episode.steps`` control steps.

The whole population is stepped in lockstep by ``vmap`` under one ``lax.scan``; nothing per
step leaves the scan. The :class:`~mjxevo.sim.episode.EpisodeSpec` says what an episode is:
after every step each robot's state is tested by its divergence rule
(``EpisodeSpec.healthy``: MJX never checks for divergence itself), and a robot that fails is
frozen at its last good state and scores 0 (§3.5, fitness.scored); its fitness object
(fitness.py, the same one CPU MuJoCo calls) is updated in the scan with the last good state.

The step is ``mjx.step`` with two corrections (:func:`physics_step`), each where mujoco-mjx
(4.1, the release mjxevo.sim accepts) differs from MuJoCo's C engine. (1) MJX's implicitfast
integrator keeps the velocity derivative of a force-limited actuator even when its force is
clamped, where the C engine drops it (a clamped force does not depend on velocity); the
servos saturate most of the time under random controllers, so MJX would damp them where the
C engine does not. (2) MJX orients the tangents of a capsule–plane contact by a fixed frame
when the capsule is within 30° of vertical, the C engine along the capsule axis' projection;
pyramidal friction cones would point differently on every standing foot. Corrected, a float64
step is the C engine's ``mj_step`` up to round-off (tests/test_backends.py checks it; how far
the two engines agree, before and after: benchmarks/NOTES.md §1). The private MJX modules
below and the stages :func:`forward` inlines are mujoco-mjx 4.1's; mjxevo.sim refuses
another minor release at import.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

# Private MJX pieces reused by forward and physics_step, so that they differ from
# mjx.forward and mjx.step only in what they correct (checked against the C engine in
# tests/test_backends.py).
from mujoco.mjx._src import collision_driver as _mjx_collision
from mujoco.mjx._src import constraint as _mjx_constraint
from mujoco.mjx._src import derivative as _mjx_derivative
from mujoco.mjx._src import forward as _mjx_forward
from mujoco.mjx._src import passive as _mjx_passive
from mujoco.mjx._src import sensor as _mjx_sensor
from mujoco.mjx._src import smooth as _mjx_smooth
from mujoco.mjx._src import solver as _mjx_solver
from mujoco.mjx._src import support as _mjx_support

from mjxevo import fitness
from mjxevo.controllers import Controller
from mjxevo.robots import table
from mjxevo.sim import deterministic as _deterministic
from mjxevo.sim import solver as _solver
from mjxevo.sim import walls as _walls
from mjxevo.sim.episode import EpisodeSpec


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


# As ints: a jax array compared with a pybind enum is a scalar False, not elementwise.
_PLANE, _CAPSULE = int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_EULER = int(mujoco.mjtIntegrator.mjINT_EULER)
_IMPLICITFAST = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)


def solvers(linesearch: str = 'exact', linsolve: str = 'auto'):
  """(constraint solve (m, d) -> d, spd_solve method of the implicit integrator, spd_solve
  method of the unconstrained acceleration M⁻¹·qfrc_smooth or None for MJX's factor_m and
  solve_m) of ``linesearch``/``linsolve`` (EpisodeSpec's): sim/solver.py's, or MJX's own
  with its Cholesky; ValueError (one line) for an unknown ``linesearch``.

  The block eliminations also replace the step's last library Cholesky (MJX's, in
  fwd_position/fwd_acceleration); 'elimination' and 'cholesky' leave it to MJX, so their
  results stay bitwise those of the runs saved with them, which resume. 'auto': block4 on a
  GPU, the fastest step there for the paper's 2,000 robots, elimination elsewhere, where the
  blocks compile and run slower (benchmarks/NOTES.md §2e). The methods differ by round-off
  only, as any two backends do."""
  if linsolve == 'auto':
    linsolve = 'block4' if jax.default_backend() == 'gpu' else 'elimination'
  if linesearch == 'exact':
    mass = linsolve if linsolve.startswith('block') else None
    return functools.partial(_solver.solve, linsolve=linsolve), linsolve, mass
  if linesearch == 'mjx':
    return _mjx_solver.solve, 'cholesky', None
  raise ValueError(f"sim.linesearch={linesearch!r}: allowed 'mjx', 'exact'")


def collider(mj_model, broadphase: str = 'mjx'):
  """The collision of ``broadphase`` (EpisodeSpec's), (m, d) -> d: None (MJX's own) for
  'mjx', and for 'walls' on ground without walls, where it changes nothing; sim/walls.py's
  for a model with walls. ValueError (one line) for another value."""
  if broadphase == 'walls':
    return _walls.make_collide(mj_model)
  if broadphase == 'mjx':
    return None
  raise ValueError(f"sim.broadphase={broadphase!r}: allowed 'walls', 'mjx'")


def make_step(
  mj_model,
  linesearch: str = 'exact',
  linsolve: str = 'auto',
  broadphase: str = 'mjx',
  deterministic: bool = False,
):
  """The step (m, d) -> d of ``mj_model``: physics_step where it corrects mjx.step
  (capsule–plane contact frames; implicitfast with force-limited actuators) or where
  sim/solver.py or sim/walls.py replace MJX's pieces, else mjx.step itself.

  ``linesearch='exact'``: the constraint solve of sim/solver.py (exact line search, the
  Newton loop unrolled) instead of MJX's; the model must allow it (solver.supports).
  ``broadphase='walls'``: the wall collision of sim/walls.py (:func:`collider`).
  ``deterministic``: the tree sums in a fixed order (sim/deterministic.py: no float
  scatter-add, so a GPU repeats the step bit for bit; always physics_step). Raises
  ValueError (one line) for a model the corrected step does not support (an integrator other
  than implicitfast or Euler, or solver.supports' reasons).
  """
  frames = has_plane_capsule(mj_model)
  integrator = int(mj_model.opt.integrator)
  limited = np.asarray(mj_model.actuator_forcelimited, bool)
  clamp = integrator == _IMPLICITFAST and limited.any()
  solve, spd, mass = solvers(linesearch, linsolve)
  collide = collider(mj_model, broadphase)
  if linesearch == 'exact':
    why = _solver.supports(mj_model)
    if why:
      raise ValueError(why)
  elif not (frames or clamp or collide or deterministic):
    return mjx.step
  if integrator not in (_IMPLICITFAST, _EULER):
    raise ValueError(
      f'integrator {mujoco.mjtIntegrator(integrator).name}: physics_step '
      'supports implicitfast and Euler (sim.integrator)'
    )
  lo, hi = (np.where(limited, mj_model.actuator_forcerange[:, i], np.nan) for i in (0, 1))
  smooth = _deterministic.smooth if deterministic else None

  def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    return physics_step(m, d, lo, hi, solve, spd, collide, mass, smooth)

  return step


def has_plane_capsule(mj_model) -> bool:
  """Whether any plane and capsule geom may collide (contype/conaffinity)."""
  t, ct, ca = mj_model.geom_type, mj_model.geom_contype, mj_model.geom_conaffinity
  plane, cap = t == _PLANE, t == _CAPSULE
  meet = ((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])) != 0
  return bool(np.any(meet[np.ix_(plane, cap)]))


def plane_capsule_frames(m: mjx.Model, d: mjx.Data) -> mjx.Data:
  """Capsule–plane contact frames as the C engine makes them.

  mjc_PlaneCapsule (engine_collision_primitive.c) passes the capsule axis as the tangent
  hint and mju_makeFrame projects it on the plane, however short the projection; MJX's
  plane_capsule (mjx/_src/collision_primitive.py) falls back to the fixed frame of the
  normal when the projection is shorter than 0.5, i.e. for a capsule within 30° of
  vertical, which a standing leg always is. The pyramidal cone's edges lie along the
  tangents, so uncorrected the two engines give every standing foot different friction.
  Only the tangents change; the normal, points and depths of both engines are the same.
  """
  c = d._impl.contact
  if c.geom.shape[0] == 0:
    return d
  types = jnp.asarray(m.geom_type)[c.geom]
  mask = (types[:, 0] == _PLANE) & (types[:, 1] == _CAPSULE)
  n = c.frame[:, 0]
  axis = d.geom_xmat[c.geom[:, 1], :, 2]
  t = axis - n * jnp.sum(n * axis, -1, keepdims=True)
  norm = jnp.linalg.norm(t, axis=-1, keepdims=True)
  # An exactly vertical capsule has no projection (the C engine then takes (1, 0, 0));
  # MJX's fixed frame is kept there: a set of measure zero, and no division by ~0.
  ok = mask & (norm[:, 0] > 1e-6)
  t = t / jnp.where(norm > 1e-6, norm, 1.0)
  frame = jnp.stack([n, t, jnp.cross(n, t)], axis=1)
  frame = jnp.where(ok[:, None, None], frame, c.frame)
  return d.tree_replace({'_impl.contact': c.replace(frame=frame)})


def forward(
  m: mjx.Model,
  d: mjx.Data,
  solve=None,
  collide=None,
  mass: str | None = None,
  smooth=None,
) -> mjx.Data:
  """mjx.forward (mjx/_src/forward.py, its fwd_position inlined) with the C engine's
  capsule–plane contact frames set between collision and the constraint rows.

  ``solve``: the constraint solver, (m, d) -> d (default MJX's; sim/solver.solve).
  ``collide``: the collision, (m, d) -> d (default MJX's; sim/walls.make_collide).
  ``mass``: None for MJX's Cholesky of M (factor_m, then solve_m in fwd_acceleration),
  else the solver.spd_solve method that gives qacc_smooth instead (no qLD is made: only
  MJX's CG solver and Euler with damping read it, and those factor M themselves or are
  not used with sim.linesearch=exact).
  ``smooth``: MJX's ``smooth`` module (default) or one of the same functions, e.g.
  sim/deterministic.smooth, whose tree sums run in a fixed order.
  """
  sm = smooth or _mjx_smooth
  d = sm.kinematics(m, d)
  d = sm.com_pos(m, d)
  d = sm.camlight(m, d)
  d = sm.tendon(m, d)
  d = sm.crb(m, d)
  d = sm.tendon_armature(m, d)
  if mass is None:
    d = sm.factor_m(m, d)
  d = (collide or _mjx_collision.collision)(m, d)
  d = plane_capsule_frames(m, d)
  d = _mjx_constraint.make_constraint(m, d)
  d = sm.transmission(m, d)
  d = _mjx_sensor.sensor_pos(m, d)
  d = fwd_velocity(m, d, sm)
  d = _mjx_sensor.sensor_vel(m, d)
  d = _mjx_forward.fwd_actuation(m, d)
  if mass is None:
    d = _mjx_forward.fwd_acceleration(m, d)
  else:  # fwd_acceleration's sum of forces, its solve by spd_solve
    qfrc_smooth = (
      d.qfrc_passive
      - d.qfrc_bias
      + d.qfrc_actuator
      + d.qfrc_applied
      + _mjx_support.xfrc_accumulate(m, d)
    )
    d = d.replace(
      qfrc_smooth=qfrc_smooth, qacc_smooth=_solver.spd_solve(_dense_m(m, d), qfrc_smooth, mass)
    )
  if d._impl.efc_J.size == 0:
    return d.replace(qacc=d.qacc_smooth)
  d = (solve or _mjx_solver.solve)(m, d)
  return _mjx_sensor.sensor_acc(m, d)


def fwd_velocity(m: mjx.Model, d: mjx.Data, smooth=None) -> mjx.Data:
  """MJX's fwd_velocity (mjx/_src/forward.py), its inputs to the Newton–Euler forces
  materialised first.

  Without the barrier XLA fuses com_vel's tree sums and the rebuilt cinert into rne's
  per-body force products (inert_mul, motion_cross_force), one kernel that re-evaluates
  them for each element of its (robots, bodies, 6) output; with it they are separate
  kernels, faster on a GPU (benchmarks/NOTES.md §2g). The barrier is an identity: the same
  arithmetic (bitwise the same fitness on the CPU; test_fwd_velocity_is_mjx_s).
  ``smooth``: as in :func:`forward`.
  """
  sm = smooth or _mjx_smooth
  d = d.tree_replace(
    {
      '_impl.actuator_velocity': d._impl.actuator_moment @ d.qvel,
      '_impl.ten_velocity': d._impl.ten_J @ d.qvel,
    }
  )
  d = sm.com_vel(m, d)
  d = _mjx_passive.passive(m, d)
  cvel, cdof_dot, cinert = jax.lax.optimization_barrier((d.cvel, d.cdof_dot, d._impl.cinert))
  d = d.tree_replace({'cvel': cvel, 'cdof_dot': cdof_dot, '_impl.cinert': cinert})
  d = sm.rne(m, d)
  return sm.tendon_bias(m, d)


def _dense_m(m: mjx.Model, d: mjx.Data) -> jax.Array:
  return _mjx_support.full_m(m, d) if _mjx_support.is_sparse(m) else d._impl.M


def physics_step(
  m: mjx.Model,
  d: mjx.Data,
  force_lo,
  force_hi,
  solve=None,
  linsolve: str = 'cholesky',
  collide=None,
  mass: str | None = None,
  smooth=None,
) -> mjx.Data:
  """mjx.step as MuJoCo's C engine steps: :func:`forward` (its contact frames, ``solve``
  its constraint solver), and implicitfast as in mjd_actuator_vel (its matrix solved by
  solver.spd_solve's ``linsolve``).

  A clamped actuator force (at or beyond its forcerange; NaN bounds: not limited) has no
  velocity derivative, so its row of the actuator moment is left out of qDeriv.
  ``collide``, ``mass``, ``smooth``: as in :func:`forward`.
  """
  d = forward(m, d, solve, collide, mass, smooth)
  if int(m.opt.integrator) == _EULER:
    return _mjx_forward.euler(m, d)
  f = d.actuator_force
  clamped = (f <= force_lo) | (f >= force_hi)  # False where the bounds are NaN
  moment = d._impl.actuator_moment
  free = d.tree_replace({'_impl.actuator_moment': jnp.where(clamped[:, None], 0.0, moment)})
  qderiv = _mjx_derivative.deriv_smooth_vel(m, free)
  qacc = _solver.spd_solve(
    _dense_m(m, d) - m.opt.timestep * qderiv, d.qfrc_smooth + d.qfrc_constraint, linsolve
  )
  return _mjx_forward._advance(m, d, d.act_dot, qacc)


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


def episode(sim: Simulator, genome: jax.Array) -> Outcome:
  """The Outcome of one genome's episode (§4.1: ``sim.episode.steps`` control steps from
  ``sim.data0``); vmap it over a population."""
  params = sim.controller.prepare(genome)
  step = _episode_step(sim, params)

  def body(carry, k):
    carry, _ = step(carry, k)
    return carry, None

  carry, _ = _scan(sim, body, _start(sim, sim.data0))
  return _outcome(sim, *carry)


def evaluate(sim: Simulator, genomes: jax.Array) -> Outcome:
  """(N, G) genomes → Outcome of N robots stepped in lockstep (vmapped :func:`episode`)."""
  if sim.batch_data0 is not None:
    sim = sim._replace(data0=sim.batch_data0(genomes.shape[0]))
  return jax.vmap(lambda g: episode(sim, g))(genomes)


def record(sim: Simulator, genomes: jax.Array, lane, record_every: int = 1) -> Trajectory:
  """The episode of lane ``lane`` of the batch ``genomes`` (N, G), with its trajectory (for
  gait analysis, plots and video), sampled after every ``record_every``-th step.

  Why a whole batch for one robot: XLA compiles the episode for a batch size, and its
  float32 round-off differs between batch sizes and between lanes of one batch (vectorized
  and remainder code paths); episodes are chaotic and contacts amplify the difference.
  Stepped in the batch it was scored in, at its lane, a robot repeats that episode bit for
  bit; alone it may walk elsewhere. So the batch is stepped as in :func:`evaluate` (one scan
  of the vmapped step, unrolled alike) and only the lane's pose and commands leave the scan.
  ``lane`` may be traced: one compile per batch size serves every lane. The outcome is of
  the whole episode, also when ``record_every`` does not divide it.
  """
  params = jax.vmap(sim.controller.prepare)(genomes)
  step = jax.vmap(lambda p, carry, k: _episode_step(sim, p)(carry, k), in_axes=(0, 0, None))

  def body(carry, k):
    carry, ctrl = step(params, carry, k)
    return carry, (carry[0].qpos[lane], ctrl[lane])

  n = genomes.shape[0]
  init = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), _start(sim, sim.data0))
  carry, (qpos, ctrl) = _scan(sim, body, init)
  # The outcome as evaluate computes it, under the vmap, then the lane's.
  out = jax.tree.map(lambda x: x[lane], jax.vmap(lambda *c: _outcome(sim, *c))(*carry))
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
  params = jax.vmap(sim.controller.prepare)(genomes)
  step = jax.vmap(lambda p, carry, k: _episode_step(sim, p)(carry, k), in_axes=(0, 0, None))
  n = genomes.shape[0]
  d0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), sim.data0)
  d0 = d0.replace(qvel=d0.qvel + dqvel.astype(d0.qvel.dtype))

  def body(carry, k):
    carry, ctrl = step(params, carry, k)
    return carry, (carry[0].qpos[keep], ctrl[keep])

  carry, (qpos, ctrl) = _scan(sim, body, jax.vmap(lambda d: _start(sim, d))(d0))
  out = jax.vmap(lambda *c: _outcome(sim, *c))(*carry)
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
