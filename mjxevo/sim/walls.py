"""Collision with the §4.3 walls by arithmetic instead of MJX's sort over every segment.

MJX has no broad phase: ``collision_driver.collision`` evaluates every candidate pair, and
with the bumps' custom numerics (robots/table._mjx_culling) it ranks all robot-geom ×
segment pairs (410 segments) by bounding-sphere distance with a ``top_k`` (a full sort on
the GPU), collides the ``max_geom_pairs`` nearest of each collision function, and sorts
their contacts down to ``max_contact_points``. The walls are regular, so the segments a
geom can touch follow from its position (:func:`make_collide` proves it):

- rings are ``spacing`` apart and wider apart than a geom's reach, so across one
  orientation of wall (walls at x = ±d, or at y = ±d) only the ring nearest the geom can be
  reached, and only on the geom's side;
- along that wall the segments are of known, equal length, so a geom of reach ρ meets at
  most ⌊2ρ/seg⌋ + 2 consecutive ones, found by a division.

So each robot geom gets a fixed few candidates (4 for the shipped robots: two segments of a
wall at x = ±d, two of a wall at y = ±d), which are collided by MJX's own functions with the
contact parameters MJX's ``_contact_groups`` gives those pairs (gathered from it by row),
and the result has ``make_data``'s contact layout, so make_constraint and the solvers run
unchanged. The floor (and any group without walls) is collided exactly as MJX does. The
``max_contact_points`` budget keeps its meaning: of more candidate contacts than slots the
deepest are kept (quadruped: one ``top_k`` of 60 contacts, where MJX ranks 1,640 and 410 pair
distances and then 132 contacts).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco.mjx._src import collision_driver as _cd

_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
# Added to every geom's reach: covers the float32 rounding of positions up to ~1 km
# (6e-8 relative) in the divisions below, with room to spare; it only widens the window.
_SLACK = 1e-3
# Positions and sizes in the MJCF are written to 10 significant digits (table._bumps).
_LAYOUT_TOL = 1e-6


class _Orientation(NamedTuple):
  """The walls across one axis (``axis`` 0: walls at x = ±d, running along y), as tables.

  Ring k sits at ``first + k·spacing``; its wall on side s (0: +d, 1: −d) is cut into
  ``n[k]`` segments of length ``seg[k]`` from ``start[k]`` along the other axis. ``rows[i,
  k, s, j]``: the row, in MJX's contact group, of robot geom i against segment j.
  """

  axis: int
  first: float
  spacing: float
  start: np.ndarray  # (K,)
  seg: np.ndarray  # (K,)
  n: np.ndarray  # (K,) int
  width: float  # the largest half thickness across
  count: int  # candidates per geom: consecutive segments a reach can meet
  rows: np.ndarray  # (R, K, 2, max n) int


class _WallGroup(NamedTuple):
  robot: np.ndarray  # (R,) robot geom ids
  reach: np.ndarray  # (R,) bounding radius + margin + _SLACK
  orientations: tuple[_Orientation, ...]


class Plan(NamedTuple):
  """What :func:`make_collide` derives from the model: per contact group with walls, its
  robot geoms and their candidate tables; each robot geom of a group is collided with
  ``sum(o.count for o in orientations)`` segments per step."""

  groups: dict  # FunctionKey → _WallGroup, for the groups with walls
  dims: np.ndarray  # make_condim's contact dims: the layout to produce


def wall_geoms(mj_model) -> np.ndarray:
  """Ids of the static boxes of the world body that collide: the wall segments."""
  m = mj_model
  con = (m.geom_contype | m.geom_conaffinity) != 0
  return np.flatnonzero((m.geom_bodyid == 0) & (m.geom_type == _BOX) & con)


def _refuse(why: str):
  raise ValueError(f'sim.broadphase=walls: {why} (or set sim.broadphase=mjx)')


def _walls_of(mj_model, walls: np.ndarray):
  """{axis: {(d, side): [(along centre, half length, half thickness, id), ...]}}."""
  m = mj_model
  out = {0: {}, 1: {}}
  for g in walls:
    q = m.geom_quat[g]
    if not np.allclose(np.abs(q), [1, 0, 0, 0], atol=1e-9):
      _refuse(f'wall segment {g} is not axis-aligned')
    pos, size = m.geom_pos[g], m.geom_size[g]
    axis = 0 if size[1] > size[0] else 1  # a wall across x runs along y
    if size[1 - axis] <= size[axis]:
      _refuse(f'wall segment {g} is no longer than it is thick')
    across, along = pos[axis], pos[1 - axis]
    key = (round(abs(across), 6), 0 if across >= 0 else 1)
    out[axis].setdefault(key, []).append((along, size[1 - axis], size[axis], int(g)))
  return out


def _orientation(axis: int, walls: dict, robot, reach, pair_row) -> _Orientation:
  """Tables of one orientation's rings, checked to be the regular layout the proof needs."""
  ds = sorted({d for d, _ in walls})
  first, k_n = ds[0], len(ds)
  spacing = (ds[1] - ds[0]) if k_n > 1 else 1.0
  if k_n > 1 and not np.allclose(np.diff(ds), spacing, atol=_LAYOUT_TOL * ds[-1]):
    _refuse(f'rings at {ds} are not equally spaced')
  start, seg, n, width, ids = [], [], [], 0.0, []
  for d in ds:
    lay = None
    per_side = []
    for side in (0, 1):
      segs = sorted(walls.get((d, side), []))
      if not segs:
        _refuse(f'the ring at {d} has no wall on one side')
      half = np.array([s[1] for s in segs])
      length = 2 * half[0]
      a = segs[0][0] - half[0]
      centres = a + (np.arange(len(segs)) + 0.5) * length
      if not (
        np.allclose(half, half[0], atol=_LAYOUT_TOL * d)
        and np.allclose([s[0] for s in segs], centres, atol=_LAYOUT_TOL * d)
      ):
        _refuse(f'the wall at {d} is not cut into equal, abutting segments')
      if lay is not None and not np.allclose(lay, (a, length, len(segs)), atol=_LAYOUT_TOL * d):
        _refuse(f'the walls at ±{d} are cut differently')
      lay = (a, length, len(segs))
      width = max(width, max(s[2] for s in segs))
      per_side.append([s[3] for s in segs])
    start.append(lay[0]), seg.append(lay[1]), n.append(lay[2]), ids.append(per_side)
  seg, n = np.array(seg), np.array(n)
  rho = float(np.max(reach))
  # The proof (make_collide) holds only while these do.
  if k_n > 1 and spacing <= 2 * (width + rho):
    _refuse(f'walls {spacing:g} m apart are within one geom reach (2·({width:g} + {rho:.3g}))')
  if first - width <= rho:
    _refuse(f'the first ring ({first:g} m) is within a geom reach ({rho:.3g} m) of both sides')
  count = int(max(math.floor(2 * r / seg.min()) for r in reach)) + 2
  if n.min() < count:
    _refuse(f'a wall of {n.min()} segments is shorter than {count} candidates')
  rows = np.zeros((len(robot), k_n, 2, n.max()), np.int32)
  for i, g in enumerate(robot):
    for k in range(k_n):
      for s in (0, 1):
        for j, w in enumerate(ids[k][s]):
          if (g, w) not in pair_row:
            _refuse(f'geom {g} does not collide with wall segment {w}')
          rows[i, k, s, j] = pair_row[(g, w)]
  return _Orientation(
    axis, float(first), float(spacing), np.array(start), seg, n, float(width), count, rows
  )


def plan(mj_model) -> Plan | None:
  """The candidate tables of ``mj_model``'s walls; None where it has none (flat ground)."""
  m = mj_model
  walls = wall_geoms(m)
  if walls.size == 0:
    return None
  if m.npair:
    # _contact_groups orders explicit pairs' parameters before the others'; not needed here.
    _refuse('the model has explicit <pair> contacts')
  by_axis = _walls_of(m, walls)
  wall_set = set(walls.tolist())
  groups = {}
  for key, pairs in _cd._geom_groups(m).items():
    touches = [(g1 in wall_set) + (g2 in wall_set) for g1, g2, _ in pairs]
    if not any(touches):
      continue
    if min(touches) != 1 or max(touches) != 1:
      _refuse(f'collision group {key.types} mixes wall and other pairs')
    pair_row, robot = {}, []
    for row, (g1, g2, _) in enumerate(pairs):
      g, w = (g2, g1) if g1 in wall_set else (g1, g2)
      pair_row[(g, w)] = row
      if g not in robot:
        robot.append(g)
    robot = np.array(robot)
    margin = np.array([max(m.geom_margin[g] + m.geom_margin[w] for w in walls) for g in robot])
    reach = m.geom_rbound[robot] + margin + _SLACK
    orient = tuple(
      _orientation(ax, by_axis[ax], robot, reach, pair_row) for ax in (0, 1) if by_axis[ax]
    )
    groups[key] = _WallGroup(robot, reach, orient)
  return Plan(groups, _cd.make_condim(m))


def _rows(g: _WallGroup, xpos: jax.Array) -> jax.Array:
  """Rows of the candidate pairs of every robot geom of a group, (R · Σ count,)."""
  p = jnp.nan_to_num(xpos[g.robot], nan=0.0, posinf=0.0, neginf=0.0)  # a diverged robot
  out = []
  for o in g.orientations:
    across, along = p[:, o.axis], p[:, 1 - o.axis]
    k = jnp.clip(jnp.round((jnp.abs(across) - o.first) / o.spacing), 0, len(o.n) - 1)
    k = k.astype(jnp.int32)
    side = (across < 0).astype(jnp.int32)
    start, seg, n = (jnp.asarray(x)[k] for x in (o.start, o.seg, o.n))
    # The first segment reaching into [along − ρ, along + ρ]: segment j spans
    # [start + j·seg, start + (j+1)·seg]; the window is moved inside the wall.
    j0 = jnp.ceil((along - jnp.asarray(g.reach, p.dtype) - start) / seg) - 1
    j0 = jnp.clip(j0, 0, n - o.count).astype(jnp.int32)
    j = j0[:, None] + jnp.arange(o.count)
    i = jnp.arange(len(g.robot))[:, None]
    out.append(jnp.asarray(o.rows)[i, k[:, None], side[:, None], j])
  return jnp.concatenate(out, axis=1).reshape(-1)


def make_collide(mj_model) -> Callable | None:
  """collision_driver.collision for a model with walls, (m, d) -> d; None without walls.

  Its contacts are MJX's for every pair within margin (the candidates hold every segment a
  geom can touch, below), in make_data's layout: per contact dimension as many as make_data
  allocates, the deepest where there are more (as MJX's max_contact_points), padded with
  inactive ones where fewer. A wall layout the argument below does not cover is refused
  (ValueError, one line).

  Why the candidates hold every segment a geom can touch. A pair's contact is active when
  dist < margin, which needs the segment's box within margin of the geom, so within the
  geom's reach ρ = rbound + margin (its bounding sphere, about geom_xpos) of its centre p
  (plus _SLACK). Take the walls at x = ±d (those at y = ±d: swap x and y); a box of half
  thickness w at x = ±d_k is reachable only if | |p_x| − d_k | ≤ w + ρ, and on p's side,
  since the other side is ≥ 2·(d_1 − w − ρ) > 0 away (checked: d_1 − w > ρ). Two rings
  reachable at once would be ≤ 2(w + ρ) apart; checked: spacing > 2(w + ρ); so the one
  reachable ring is the nearest, round((|p_x| − d_1)/spacing), and any other ring is out of
  reach. Along the wall, segment j spans [a + j·s, a + (j+1)·s] and is reachable only if
  it meets [p_y − ρ, p_y + ρ]: j from ⌈(p_y − ρ − a)/s⌉ − 1 to ⌊(p_y + ρ − a)/s⌋, at most
  ⌊2ρ/s⌋ + 2 of them (``count``; moving the window to stay inside the wall keeps them).
  The shipped robots' largest reach is the hexapod body's rbound 0.81 m (quadruped and
  universal 0.59 m, a leg 0.27 m, a sphere foot 0.04 m), segments are ≥ 1.84 m, walls
  0.1 m half thick and 5 m apart: count = 2 per orientation, 4 per geom, and
  5 > 2·(0.1 + 0.81), 10 − 0.1 > 0.81. A corner joins the ring's two walls, each covered
  by its own orientation's candidates. Margins are 0 in the shipped models, where an
  active contact means an overlap; with margin > 0 the reach covers every segment within
  margin of the bounding sphere.
  """
  p = plan(mj_model)
  if p is None:
    return None
  want = {c: int(np.sum(p.dims == c)) for c in np.unique(p.dims)}
  max_geom_pairs = _cd._numeric(mj_model, 'max_geom_pairs')

  def collide(m, d):
    if d._impl.ncon == 0:
      return d
    groups = _cd._contact_groups(m, d)
    assert set(p.groups) <= set(groups), 'contact groups differ from the plan'
    for key, contact in groups.items():
      wall = p.groups.get(key)
      if wall is not None:
        rows = _rows(wall, d.geom_xpos)
        contact = jax.tree_util.tree_map(lambda x, r=rows: x[r], contact)
      elif (
        max_geom_pairs > -1
        and contact.geom.shape[0] > max_geom_pairs
        and not set(key.types) & _cd._GEOM_NO_BROADPHASE
      ):
        # As MJX (collision_driver.collision): groups without walls are culled as it does.
        pos1, pos2 = d.geom_xpos[contact.geom.T]
        size1, size2 = m.geom_rbound[contact.geom.T]
        dist = jax.vmap(jnp.linalg.norm)(pos2 - pos1) - (size1 + size2)
        _, idx = jax.lax.top_k(-dist, k=max_geom_pairs)
        contact = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], contact)
      func = _cd._COLLISION_FUNC[key.types]
      dist, pos, frame = func(m, d, key, contact.geom)
      if func.ncon > 1:
        contact = jax.tree_util.tree_map(lambda x, r=func.ncon: jnp.repeat(x, r, axis=0), contact)
      groups[key] = contact.replace(dist=dist, pos=pos, frame=frame)

    by_dim = {}
    for key, contact in groups.items():
      by_dim.setdefault(key.condim, []).append(contact)
    out = []
    for dim in sorted(by_dim):
      contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *by_dim[dim])
      out.append(_fit(contact, want[dim]))
    contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *out)
    return d.tree_replace({'_impl.contact': contact})

  return collide


def _fit(contact, n: int):
  """``n`` contacts: the deepest if there are more (as MJX's max_contact_points), else
  padded with inactive copies of the first (dist beyond its margin: no constraint row)."""
  have = contact.geom.shape[0]
  if have > n:
    _, idx = jax.lax.top_k(-contact.dist, k=n)
    return jax.tree_util.tree_map(lambda x: x[idx], contact)
  if have < n:
    pad = jax.tree_util.tree_map(lambda x: jnp.repeat(x[:1], n - have, axis=0), contact)
    pad = pad.replace(dist=pad.includemargin + 1.0)
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), contact, pad)
  return contact
