"""The table robot of §3.1 (Figure 3), generated as MJCF from a RobotConfig.

A box body on rows of two capsule legs. With ``hip='hinge'`` each leg hangs from a hinge
of unlimited rotation whose axis is tilted sideways from vertical by ``tilt_deg``, so the
leg traces a cone: vertical (foot lowest, on the ground) at angle 0, lifted and splayed
outward by 2·tilt at angle π. With ``hip='universal'`` (§4.5) the hinge is replaced by a
forward–backward joint (±pitch_range) and a sideways one (vertical to roll_range outward).

Joint signs are mirrored between the sides so that a positive angular velocity moves the
foot backward on the ground, i.e. the robot forward, on every leg: a symmetric controller
then commands mirror-symmetric motions, which the left–right symmetry ρ of the cell
system assumes (§2.2).

Every leg is driven by a velocity servo (MuJoCo ``velocity`` actuator, gain servo_kv,
torque clamp torque_limit, command clamp ±max_speed); the hand-designed controller turns
its desired angles into velocity commands (controllers.py).

Contacts are filtered to the pairs that matter, since MJX evaluates every candidate pair
every step: robot geoms have contype=1/conaffinity=2, the ground contype=2/conaffinity=1,
so the robot touches the world but never itself, and world geoms never touch each other.
With ``foot='sphere'`` a massless sphere at each leg's tip is the foot and the leg capsule
(contype=8/conaffinity=4) touches only the bumps (contype=6/conaffinity=1): one floor
contact per leg instead of two, the capsule's upper end touching the floor only if the
body does. The bumps (§4.3) are walls of segments, each a static box, with MJX
told to collide only the few segments near the robot (BUMP_SEGMENT, _mjx_culling).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjxevo.config import RobotConfig, TerrainConfig

ROBOT_CONTACT = 'contype="1" conaffinity="2"'
WORLD_CONTACT = 'contype="2" conaffinity="1"'
# foot='sphere': (8 & 1) | (2 & 4) = 0 with the floor, (6 & 4) with the bumps.
LEG_CONTACT = 'contype="8" conaffinity="4"'
BUMP_CONTACT = 'contype="6" conaffinity="1"'


@dataclass(frozen=True)
class RobotSpec:
  """The generated model and the indices the controllers and fitness need."""

  xml: str
  leg_names: tuple[str, ...]
  joint_names: tuple[str, ...]  # per leg, e.g. ('hip',) or ('pitch', 'roll')
  qpos_adr: np.ndarray  # (legs, joints) qpos index of each leg joint
  dof_adr: np.ndarray  # (legs, joints) qvel index
  init_height: float

  @property
  def n_legs(self) -> int:
    return len(self.leg_names)

  @property
  def n_joints(self) -> int:
    return len(self.joint_names)


def leg_names(legs: int) -> tuple[str, ...]:
  """Legs front to rear, left before right: LF, RF, (LM, RM | LM1, RM1, …), LR, RR."""
  rows = legs // 2
  if rows == 2:
    tags = ['F', 'R']
  elif rows == 3:
    tags = ['F', 'M', 'R']
  else:
    tags = ['F'] + [f'M{i}' for i in range(1, rows - 1)] + ['R']
  return tuple(f'{side}{t}' for t in tags for side in 'LR')


def _v(*xs) -> str:
  return ' '.join(f'{x:.6g}' for x in xs)


def _leg_body(cfg: RobotConfig, name: str, x: float, y: float, z: float) -> str:
  side = 1.0 if name[0] == 'L' else -1.0
  L, r = cfg.leg_length, cfg.leg_radius
  joint_common = f'damping="{cfg.joint_damping:g}" armature="{cfg.armature:g}"'
  leg_contact = LEG_CONTACT if cfg.foot == 'sphere' else ROBOT_CONTACT
  geom = (
    f'<geom name="{name}_leg" type="capsule" fromto="0 0 0 0 0 {-L:.6g}" '
    f'size="{r:g}" mass="{cfg.leg_mass:g}" rgba="0.85 0.45 0.2 1" {leg_contact}/>'
  )
  if cfg.foot == 'sphere':
    # The capsule's lower cap, as a geom of its own: the same shape and inertia (mass 0).
    geom += (
      f'<geom name="{name}_foot" type="sphere" pos="0 0 {-L:.6g}" size="{r:g}" '
      f'mass="0" rgba="0.85 0.45 0.2 1" {ROBOT_CONTACT}/>'
    )
  if cfg.hip == 'hinge':
    a = math.radians(cfg.tilt_deg)
    # Left: axis down-and-out (0, sin a, -cos a); right: the mirror line, with its sign
    # flipped so that +ω drives the foot backward on both sides (module docstring).
    axis = _v(0.0, math.sin(a), -math.cos(a)) if side > 0 else _v(0.0, math.sin(a), math.cos(a))
    joints = f'<joint name="{name}_hip" type="hinge" axis="{axis}" {joint_common}/>'
  else:
    pr, rr = cfg.pitch_range_deg, cfg.roll_range_deg
    joints = (
      f'<joint name="{name}_pitch" type="hinge" axis="0 1 0" limited="true" '
      f'range="{-pr:g} {pr:g}" {joint_common}/>'
      f'<joint name="{name}_roll" type="hinge" axis="{_v(side, 0, 0)}" limited="true" '
      f'range="0 {rr:g}" {joint_common}/>'
    )
  return f'<body name="{name}" pos="{_v(x, y, z)}">{joints}{geom}</body>'


# §4.3 walls are cut into segments of at most this length (m) so that each has a small
# bounding sphere: MJX has no broad phase of its own and evaluates every candidate pair
# every step, so the terrain also tells it (custom numerics, MJX-only; CPU MuJoCo has its
# own broad phase) to collide only the closest pairs by bounding sphere and to keep only
# the deepest contacts (_mjx_culling). The segments abut, so the walls are the same solid
# (what that gains, and that the hand trot crosses both alike: benchmarks/NOTES.md §9).
BUMP_SEGMENT = 2.0


def _wall_boxes(t: TerrainConfig) -> list[tuple[float, float, float, float]]:
  """(x, y, half size x, half size y) of every wall segment, ring by ring."""
  hw = t.bump_width / 2
  out = []
  for k in range(t.bump_count):
    d = t.bump_first + k * t.bump_spacing
    # Walls across x (at x = ±d) run the full side, corners included; walls across y fit
    # between them, so no two segments overlap.
    for axis, half in ((0, d + hw), (1, d - hw)):
      n = max(1, math.ceil(2 * half / BUMP_SEGMENT))
      seg = 2 * half / n
      for sign in (1.0, -1.0):
        for j in range(n):
          along = -half + (j + 0.5) * seg
          if axis == 0:
            out.append((sign * d, along, hw, seg / 2))
          else:
            out.append((along, sign * d, seg / 2, hw))
  return out


def _bumps(t: TerrainConfig, foot: str = 'capsule') -> str:
  """§4.3: walls forming concentric squares at bump_first, +spacing, … from the centre."""
  if t.kind != 'bumps':
    return ''
  contact = BUMP_CONTACT if foot == 'sphere' else WORLD_CONTACT
  hh = t.bump_height / 2
  v = lambda *xs: ' '.join(f'{x:.10g}' for x in xs)  # segments abut to 1e-9 m, not 1e-4
  return ''.join(
    f'<geom name="bump{i}" type="box" pos="{v(x, y, hh)}" size="{v(sx, sy, hh)}" '
    f'rgba="0.5 0.5 0.55 1" {contact}/>'
    for i, (x, y, sx, sy) in enumerate(_wall_boxes(t))
  )


def _mjx_culling(cfg: RobotConfig, t: TerrainConfig) -> str:
  """MJX collision limits for the bumps (see BUMP_SEGMENT); none on flat ground.

  ``max_geom_pairs`` must cover every segment whose bounding sphere can meet a robot
  geom's: along one wall, segment centres ``seg`` apart lie within r + R of a point at
  most ⌊2(r+R)/seg⌋ + 1 times; a corner joins two walls, and rings ``bump_spacing`` apart
  add ⌊2(r+R)/spacing⌋ more. For the shipped robots that is 4 per geom (r = 0.27 m for a
  leg, 0.59 m for the body; R ≈ 1 m). Contacts kept (the deepest):
  ``terrain.contacts_per_leg`` per leg and 8 for the body: fewer slots than every contact a
  robot could have, since it never has that many within margin at once and every slot is
  four constraint rows the solver carries each step (TerrainConfig.contacts_per_leg).
  """
  if t.kind != 'bumps':
    return ''
  boxes = _wall_boxes(t)
  seg = 2 * max(max(sx, sy) for _, _, sx, sy in boxes)
  big_r = math.sqrt((seg / 2) ** 2 + (t.bump_width / 2) ** 2 + (t.bump_height / 2) ** 2)
  r = max(
    cfg.leg_length / 2 + cfg.leg_radius,
    math.sqrt((cfg.body_length / 2) ** 2 + (cfg.body_width / 2) ** 2 + (cfg.body_height / 2) ** 2),
  )
  reach = 2 * (r + big_r)
  per_geom = 2 * (math.floor(reach / seg) + 1) * (math.floor(reach / t.bump_spacing) + 1)
  geoms = cfg.legs * (2 if cfg.foot == 'sphere' else 1) + 1
  pairs, contacts = per_geom * geoms, t.contacts_per_leg * cfg.legs + 8
  return (
    f'<custom><numeric name="max_geom_pairs" data="{pairs}"/>'
    f'<numeric name="max_contact_points" data="{contacts}"/></custom>'
  )


# build's solver options, each a setting of the config's sim section of the same name.
SIM_OPTIONS = ('dt', 'solver', 'iterations', 'ls_iterations', 'integrator', 'cone')


def build(
  cfg: RobotConfig,
  terrain: TerrainConfig | None = None,
  *,
  dt: float = 0.01,
  solver: str = 'newton',
  iterations: int = 4,
  ls_iterations: int = 4,
  integrator: str = 'implicitfast',
  cone: str = 'pyramidal',
) -> RobotSpec:
  """The robot of ``cfg`` (§3.1; more legs §4.4, universal hips §4.5) on ``terrain`` (flat
  by default; bumps §4.3) as MJCF, with the solver options given (``dt``: the timestep, one
  physics step per control step, §4.1) and the qpos/qvel indices of its leg joints."""
  terrain = terrain or TerrainConfig()
  names = leg_names(cfg.legs)
  rows = cfg.legs // 2
  hx, hy, hz = cfg.body_length / 2, cfg.body_width / 2, cfg.body_height / 2
  xs = np.linspace(hx, -hx, rows)
  z0 = cfg.leg_length + cfg.leg_radius + hz + 0.01
  legs = ''.join(
    _leg_body(cfg, n, float(xs[i // 2]), hy if n[0] == 'L' else -hy, -hz)
    for i, n in enumerate(names)
  )
  joint_names = ('hip',) if cfg.hip == 'hinge' else ('pitch', 'roll')
  acts = ''.join(
    f'<velocity name="{n}_{j}" joint="{n}_{j}" kv="{cfg.servo_kv:g}" ctrllimited="true" '
    f'ctrlrange="{-cfg.max_speed:.6g} {cfg.max_speed:.6g}" forcelimited="true" '
    f'forcerange="{-cfg.torque_limit:g} {cfg.torque_limit:g}"/>'
    for n in names
    for j in joint_names
  )
  solver_name = solver.upper() if solver == 'cg' else 'Newton'
  integrator_name = 'Euler' if integrator == 'euler' else integrator
  xml = f"""<mujoco model="table{cfg.legs}_{cfg.hip}">
  <option timestep="{dt:g}" iterations="{iterations}" ls_iterations="{ls_iterations}"
          solver="{solver_name}" integrator="{integrator_name}"
          cone="{cone}"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  {_mjx_culling(cfg, terrain)}
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"
          friction="{cfg.friction:g} 0.005 0.0001" {WORLD_CONTACT}/>
    {_bumps(terrain, cfg.foot)}
    <body name="torso" pos="0 0 {z0:.6g}">
      <camera name="track" mode="trackcom" pos="-1.5 -3.5 2.0" xyaxes="0.92 -0.39 0 0.2 0.48 0.85"/>
      <freejoint name="root"/>
      <geom name="torso" type="box" size="{_v(hx, hy, hz)}" mass="{cfg.body_mass:g}"
            rgba="0.3 0.5 0.8 1" {ROBOT_CONTACT}/>
      {legs}
    </body>
  </worldbody>
  <actuator>{acts}</actuator>
</mujoco>
"""
  # The free joint takes qpos 0..6 and qvel 0..5; leg joints follow in body order.
  nj = len(joint_names)
  qpos_adr = 7 + np.arange(len(names) * nj).reshape(len(names), nj)
  dof_adr = 6 + np.arange(len(names) * nj).reshape(len(names), nj)
  return RobotSpec(xml, names, joint_names, qpos_adr, dof_adr, z0)


def compile_model(spec: RobotSpec):
  """The MjModel of a spec (imports mujoco lazily so that config-only users need not)."""
  import mujoco

  m = mujoco.MjModel.from_xml_string(spec.xml)
  # Checks the index layout assumed above against the compiled model.
  for i, n in enumerate(spec.leg_names):
    for j, jn in enumerate(spec.joint_names):
      jid = m.joint(f'{n}_{jn}').id
      assert m.jnt_qposadr[jid] == spec.qpos_adr[i, j], (n, jn)
      assert m.jnt_dofadr[jid] == spec.dof_adr[i, j], (n, jn)
  return m
