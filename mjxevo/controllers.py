"""Controllers: evolved networks (§3.3–3.4) and the hand-designed open-loop gait (§3.2).

A Controller turns a genome into per-step velocity commands for the robot's servos:
``prepare(genome)`` once per episode (the jitted network builder), then
``act(params, t, angles)`` every step. The hand-designed controller has an empty genome.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import networks, symmetry
from mjxevo.config import Config, ConfigError, ControllerConfig, choices
from mjxevo.robots.table import RobotSpec

# §4.5 hand-designed gait of the universal hip, as fractions of the joint ranges: the pitch
# swings ±PITCH_AMPLITUDE·pitch_range and the roll rises from 0 to ROLL_PEAK·roll_range.
# Tuned on CPU MuJoCo over pitch {0.6…1.0} × roll {0.2…1.0} × period {0.75…3 s}: 0.8 / 0.4
# at 1 s walks 34 m in 60 s nearly straight, and its neighbours in that grid 31–39 m; a
# higher roll peak lifts the feet longer than the trot needs and loses ground, a full
# pitch swing rams the ±30° stops.
PITCH_AMPLITUDE = 0.8
ROLL_PEAK = 0.4


@dataclass(frozen=True)
class Controller:
  kind: str
  genome_size: int
  param_types: np.ndarray  # (genome_size,) WEIGHT/BIAS/SLOPE codes
  init: Callable[[jax.Array, int], jax.Array]  # (key, n) -> (n, genome_size)
  prepare: Callable[[jax.Array], Any]  # genome -> params pytree
  act: Callable[[Any, jax.Array, jax.Array], jax.Array]  # (params, t, angles (L,J)) -> (L·J,)
  layout: networks.Layout | None = None
  max_speed: float | None = None  # a network's commands span ±max_speed rad/s (robot.max_speed)


def joint_ranges(cfg: Config, spec: RobotSpec):
  """(J,) (lo, hi) radians of each limited joint as the network's inputs see them, or None.

  ``controller.input_scale=range``: a limited joint's range is mapped onto the hinge's input
  chart (−π, π] (networks.make_layout), so that its input spans what a rotating hinge's
  does; the paper says that the inputs are the joint angles (§3.3), not in what units.
  Hinge joints are never rescaled: their chart is already (−π, π].
  """
  if cfg.controller.input_scale == 'raw' or spec.joint_names == ('hip',):
    return None
  p, r = np.radians(cfg.robot.pitch_range_deg), np.radians(cfg.robot.roll_range_deg)
  ranges = {'pitch': (-p, p), 'roll': (0.0, r)}  # §4.5, robots/table.py
  return tuple(ranges[j] for j in spec.joint_names)


def network_controller(cfg: Config, spec: RobotSpec, system: symmetry.CellSystem) -> Controller:
  modular = cfg.controller.kind == 'modular'
  layout = networks.make_layout(
    system,
    spec.leg_names,
    spec.n_joints,
    cfg.controller.hidden_per_output,
    modular,
    joint_ranges(cfg, spec),
  )
  vmax = cfg.robot.max_speed

  def act(net, t, angles):
    del t  # §3.3: the networks see only joint angles
    out = networks.apply(layout, net, angles)
    return (vmax * (2.0 * out - 1.0)).reshape(-1)  # (0,1) → desired velocity in ±vmax

  return Controller(
    kind=cfg.controller.kind,
    genome_size=layout.genome_size,
    param_types=layout.param_types(),
    init=lambda key, n: networks.init_genomes(key, layout, n, cfg.evolution.init_weight),
    prepare=lambda g: networks.build(layout, g),
    act=act,
    layout=layout,
    max_speed=vmax,
  )


def hand_controller(cfg: Config, spec: RobotSpec, system: symmetry.CellSystem) -> Controller:
  """§3.2: desired angles as functions of time, tracked by a servo on each joint.

  Hinge legs rotate at constant angular velocity ω = 2π/period (their angles are sawtooth
  waves mod 2π, Figure 4), each leg offset by its cell's phase in ``hand_pattern`` (trot:
  diagonal pairs in phase, half a period apart; hexapod tripod, §4.4: front and rear legs
  of one side with the middle leg of the other). Universal hips (§4.5): the longitudinal
  angle is a sinusoid of ±PITCH_AMPLITUDE of its range and the lateral angle, a quarter
  period behind it, rises to ROLL_PEAK of its range, so the foot lifts outward while it
  swings forward and is down while it pushes back. The servo command is
  ``dθ*/dt + kp · wrap(θ* − θ)``.
  """
  c, r = cfg.controller, cfg.robot
  phase_cell = system.pattern(c.hand_pattern)
  phase = np.zeros(spec.n_legs)
  phase[system.leg_order(spec.leg_names)] = phase_cell
  phase = jnp.asarray(phase, jnp.float32)
  omega = 2 * np.pi / c.hand_period

  def act(_, t, angles):
    arg = omega * t + 2 * np.pi * phase  # (L,)
    if spec.joint_names == ('hip',):
      target = arg[:, None]
      rate = jnp.full_like(target, omega)
    else:
      p_amp = PITCH_AMPLITUDE * np.radians(r.pitch_range_deg)
      r_amp = 0.5 * ROLL_PEAK * np.radians(r.roll_range_deg)
      target = jnp.stack([p_amp * jnp.sin(arg), r_amp * (1 - jnp.cos(arg))], -1)
      rate = jnp.stack([p_amp * omega * jnp.cos(arg), r_amp * omega * jnp.sin(arg)], -1)
    err = networks.wrap_angle(target - angles)
    return (rate + r.hand_kp * err).reshape(-1)

  empty = np.zeros((0,), np.int32)
  return Controller(
    'hand', 0, empty, lambda key, n: jnp.zeros((n, 0), jnp.float32), lambda g: None, act
  )


def make_controller(cfg: Config, spec: RobotSpec) -> Controller:
  """The configured controller; a cell system that does not fit the robot is refused."""
  system = symmetry.from_config(cfg.cell_system, spec.leg_names)
  if cfg.controller.kind == 'hand':
    return hand_controller(cfg, spec, system)
  if cfg.controller.kind in ('modular', 'nonmodular'):
    return network_controller(cfg, spec, system)
  if cfg.controller.kind == 'pair':
    raise ConfigError(
      'controller=pair trains the modular and non-modular controllers as one '
      'batch (mjxevo train); evaluate or benchmark one of them: '
      'controller=modular or controller=nonmodular'
    )
  kinds = ', '.join(repr(k) for k in choices(ControllerConfig, 'kind') if k != 'pair')
  raise ConfigError(f'controller.kind={cfg.controller.kind!r}: allowed: {kinds}')
