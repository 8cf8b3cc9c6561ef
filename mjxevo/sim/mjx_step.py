"""One MJX step of the table robots as MuJoCo's C engine steps (§3.1's physics): mjx.step,
corrected, with mjxevo's constraint solve (sim/solver.py) and wall collision (sim/walls.py)
where chosen. sim/mjx_rollout.py runs episodes of it.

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

from mjxevo.sim import deterministic as _deterministic
from mjxevo.sim import solver as _solver
from mjxevo.sim import walls as _walls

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
