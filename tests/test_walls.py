"""sim/walls.py against MJX's own collision (collision_driver.collision) on the §4.3 bumps.

States are sampled near the walls (across and along them, at segment joints and at the
rings' corners, upright or tumbled, legs anywhere, torso down on a wall); the contacts
within margin must be MJX's, pair for pair, and the layout make_data's. In float64 they agree
to round-off; in float32 MJX's box–box manifold may repeat one of its clipped points or
another at round-off-level ties (the same points, other duplicates), and a capsule–box
normal near an edge moves by ~1e-4, since the two programs fuse and round differently.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import collision_driver, smooth

from mjxevo import cli, config
from mjxevo.robots import table
from mjxevo.sim import mjx_step, walls

# The shipped robots and the bumps of configs/ (robot/*.yaml, terrain/bumps.yaml), not copies.
ROBOTS = {r: cli.compose([f'robot={r}']).robot for r in ('quadruped', 'hexapod', 'universal')}
BUMPS = cli.compose(['experiment=bumps']).terrain


def model(robot='quadruped', foot='capsule', terrain=BUMPS):
  cfg = dataclasses.replace(ROBOTS[robot], foot=foot)
  return table.compile_model(table.build(cfg, terrain))


def states(m, n: int, seed: int = 0) -> np.ndarray:
  """qpos of n robots placed about the walls of a random ring and side."""
  rng = np.random.default_rng(seed)
  t = BUMPS
  d = t.bump_first + t.bump_spacing * rng.integers(0, t.bump_count, n)
  half = d + t.bump_width / 2
  seg = 2 * half / np.ceil(2 * half / table.BUMP_SEGMENT)
  where = rng.integers(0, 3, n)  # anywhere along, at a segment joint, at a corner
  along = rng.uniform(-half - 0.5, half + 0.5)
  joint = -half + np.round(rng.uniform(0, 1, n) * 2 * half / seg) * seg
  along = np.where(where == 1, joint + rng.uniform(-0.4, 0.4, n), along)
  along = np.where(where == 2, rng.choice([-1, 1], n) * (d + rng.uniform(-0.8, 0.8, n)), along)
  across = rng.choice([-1, 1], n) * (d + rng.uniform(-0.9, 0.9, n))
  x_wall = rng.integers(0, 2, n) == 0
  q = np.zeros((n, m.nq))
  q[:, 0] = np.where(x_wall, across, along)
  q[:, 1] = np.where(x_wall, along, across)
  q[:, 2] = rng.uniform(0.0, 0.7, n)
  tumbled = rng.normal(size=(n, 4))
  yaw = rng.uniform(0, 2 * np.pi, n)
  upright = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
  quat = np.where((rng.uniform(size=n) < 0.5)[:, None], tumbled, upright)
  q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
  q[:, 7:] = rng.uniform(-np.pi, np.pi, (n, m.nq - 7))
  return q


def both_contacts(m, qpos: np.ndarray):
  """(MJX's, walls.py's) Contact of every state, in numpy: one compile for both."""
  mx = mjx.put_model(m)
  d0 = mjx.make_data(mx)
  collide = walls.make_collide(m)

  def one(q):
    d = smooth.kinematics(mx, d0.replace(qpos=q))
    return collision_driver.collision(mx, d)._impl.contact, collide(mx, d)._impl.contact

  out = jax.jit(jax.vmap(one))(jnp.asarray(qpos, d0.qpos.dtype))
  return jax.tree.map(np.asarray, out), d0._impl.contact


def _active(c, i):
  k = np.flatnonzero(c.dist[i] < c.includemargin[i])
  return [(tuple(c.geom[i, j]), c.dist[i, j], c.pos[i, j], c.frame[i, j]) for j in k]


def _close(a, b, tol):
  return (
    a[0] == b[0]
    and abs(a[1] - b[1]) < tol
    and np.abs(a[2] - b[2]).max() < tol
    and np.abs(a[3] - b[3]).max() < tol
  )


def _one_to_one(a, b, tol) -> bool:
  free = list(range(len(b)))
  for x in a:
    k = next((k for k in free if _close(x, b[k], tol)), None)
    if k is None:
      return False
    free.remove(k)
  return not free


def _same_points(a, b, tol) -> bool:
  return all(any(_close(x, y, tol) for y in b) for x in a) and all(
    any(_close(x, y, tol) for x in a) for y in b
  )


def _assert_layout(mine, theirs, allocated):
  """Every field's shape and dtype as MJX's collision leaves it and make_data allocates it."""
  layout = lambda c, lead: jax.tree.map(lambda x: (x.shape[lead:], x.dtype), c)
  assert layout(mine, 1) == layout(theirs, 1) == layout(allocated, 0)
  # dim and efc_address are static (numpy) fields: make_data's, never rewritten.
  assert np.array_equal(mine.dim, allocated.dim)
  assert np.array_equal(mine.efc_address, allocated.efc_address)


def _agreement(m, n, tol, seed=0):
  """(states, exact matches, same points with other duplicates, most contacts active)."""
  (theirs, mine), allocated = both_contacts(m, states(m, n, seed))
  _assert_layout(mine, theirs, allocated)
  exact = dup = most = 0
  for i in range(n):
    a, b = _active(theirs, i), _active(mine, i)
    most = max(most, len(a))
    if _one_to_one(a, b, tol):
      exact += 1
    else:
      assert _same_points(a, b, tol), (i, a, b)
      dup += 1
  return exact, dup, most


@pytest.mark.parametrize('robot, foot', [(r, f) for r in ROBOTS for f in ('capsule', 'sphere')])
def test_four_candidates_per_geom_for_the_shipped_robots(robot, foot):
  """The proof's count (make_collide): 2 segments of a wall at x = ±d, 2 of one at y = ±d."""
  m = model(robot, foot)
  p = walls.plan(m)
  for key, g in p.groups.items():
    assert [o.count for o in g.orientations] == [2, 2]
    n_pairs = len(collision_driver._geom_groups(m)[key])
    assert n_pairs == len(g.robot) * len(walls.wall_geoms(m))
  robot_geoms = {int(g) for g in np.flatnonzero(m.geom_bodyid > 0)}
  assert {int(g) for gr in p.groups.values() for g in gr.robot} == robot_geoms


def test_flat_ground_keeps_mjx_collision():
  m = model(terrain=config.TerrainConfig())
  assert walls.make_collide(m) is None and mjx_step.collider(m, 'walls') is None


@pytest.mark.parametrize(
  'terrain, robot, what',
  [
    (dataclasses.replace(BUMPS, bump_spacing=1.2), 'quadruped', 'within one geom reach'),
    (dataclasses.replace(BUMPS, bump_spacing=1.6), 'hexapod', 'within one geom reach'),
    (dataclasses.replace(BUMPS, bump_first=0.6), 'quadruped', 'of both sides'),
    (dataclasses.replace(BUMPS, bump_first=1.0, bump_count=1), 'quadruped', 'is shorter than'),
  ],
)
def test_layouts_outside_the_proof_are_refused_in_one_line(terrain, robot, what):
  with pytest.raises(ValueError) as e:
    walls.make_collide(model(robot, terrain=terrain))
  msg = str(e.value)
  assert '\n' not in msg and what in msg and 'sim.broadphase' in msg, msg


def test_contacts_are_mjx_s_in_float64():
  """The hexapod: the largest reach (its body, 0.81 m), the proof's tightest case."""
  with jax.enable_x64(True):
    exact, dup, most = _agreement(model('hexapod'), 96, 1e-9)
  assert (exact, dup) == (96, 0) and most > 8


@pytest.mark.slow  # float32 round-off of the same pairs; float64 above checks them exactly
def test_contacts_are_mjx_s_in_float32_sphere_feet():
  exact, dup, most = _agreement(model('quadruped', 'sphere'), 96, 1e-3, seed=1)
  assert exact + dup == 96 and dup <= 3 and most > 8


@pytest.mark.slow
@pytest.mark.parametrize('robot, foot', [(r, f) for r in ROBOTS for f in ('capsule', 'sphere')])
def test_contacts_are_mjx_s_for_every_shipped_robot(robot, foot):
  exact, dup, _ = _agreement(model(robot, foot), 512, 1e-3, seed=2)
  assert exact + dup == 512 and dup <= 512 // 50


def test_a_step_on_a_wall_is_mjx_s_in_float64():
  """One physics step with the torso on a wall and legs against it: the walls' step is
  the step of MJX's collision to round-off (the constraint rows come in another order)."""
  m = model()
  with jax.enable_x64(True):
    mx = mjx.put_model(m)
    q = np.array([10.5, 0.3, 0.53, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    d = mjx.make_data(mx).replace(qpos=jnp.asarray(q), ctrl=jnp.full(m.nu, 3.0))
    steps = [mjx_step.make_step(m, 'exact', broadphase=b) for b in ('mjx', 'walls')]
    a, b = jax.jit(lambda d: [s(mx, d) for s in steps])(d)
    active = np.sum(np.asarray(a._impl.contact.dist) < 0)
    assert active >= 4, active
    np.testing.assert_allclose(b.qvel, a.qvel, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.qpos, a.qpos, rtol=0, atol=1e-12)
