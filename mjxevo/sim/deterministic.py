"""Tree sums in a fixed order, for a step that repeats bit for bit on a GPU (issue 21).

MJX sums every body's children into their parent (``scan.body_tree(..., reverse=True)``)
with ``jax.ops.segment_sum``, a float scatter-add. A GPU runs a scatter-add with atomic
adds, whose order is not fixed, so one program may round a sum differently from run to
run, and contact dynamics amplify the last bit over an episode. These sums are the only
float scatter-adds of mjxevo's step (the census of its lowered program:
``python -m benchmarks.scatter_census``; benchmarks/NOTES.md §10): ``smooth.com_pos``
(subtree masses and mass-weighted centres), ``smooth.crb`` (composite inertias) and
``smooth.rne`` (the bodies' forces, child to parent). :data:`smooth` is MJX's ``smooth``
module with those three functions made to sum in a fixed order: each parent's children
added one after another, in body order, by gathers and adds whose operands are static
(the kinematic tree is a constant of the compiled step). That is the order a serial
scatter takes them, but XLA's CPU passes turn most of MJX's scatters into reductions of
their own order, so on the CPU the step agrees with the plain one to float32 round-off,
not to the bit (tests/test_determinism.py); hence sim.deterministic is off by default.

Override of mujoco-mjx 4.1 internals (mjxevo.sim refuses another release at import): the
three functions and ``scan.body_tree`` are MJX's own code objects, rebound to other
globals (``jax`` in body_tree, whose ``jax.ops.segment_sum`` becomes :func:`segment_sum`;
``scan`` in smooth, whose ``body_tree`` becomes that one), not copies of their source. On
an upgrade, :func:`_check` fails at import if a name they read is gone, and
tests/test_determinism.py fails if a float scatter-add is left in the step.
"""

from __future__ import annotations

import functools
import types

import jax
import jax.numpy as jnp
import numpy as np
from mujoco.mjx._src import scan as _scan
from mujoco.mjx._src import smooth as _smooth


def segment_sum(data, segment_ids, num_segments, **unused):
  """``jax.ops.segment_sum`` for static ``segment_ids`` (numpy): segment s is the sum of
  the rows of ``data`` whose id is s, added in row order, written as static slices and adds
  (no scatter, no gather: XLA fuses them into one elementwise kernel). A segment without
  rows is 0. ``unused``: segment_sum's hints (sortedness, bucket size), which change
  nothing here."""
  del unused
  ids = np.asarray(segment_ids)
  if ids.ndim != 1 or ids.shape[0] != data.shape[0]:
    raise ValueError(f'segment_sum: ids of shape {ids.shape} for data of shape {data.shape}')
  zero = jnp.zeros(data.shape[1:], data.dtype)
  out = []
  for s in range(num_segments):
    rows = [data[int(i)] for i in np.flatnonzero(ids == s)]
    out.append(functools.reduce(lambda a, b: a + b, rows) if rows else zero)
  return jnp.stack(out)


class _Rebound:
  """A module seen through some of its attributes replaced (no global state changes)."""

  def __init__(self, module, **replaced):
    self._module = module
    self.__dict__.update(replaced)

  def __getattr__(self, name):
    return getattr(self._module, name)


def _rebind(fn, **names):
  """``fn`` (a plain function) with the module globals ``names`` replaced."""
  out = types.FunctionType(
    fn.__code__, {**fn.__globals__, **names}, fn.__name__, fn.__defaults__, fn.__closure__
  )
  out.__kwdefaults__ = fn.__kwdefaults__
  return functools.update_wrapper(out, fn)


def _names(code) -> set[str]:
  """The global and attribute names a code object and its nested functions read."""
  out = set(code.co_names)
  for c in code.co_consts:
    if isinstance(c, types.CodeType):
      out |= _names(c)
  return out


def _check():
  """The names the rebinding relies on, as mujoco-mjx 4.1 spells them (one line if not)."""
  need = {
    'scan.body_tree': (_scan.body_tree, {'jax', 'ops', 'segment_sum'}),
    'smooth.com_pos': (_smooth.com_pos, {'scan', 'body_tree'}),
    'smooth.crb': (_smooth.crb, {'scan', 'body_tree'}),
    'smooth.rne': (_smooth.rne, {'scan', 'body_tree'}),
  }
  for name, (fn, names) in need.items():
    missing = names - _names(fn.__code__)
    if missing:
      raise ImportError(
        f'mjxevo.sim.deterministic: MJX {name} no longer reads {sorted(missing)}; '
        'the fixed-order tree sums need updating for this mujoco-mjx'
      )


_check()

body_tree = _rebind(
  _scan.body_tree, jax=_Rebound(jax, ops=_Rebound(jax.ops, segment_sum=segment_sum))
)
_fixed_scan = _Rebound(_scan, body_tree=body_tree)

# MJX's smooth module, its three child-to-parent sums in a fixed order; mjx_step.forward
# takes it in place of ``mujoco.mjx._src.smooth``.
smooth = _Rebound(
  _smooth,
  com_pos=_rebind(_smooth.com_pos, scan=_fixed_scan),
  crb=_rebind(_smooth.crb, scan=_fixed_scan),
  rne=_rebind(_smooth.rne, scan=_fixed_scan),
)


def resolve(value: str, platform: str | None = None) -> bool:
  """Whether ``sim.deterministic``'s ``value`` ('auto', 'on', 'off') turns the fixed-order
  sums on for a device of ``platform`` (default: JAX's default backend). 'auto': on for a
  GPU, where the plain step does not repeat; off elsewhere, where it does (a serial
  scatter), so a CPU run keeps the results of the runs made before the option existed.
  ValueError (one line) for another value."""
  if value not in ('auto', 'on', 'off'):
    raise ValueError(f"sim.deterministic={value!r}: allowed 'auto', 'on', 'off'")
  if value == 'auto':
    return (platform or jax.default_backend()) in ('gpu', 'cuda', 'rocm')
  return value == 'on'
