"""The table robots (§3.1, §4.4, §4.5) and the bumps (§4.3): geometry, joint conventions,
contact filtering, and stability at dt 0.01 under random controllers.

Stability is checked on CPU MuJoCo (``sim.backend=mujoco``, mujoco.batch) with the same
model, solver settings and divergence rule as MJX, since thousands of robots there take
seconds where MJX on a 2-core CPU takes minutes; the 10,000-genome check is marked slow.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxevo import cli, networks, train
from mjxevo.config import TerrainConfig
from mjxevo.robots import table
from mjxevo.sim import mujoco_cpu

EXPERIMENTS = ('flat', 'bumps', 'hexapod', 'universal')


def compose(*overrides):
  return cli.compose(list(overrides))


def model_of(experiment, *overrides):
  cfg = compose(f'experiment={experiment}', *overrides)
  spec = table.build(cfg.robot, cfg.terrain)
  return cfg, spec, table.compile_model(spec)


def feet(spec, m, angles):
  """World positions (legs, 3) of the feet (capsule ends) with the torso held at rest."""
  d = mujoco.MjData(m)
  d.qpos[spec.qpos_adr.reshape(-1)] = np.asarray(angles, float).reshape(-1)
  mujoco.mj_kinematics(m, d)
  out = []
  for name in spec.leg_names:
    b = m.body(name).id
    out.append(d.xpos[b] + d.xmat[b].reshape(3, 3) @ [0, 0, -leg_length_of(m, name)])
  return np.asarray(out)


def leg_length_of(m, name):
  return 2 * m.geom(f'{name}_leg').size[1]  # capsule half-length, fromto 0 → −L


# ---------------------------------------------------------------------------- geometry


@pytest.mark.parametrize(
  'experiment,legs,joints',
  [
    ('flat', ('LF', 'RF', 'LR', 'RR'), ('hip',)),
    ('hexapod', ('LF', 'RF', 'LM', 'RM', 'LR', 'RR'), ('hip',)),
    ('universal', ('LF', 'RF', 'LR', 'RR'), ('pitch', 'roll')),
  ],
)
def test_robot_layout(experiment, legs, joints):
  cfg, spec, m = model_of(experiment)
  assert spec.leg_names == legs and spec.joint_names == joints
  assert m.nu == len(legs) * len(joints) and m.nq == 7 + m.nu
  assert leg_length_of(m, legs[0]) == pytest.approx(cfg.robot.leg_length)
  # §4.4: rows equally spaced along the body, front to rear.
  xs = sorted({round(float(m.body(n).pos[0]), 6) for n in legs}, reverse=True)
  np.testing.assert_allclose(
    xs, np.linspace(cfg.robot.body_length / 2, -cfg.robot.body_length / 2, len(legs) // 2)
  )
  assert m.body_mass[m.body('torso').id] == pytest.approx(cfg.robot.body_mass)


def test_hexapod_rows_are_spaced_and_carry_the_quadrupeds_load_per_leg():
  quad, hexa = compose('experiment=flat').robot, compose('experiment=hexapod').robot
  assert hexa.body_length / 2 == pytest.approx(0.75)  # row spacing
  assert hexa.body_mass / 6 == pytest.approx(quad.body_mass / 4)
  assert hexa.body_mass / hexa.body_length == pytest.approx(quad.body_mass / quad.body_length)


def test_universal_hip_ranges_are_the_papers():
  # §4.5: forward–backward within ±30°, sideways from vertical to 45° outward.
  _, spec, m = model_of('universal')
  for leg in spec.leg_names:
    np.testing.assert_allclose(m.joint(f'{leg}_pitch').range, np.radians([-30, 30]))
    np.testing.assert_allclose(m.joint(f'{leg}_roll').range, np.radians([0, 45]))
    assert m.jnt_limited[m.joint(f'{leg}_pitch').id] and m.jnt_limited[m.joint(f'{leg}_roll').id]


@pytest.mark.parametrize('experiment', ['flat', 'hexapod', 'universal'])
def test_equal_angles_move_the_feet_as_mirror_images(experiment):
  """ρ (left ↔ right) assumes mirror-symmetric legs: one angle, mirrored motions (§2.2)."""
  _, spec, m = model_of(experiment)
  rest = feet(spec, m, np.zeros((spec.n_legs, spec.n_joints)))
  rng = np.random.default_rng(0)
  for _ in range(5):
    a = rng.uniform(0.05, 0.7, spec.n_joints)
    f = feet(spec, m, np.tile(a, (spec.n_legs, 1)))
    for i in range(0, spec.n_legs, 2):  # (left, right) of each row
      np.testing.assert_allclose(f[i] * [1, -1, 1], f[i + 1], atol=1e-9)
  # A small positive angle (pitch, for the universal hip) moves every foot backward and
  # lifts none below the ground: so +ω is forward on every leg.
  first = np.zeros((spec.n_legs, spec.n_joints))
  first[:, 0] = 0.1
  moved = feet(spec, m, first) - rest
  assert np.all(moved[:, 0] < -0.01)
  assert np.all(moved[:, 2] >= -1e-9)


def test_universal_roll_swings_the_leg_outward_on_both_sides():
  _, spec, m = model_of('universal')
  rest = feet(spec, m, np.zeros((4, 2)))
  out = feet(spec, m, np.tile([0.0, math.radians(45)], (4, 1))) - rest
  side = np.array([1, -1, 1, -1])  # LF, RF, LR, RR: +y is left
  np.testing.assert_allclose(out[:, 1] * side, 0.45 * math.sin(math.radians(45)), atol=1e-9)
  np.testing.assert_allclose(out[:, 2], 0.45 * (1 - math.cos(math.radians(45))), atol=1e-9)


def test_hinge_leg_traces_its_cone():
  # §3.1: foot lowest at 0; at π splayed outward by 2·tilt and lifted L(1 − cos 2·tilt).
  cfg, spec, m = model_of('flat')
  L, tilt = cfg.robot.leg_length, math.radians(cfg.robot.tilt_deg)
  rest = feet(spec, m, np.zeros((4, 1)))
  up = feet(spec, m, np.full((4, 1), math.pi)) - rest
  # (The MJCF carries the axis to 6 digits.)
  np.testing.assert_allclose(up[:, 2], L * (1 - math.cos(2 * tilt)), atol=1e-6)
  np.testing.assert_allclose(np.abs(up[:, 1]), L * math.sin(2 * tilt), atol=1e-6)
  np.testing.assert_allclose(up[:, 0], 0, atol=1e-6)


# ---------------------------------------------------------------------------- bumps


def wall_boxes(m):
  """(centre, half sizes) of every bump segment of a compiled model."""
  ids = [g for g in range(m.ngeom) if m.geom(g).name.startswith('bump')]
  return np.asarray(m.geom_pos[ids]), np.asarray(m.geom_size[ids])


def test_bumps_are_five_concentric_squares():
  cfg, spec, m = model_of('bumps')
  t = cfg.terrain
  assert (t.bump_first, t.bump_spacing, t.bump_count) == (10.0, 5.0, 5)  # §4.3
  pos, size = wall_boxes(m)
  np.testing.assert_allclose(pos[:, 2], t.bump_height / 2)
  np.testing.assert_allclose(size[:, 2], t.bump_height / 2)
  np.testing.assert_allclose(size[:, :2].min(1), t.bump_width / 2)  # walls 0.2 m thick
  assert 2 * size[:, :2].max(1).max() <= table.BUMP_SEGMENT + 1e-9
  ring = np.abs(pos[:, :2]).max(1)  # each segment's centre line is on its square
  rings = 10.0 + 5.0 * np.arange(5)
  assert np.isclose(ring[:, None], rings[None], atol=1e-9).any(1).all()
  for d in rings:
    mine = np.isclose(ring, d)
    # The segments tile the band between the squares of half side d ± width/2 exactly:
    # its area, (2d + w)² − (2d − w)² = 8dw, with no overlaps (checked pairwise).
    area = 4 * size[mine, 0] * size[mine, 1]
    assert area.sum() == pytest.approx(8 * d * t.bump_width)
    lo, hi = pos[mine, :2] - size[mine, :2], pos[mine, :2] + size[mine, :2]
    overlap = np.clip(
      np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None]), 0, None
    ).prod(-1)
    np.fill_diagonal(overlap, 0)
    assert overlap.max() < 1e-9
    outer = np.maximum(np.abs(lo), np.abs(hi)).max(1)
    assert outer.max() == pytest.approx(d + t.bump_width / 2)


@pytest.mark.parametrize('robot', ['quadruped', 'hexapod', 'universal'])
def test_mjx_culling_keeps_every_pair_that_can_touch(robot):
  """MJX evaluates only the max_geom_pairs closest pairs (by bounding sphere) of each geom
  type pair: no more segments than that may ever overlap the robot's geoms' spheres."""
  _, spec, m = model_of('bumps', f'robot={robot}')
  k = int(m.numeric_data[m.numeric('max_geom_pairs').id])
  assert k == 4 * (spec.n_legs + 1)
  ids = [g for g in range(m.ngeom) if m.geom(g).name.startswith('bump')]
  centre, radius = m.geom_pos[ids, :2], m.geom_rbound[ids]
  r_leg = m.geom_rbound[m.geom('LF_leg').id]
  r_torso = m.geom_rbound[m.geom('torso').id]
  # Random points on and beside every wall, corners included.
  p = np.random.default_rng(0).uniform(-31, 31, (40000, 2))
  p = p[np.abs(np.abs(p).max(1)[:, None] - (10.0 + 5.0 * np.arange(5))).min(1) < 1.5]
  dist = np.linalg.norm(p[:, None] - centre[None], axis=-1) - radius[None]
  legs_near = (dist < r_leg).sum(1)  # segments a leg there might touch
  torso_near = (dist < r_torso).sum(1)
  assert legs_near.max() <= 4 and torso_near.max() <= 4
  assert spec.n_legs * legs_near.max() <= k


@pytest.mark.parametrize(
  'robot, per_leg, slots', [('quadruped', None, 16), ('hexapod', None, 20), ('quadruped', 6, 32)]
)
def test_bumps_contact_slots(robot, per_leg, slots):
  """terrain.contacts_per_leg × legs + 8 contacts are kept on the bumps (6: the count before
  the key existed)."""
  extra = [] if per_leg is None else [f'terrain.contacts_per_leg={per_leg}']
  _, _, m = model_of('bumps', f'robot={robot}', *extra)
  assert int(m.numeric_data[m.numeric('max_contact_points').id]) == slots


def test_flat_terrain_has_no_culling():
  _, _, m = model_of('flat')
  assert m.nnumeric == 0


def test_flat_terrain_has_no_bumps():
  _, _, m = model_of('flat')
  assert not any(m.geom(g).name.startswith('bump') for g in range(m.ngeom))
  assert table._bumps(TerrainConfig(kind='flat')) == ''


def test_only_legs_and_body_touch_the_bumps():
  _, spec, m = model_of('bumps')

  def collide(a, b):
    return bool(
      (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])
    )

  world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
  robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
  assert len(world) == 1 + len(wall_boxes(m)[0]) and len(robot) == 1 + spec.n_legs
  assert all(collide(w, r) for w in world for r in robot)
  assert not any(collide(a, b) for a in world for b in world if a < b)
  assert not any(collide(a, b) for a in robot for b in robot if a < b)


def test_sphere_feet_touch_the_floor_and_the_legs_only_the_bumps():
  """robot.foot=sphere: one floor contact per leg (a sphere at the tip); the capsule still
  meets the walls, so a leg swung into a bump is stopped by it as before."""
  _, spec, m = model_of('bumps', 'robot.foot=sphere')

  def collide(a, b):
    return bool(
      (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])
    )

  name = lambda g: m.geom(g).name
  floor = m.geom('floor').id
  bumps = [g for g in range(m.ngeom) if name(g).startswith('bump')]
  legs = [m.geom(f'{n}_leg').id for n in spec.leg_names]
  spheres = [m.geom(f'{n}_foot').id for n in spec.leg_names]
  robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
  assert len(robot) == 1 + 2 * spec.n_legs
  assert not any(collide(floor, g) for g in legs)
  assert all(collide(floor, g) for g in spheres + [m.geom('torso').id])
  assert all(collide(b, g) for b in bumps for g in robot)
  assert not any(collide(a, b) for a in robot for b in robot if a < b)
  assert not any(collide(a, b) for a in bumps + [floor] for b in bumps if a < b)
  # The sphere is the capsule's lower cap: same place, same radius, no mass of its own.
  for n in spec.leg_names:
    leg, foot = m.geom(f'{n}_leg'), m.geom(f'{n}_foot')
    np.testing.assert_allclose(foot.pos, leg.pos - [0, 0, leg.size[1]], atol=1e-12)
    assert foot.size[0] == leg.size[0]
  _, _, capsule = model_of('bumps')
  np.testing.assert_allclose(m.body_mass, capsule.body_mass, rtol=1e-12)
  np.testing.assert_allclose(m.body_inertia, capsule.body_inertia, rtol=1e-12)


def test_sphere_feet_make_one_floor_contact_per_leg():
  cfg, spec, m = model_of('flat', 'robot.foot=sphere')
  _, _, capsule = model_of('flat')
  d, dc = mujoco.MjData(m), mujoco.MjData(capsule)
  for model, data in ((m, d), (capsule, dc)):
    for _ in range(100):  # drops onto its four vertical legs and settles
      mujoco.mj_step(model, data)
  assert d.ncon == spec.n_legs and dc.ncon == spec.n_legs  # the upper capsule ends are up
  assert {m.geom(g).name for g in d.contact.geom2} == {f'{n}_foot' for n in spec.leg_names}
  # Resting on the same spheres, the two robots stand at the same height.
  assert d.qpos[2] == pytest.approx(dc.qpos[2], abs=1e-6)


# ---------------------------------------------------------------------------- stability


def wide_genomes(key, layout, n):
  """Genomes past the initial range, as evolution drifts to: steep, biased, saturating."""
  types = jnp.asarray(layout.param_types())
  kw, kb, ks = jax.random.split(key, 3)
  w = jax.random.uniform(kw, (n, layout.genome_size), minval=-8.0, maxval=8.0)
  b = 4.0 * jax.random.normal(kb, (n, layout.genome_size))
  s = jax.random.uniform(ks, (n, layout.genome_size), minval=0.0, maxval=8.0)
  return jnp.where(types == networks.WEIGHT, w, jnp.where(types == networks.BIAS, b, s))


def divergence(experiment, kind, n, episode_s, seed=0):
  """Diverged robots among n random genomes, half from §4.1's initial distribution."""
  cfg = compose(
    f'experiment={experiment}',
    f'controller={kind}',
    'sim.backend=mujoco',
    f'sim.episode_s={episode_s}',
  )
  exp = train.make_experiment(cfg)
  k_init, k_wide = jax.random.split(jax.random.PRNGKey(seed))
  genomes = jnp.concatenate(
    [exp.controller.init(k_init, n // 2), wide_genomes(k_wide, exp.controller.layout, n - n // 2)]
  )
  out = mujoco_cpu.evaluate(exp.sim, np.asarray(genomes))
  return int(out.diverged.sum()), out


@pytest.mark.parametrize('experiment', EXPERIMENTS)
def test_random_controllers_do_not_diverge(experiment):
  for kind in ('modular', 'nonmodular'):
    bad, out = divergence(experiment, kind, 48, 10.0)
    assert bad == 0, f'{experiment}/{kind}: {bad} of 48 diverged'
    assert np.all(np.isfinite(out.fitness)) and out.fitness.max() > 0.1  # they do move


@pytest.mark.slow
@pytest.mark.parametrize('experiment', EXPERIMENTS)
def test_fewer_than_one_in_a_thousand_random_genomes_diverge(experiment):
  # 10,000 genomes per robot (5,000 per controller kind), 10 s each on CPU MuJoCo.
  total = sum(
    divergence(experiment, kind, 5000, 10.0, seed=1)[0] for kind in ('modular', 'nonmodular')
  )
  assert total < 10, f'{experiment}: {total} of 10,000 diverged'


def test_universal_joints_stay_in_their_ranges_under_random_controllers():
  """§4.5's ranges hold: MuJoCo's limits are soft (time constant 2·dt at dt 0.01), so a leg
  swung into a stop at full speed overshoots for a step or two, then settles within 1°."""
  import mujoco.batch

  cfg = compose('experiment=universal', 'controller=nonmodular', 'sim.backend=mujoco')
  exp = train.make_experiment(cfg)
  genomes = np.asarray(wide_genomes(jax.random.PRNGKey(3), exp.controller.layout, 16))
  params = jax.vmap(exp.controller.prepare)(jnp.asarray(genomes))
  policy = jax.jit(jax.vmap(exp.controller.act, in_axes=(0, None, 0)))
  b = mujoco.batch.Batch(exp.sim.model, 16)
  qpos, ctrl = b.bind('qpos'), b.bind('ctrl')
  seen = []
  for k in range(500):
    angles = qpos[:, exp.spec.qpos_adr]
    seen.append(np.degrees(angles))
    ctrl[:] = np.asarray(policy(params, k * 0.01, angles.astype(np.float32)))
    b.step()
  pitch, roll = np.asarray(seen)[..., 0], np.asarray(seen)[..., 1]
  assert pitch.min() > -40 and pitch.max() < 40 and roll.min() > -10 and roll.max() < 55
  outside = (np.abs(pitch) > 32) | (roll < -2) | (roll > 47)
  assert outside.mean() < 0.05
  assert pitch.max() > 29 and pitch.min() < -29 and roll.max() > 44  # the stops are reached


def test_build_takes_the_sim_options_it_names():
  """table.SIM_OPTIONS (what make_experiment passes from the config's sim section) are
  build's keyword options, each a setting of SimConfig of the same name."""
  import dataclasses
  import inspect

  from mjxevo.config import SimConfig

  params = inspect.signature(table.build).parameters.values()
  assert set(table.SIM_OPTIONS) == {p.name for p in params if p.kind is p.KEYWORD_ONLY}
  assert set(table.SIM_OPTIONS) <= {f.name for f in dataclasses.fields(SimConfig)}
