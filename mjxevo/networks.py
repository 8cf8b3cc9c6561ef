"""Genome layout and the symmetry-tied network builder (§3.3–3.4, Figure 5).

One module per cell: for each joint of the cell's leg, one output unit reading only its
own ``H`` hidden units (H = 2 in the paper), each hidden unit reading every input the
module gets. Hidden and output units are sigmoids with a bias and a slope,
``σ(slope · (w·x + bias))``; input units compute nothing. The module of cell i reads the
joint angles of the cells in row i of the cell system's input permutation, in F's
argument order (eq. 1): the first module reads them in plain order, the others permuted.

A genome is a flat float32 array. Non-modular: all C modules (C·M floats). Modular: only
the first module (M floats), tied over all cells — exactly 1/C of the non-modular size.
Both networks have the same architecture and input wiring, so a non-modular genome made
of C copies of a modular genome is the same network (a property the tests use).

Continuously rotating hinge angles are presented wrapped to (−π, π] (``atan2(sin, cos)``),
the natural chart of a full-rotation joint; limited joints are unaffected by the wrap.
A limited joint's angle may also be mapped affinely from its range onto the hinge's chart,
(−π, π] (``Layout.input_scale``, ``controller.input_scale=range``; the paper says only that
the inputs are the joint angles, not in what units, §3.3): the map is folded into the first
layer's weights and biases by ``build``, so every backend that evaluates the Net gets it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

WEIGHT, BIAS, SLOPE = 0, 1, 2  # parameter types, one mutation operator each (§4.1)


@dataclass(frozen=True)
class Layout:
  """Static shape of a controller network; decides compilation, so it is not traced."""

  perm: tuple[tuple[int, ...], ...]  # (C, A) cells read by each cell's module
  cell_leg: tuple[int, ...]  # (C,) the robot leg index of each cell
  n_joints: int  # J: joints per leg = outputs per module
  hidden: int = 2  # H: hidden units per output (Figure 5)
  modular: bool = True
  # (J,) per joint: the network reads input_scale · (angle − input_offset); () is the
  # identity (hinge joints, and controller.input_scale=raw).
  input_offset: tuple[float, ...] = ()
  input_scale: tuple[float, ...] = ()

  @property
  def n_cells(self) -> int:
    return len(self.perm)

  @property
  def n_inputs(self) -> int:
    return len(self.perm[0]) * self.n_joints

  @property
  def module_size(self) -> int:
    """Per output: H·inputs weights, H biases, H slopes, H out-weights, 1 bias, 1 slope."""
    return self.n_joints * (self.hidden * (self.n_inputs + 3) + 2)

  @property
  def genome_size(self) -> int:
    return self.module_size * (1 if self.modular else self.n_cells)

  def param_types(self) -> np.ndarray:
    """(genome_size,) WEIGHT/BIAS/SLOPE code of every genome entry."""
    H, I = self.hidden, self.n_inputs
    per_output = np.concatenate(
      [
        np.full(H * I, WEIGHT),
        np.full(H, BIAS),
        np.full(H, SLOPE),
        np.full(H, WEIGHT),
        [BIAS],
        [SLOPE],
      ]
    )
    module = np.tile(per_output, self.n_joints)
    return np.tile(module, 1 if self.modular else self.n_cells).astype(np.int32)


def make_layout(
  system, robot_legs: tuple[str, ...], n_joints: int, hidden: int, modular: bool, joint_ranges=None
) -> Layout:
  """The Layout of a cell system's network (§3.4) for a robot's legs (``robot_legs``, in
  the robot's order), ``n_joints`` joints per leg and ``hidden`` hidden units per output.

  ``joint_ranges``: (J,) (lo, hi) in radians of each limited joint, mapped onto the
  hinge's input chart (−π, π]; None (or a None entry: an unlimited joint) leaves it raw."""
  perm = system.input_permutation()
  offset, scale = (), ()
  if joint_ranges is not None and any(r is not None for r in joint_ranges):
    if len(joint_ranges) != n_joints:
      raise ValueError(f'joint_ranges has {len(joint_ranges)} entries, expected {n_joints}')
    offset = tuple(0.0 if r is None else 0.5 * (r[0] + r[1]) for r in joint_ranges)
    scale = tuple(1.0 if r is None else 2 * np.pi / (r[1] - r[0]) for r in joint_ranges)
  return Layout(
    tuple(map(tuple, perm.tolist())),
    tuple(system.leg_order(robot_legs).tolist()),
    n_joints,
    hidden,
    modular,
    offset,
    scale,
  )


class Net(NamedTuple):
  """Expanded network, one row per cell: the pytree the controller evaluates."""

  w1: jax.Array  # (C, J, H, I)
  b1: jax.Array  # (C, J, H)
  s1: jax.Array  # (C, J, H)
  w2: jax.Array  # (C, J, H)
  b2: jax.Array  # (C, J)
  s2: jax.Array  # (C, J)


def build(layout: Layout, genome: jax.Array) -> Net:
  """Expands a genome into the network; modular genomes are tied over all cells (§3.4)."""
  C, J, H, I = layout.n_cells, layout.n_joints, layout.hidden, layout.n_inputs
  if genome.shape != (layout.genome_size,):
    raise ValueError(f'genome has shape {genome.shape}, expected ({layout.genome_size},)')
  modules = genome.reshape(1 if layout.modular else C, J, H * (I + 3) + 2)
  modules = jnp.broadcast_to(modules, (C, J, modules.shape[-1]))
  o = np.cumsum([0, H * I, H, H, H, 1, 1])
  w1, b1 = modules[..., o[0] : o[1]].reshape(C, J, H, I), modules[..., o[1] : o[2]]
  if layout.input_scale:
    # w·k(x − c) + b = (w·k)·x + (b − Σ w·k·c): the input map folded into the first layer.
    A = len(layout.perm[0])
    k = np.tile(np.asarray(layout.input_scale, np.float32), A)  # (I,), input order a·J + j
    kc = k * np.tile(np.asarray(layout.input_offset, np.float32), A)
    b1 = b1 - jnp.einsum('cjhi,i->cjh', w1, kc, precision=jax.lax.Precision.HIGHEST)
    w1 = w1 * k
  return Net(
    w1=w1,
    b1=b1,
    s1=modules[..., o[2] : o[3]],
    w2=modules[..., o[3] : o[4]],
    b2=modules[..., o[4]],
    s2=modules[..., o[5]],
  )


def as_nonmodular(layout: Layout, genomes: jax.Array) -> jax.Array:
  """(..., genome_size) genomes as non-modular genomes of the same networks (..., C·M).

  A modular genome is its module tiled over the C cells (§3.4: the module is replicated);
  ``build`` of the non-modular layout then gives the same Net, value for value.
  """
  return (
    jnp.tile(genomes, (1,) * (genomes.ndim - 1) + (layout.n_cells,)) if layout.modular else genomes
  )


def wrap_angle(a: jax.Array) -> jax.Array:
  """Angles in (−π, π], the network's input chart (this module's docstring)."""
  return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def apply(layout: Layout, net: Net, angles: jax.Array) -> jax.Array:
  """Network outputs in (0, 1), shape (legs, J), from joint angles (legs, J)."""
  x = wrap_angle(angles)[np.asarray(layout.cell_leg)]  # (C, J): each cell's own leg state
  inputs = x[np.asarray(layout.perm)].reshape(layout.n_cells, -1)  # (C, I), eq. (1) order
  pre = jnp.einsum('cjhi,ci->cjh', net.w1, inputs, precision=jax.lax.Precision.HIGHEST)
  h = jax.nn.sigmoid(net.s1 * (pre + net.b1))
  out = jax.nn.sigmoid(net.s2 * (jnp.sum(net.w2 * h, axis=-1) + net.b2))  # (C, J)
  # Cells to legs: cell c drives leg cell_leg[c].
  return jnp.zeros_like(out).at[np.asarray(layout.cell_leg)].set(out)


def init_genomes(key: jax.Array, layout: Layout, n: int, init_weight: float) -> jax.Array:
  """§4.1: weights uniform in [−init_weight, init_weight], biases 0, slopes 1."""
  types = jnp.asarray(layout.param_types())
  w = jax.random.uniform(key, (n, layout.genome_size), jnp.float32, -init_weight, init_weight)
  return jnp.where(types == WEIGHT, w, jnp.where(types == BIAS, 0.0, 1.0)).astype(jnp.float32)
