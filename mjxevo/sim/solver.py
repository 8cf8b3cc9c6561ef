"""MJX's Newton constraint solver as straight-line code (``linesearch='exact'``).

Why: on the GPU the MJX step is a long chain of small kernels, most of them the line
search (measured, with what each change below gained: benchmarks/NOTES.md §2b–§2e). MJX's
zoom search (mjx/_src/solver.py ``_linesearch``) is a scan of ``ls_iterations`` trips, each
a ``lax.cond`` that under vmap computes every trip for every robot, and the Newton loop
around it is a ``while_loop`` whose every trip is a host round trip. Here both become
straight-line code:

- **Exact line search.** With pyramidal cones and no friction loss, the solver's cost
  along the search direction p is a convex piecewise quadratic in the step α
  (MuJoCo's Newton solver, engine_solver.c, minimises the same function):
  f(α) = gauss(α) + Σ_i ½ D_i (Jaref_i + α Jv_i)² [Jaref_i + α Jv_i < 0], with
  equality rows always active. Its derivative is piecewise linear and non-decreasing,
  with breaks at b_i = −Jaref_i / Jv_i. Evaluating the derivative at every break (an
  (nefc × nefc) elementwise product and sum: one fused kernel) brackets the minimiser
  between two adjacent breaks, where the active set is fixed and the derivative linear:
  one division gives the minimiser. MJX's and the C engine's searches stop within a
  tolerance of the same point (``ls_tolerance``), so this is the limit they approach.
- **Fixed trip count.** The Newton loop runs ``iterations`` trips, unrolled up to
  ``UNROLL_MAX``; a robot whose solve has converged (MJX's own tests: improvement or
  gradient below ``tolerance``) keeps its solution, as under MJX's vmapped ``while_loop``,
  which also computes every trip for every robot of the batch until the slowest converges.
- **Small SPD solves by elimination** (``linsolve``, :func:`spd_solve`): the Newton
  Hessians, and the implicit integrator's matrix in mjx_step.physics_step, without
  cuSOLVER/cuBLAS calls and their pointer set-up; with the block eliminations (the GPU
  default 'block4') also MJX's own factorisation of M.

Everything else — warm start, constraint update, the Hessian's terms, the convergence
tests — is MJX's own code (``mujoco.mjx._src.solver``, mujoco-mjx 4.1's: mjxevo.sim refuses
another release), so the solution differs from MJX's only by where the line search stops
and by round-off: in float64 at 100 iterations both are ``mj_step``'s to 1e-13
(tests/test_solver.py).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import solver as _mjx
from mujoco.mjx._src import support as _support
from mujoco.mjx._src.types import DisableBit

# The methods spd_solve takes: sim.linsolve's values less 'auto', which mjx_step.solvers
# resolves (tests/test_solver.py checks the two lists agree).
METHODS = ('elimination', 'block2', 'block3', 'block4', 'cholesky')


# Newton loops of at most this many trips are unrolled (the project's 4; a GPU then runs the
# step as one chain of kernels); longer ones are a scan, which compiles once.
UNROLL_MAX = 8


def supports(mj_model) -> str | None:
  """None if the exact line search applies to this model, else why not (one line)."""
  if mj_model.opt.solver != mujoco.mjtSolver.mjSOL_NEWTON:
    return 'sim.linesearch=exact needs sim.solver=newton'
  if mj_model.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:
    return (
      'sim.linesearch=exact needs sim.cone=pyramidal (an elliptic cone is not piecewise quadratic)'
    )
  if np.any(mj_model.dof_frictionloss > 0) or np.any(mj_model.tendon_frictionloss > 0):
    return (
      'sim.linesearch=exact does not support friction loss (its cost is not piecewise quadratic)'
    )
  return None


def exact_step(jaref, jv, efc_d, always, g1, g2):
  """argmin over α of g1 α + g2 α² + Σ_i ½ D_i (Jaref_i + α Jv_i)² [active_i(α)].

  ``always``: rows that are active whatever their sign (equality rows). One robot; vmap
  for more. Returns 0 where the direction is zero (g2 = 0 and no constraint slope).
  """
  djv = efc_d * jv
  dtype = jaref.dtype

  def slope(alpha):  # f'(α) at each α of a vector
    x = jaref[None, :] + alpha[:, None] * jv[None, :]
    act = (x < 0) | always[None, :]
    return g1 + 2 * g2 * alpha + jnp.sum(jnp.where(act, djv[None, :] * x, 0.0), axis=-1)

  breaks = (jv != 0) & ~always
  b = jnp.where(breaks, -jaref / jnp.where(breaks, jv, 1), 0.0)
  s = slope(b)
  inf = jnp.asarray(jnp.inf, dtype)
  lo = jnp.max(jnp.where(breaks & (s <= 0), b, -inf))
  hi = jnp.min(jnp.where(breaks & (s >= 0), b, inf))
  # A point strictly between lo and hi, where no row changes sides; the offset of 1 (or
  # |bound|, so that it is not lost to rounding) only picks the side of a single bound.
  fin_lo, fin_hi = jnp.isfinite(lo), jnp.isfinite(hi)
  mid = jnp.where(
    fin_lo & fin_hi,
    0.5 * (lo + hi),
    jnp.where(
      fin_lo,
      lo + jnp.maximum(1.0, jnp.abs(lo)),
      jnp.where(fin_hi, hi - jnp.maximum(1.0, jnp.abs(hi)), 0.0),
    ),
  )
  act = ((jaref + mid * jv) < 0) | always
  a = g1 + jnp.sum(jnp.where(act, djv * jaref, 0.0))
  c = 2 * g2 + jnp.sum(jnp.where(act, djv * jv, 0.0))
  alpha = jnp.where(c > 0, -a / jnp.where(c > 0, c, 1), 0.0)
  # Rounding may put the linear piece's root a hair outside its bracket.
  return jnp.clip(alpha, lo, hi)


def spd_solve(a, b, method: str = 'elimination'):
  """x with a x = b for one small symmetric positive definite matrix (vmap for more).

  ``method``, one of :data:`METHODS`: 'cholesky': jax.scipy's factor and solve, as MJX
  (on the GPU cuSOLVER's batched potrf and cuBLAS's trsm). 'elimination': Gauss–Jordan on
  [a | b] without pivoting (stable for SPD matrices), one fused rank-one update per column:
  nv kernels. 'blockK': the same elimination K columns at a time (:func:`_eliminate`),
  ⌈nv/K⌉ kernels, each heavier. All give x up to round-off; which is fastest depends on the
  device and the batch (mjx_step.solvers picks for 'auto'). ValueError (one line) for
  another ``method``.
  """
  n = a.shape[-1]
  if method == 'cholesky':
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b)
  if method == 'elimination':
    block = 1
  elif method in ('block2', 'block3', 'block4'):
    block = int(method[-1])
  else:
    raise ValueError(f'sim.linsolve={method!r}: allowed ' + ', '.join(map(repr, METHODS)))
  aug = jnp.concatenate([a, b[:, None]], axis=1)
  if block == 1:  # its own loop, so that runs made with it resume bitwise
    rows = jnp.arange(n)[:, None]
    for k in range(n):
      row = aug[k] / aug[k, k]
      aug = jnp.where(rows == k, row[None, :], aug - aug[:, k : k + 1] * row[None, :])
    return aug[:, n]
  for k in range(0, n, block):
    aug = _eliminate(aug, k, min(block, n - k))
  return aug[:, n]


def _eliminate(aug, k: int, size: int):
  """One Gauss–Jordan step on [a | b] for pivot columns k … k+size−1 at once.

  The pivot block P (a principal block of a Schur complement of an SPD matrix: SPD itself)
  is inverted on its scalars, its rows become P⁻¹·rows and every other row loses
  Σ_p aug[i, k+p]·(P⁻¹·rows)_p. Written as elementwise arithmetic on slices, with no
  matrix products, so that XLA fuses the whole step into one kernel: one launch per block
  instead of one per column. The kernel recomputes P⁻¹ and the pivot rows for every entry
  it writes, so it is heavier than a column's: larger blocks pay where launches dominate
  less, i.e. at larger batches.
  """
  cols = range(k, k + size)
  pinv = _small_inverse([[aug[i, j] for j in cols] for i in cols])
  rows = [sum(pinv[p][q] * aug[k + q] for q in range(size)) for p in range(size)]
  new = aug - sum(aug[:, k + p : k + p + 1] * rows[p][None, :] for p in range(size))
  index = jnp.arange(aug.shape[0])[:, None]
  for p in range(size):
    new = jnp.where(index == k + p, rows[p][None, :], new)
  return new


def _small_inverse(p):
  """Inverse of a size ≤ 4 SPD matrix given as nested lists of scalars, by Gauss–Jordan
  on the scalars (straight-line scalar arithmetic that fuses into its consumer)."""
  size = len(p)
  a = [list(r) for r in p]
  inv = [
    [jnp.ones_like(p[0][0]) if i == j else jnp.zeros_like(p[0][0]) for j in range(size)]
    for i in range(size)
  ]
  for c in range(size):
    piv = 1 / a[c][c]
    a[c] = [x * piv for x in a[c]]
    inv[c] = [x * piv for x in inv[c]]
    for r in range(size):
      if r != c:
        f = a[r][c]
        a[r] = [x - f * y for x, y in zip(a[r], a[c])]
        inv[r] = [x - f * y for x, y in zip(inv[r], inv[c])]
  return inv


def _update_gradient(m: mjx.Model, d: mjx.Data, ctx: _mjx.Context, linsolve: str):
  """MJX's _update_gradient for Newton and pyramidal cones, its solve by spd_solve."""
  impl = d._impl
  grad = ctx.Ma - d.qfrc_smooth - ctx.qfrc_constraint
  h = (impl.efc_J.T * impl.efc_D * ctx.active) @ impl.efc_J
  h = _support.full_m(m, d) + h
  h = 0.5 * (h + h.T)  # as MJX: symmetric to round-off before the factorisation
  return ctx.replace(grad=grad, Mgrad=spd_solve(h, grad, linsolve))


def _linesearch(m: mjx.Model, d: mjx.Data, ctx: _mjx.Context) -> _mjx.Context:
  """MJX's _linesearch (same quadratics, same update), with the step from exact_step."""
  impl = d._impl
  mv = _support.mul_m(m, d, ctx.search)
  jv = impl.efc_J @ ctx.search
  # The Gauss term along the line, as MJX's quad_gauss[1:] (solver.py).
  g1 = jnp.dot(ctx.search, ctx.Ma) - jnp.dot(ctx.search, d.qfrc_smooth)
  g2 = 0.5 * jnp.dot(ctx.search, mv)
  always = jnp.arange(ctx.Jaref.shape[0]) < impl.ne + impl.nf
  alpha = exact_step(ctx.Jaref, jv, impl.efc_D, always, g1, g2)
  return ctx.replace(
    qacc=ctx.qacc + alpha * ctx.search, Ma=ctx.Ma + alpha * mv, Jaref=ctx.Jaref + alpha * jv
  )


def solve(m: mjx.Model, d: mjx.Data, linsolve: str = 'elimination') -> mjx.Data:
  """mjx._src.solver.solve for Newton and pyramidal cones: exact line search, the Newton
  loop unrolled to ``m.opt.iterations`` trips, the Newton systems solved by spd_solve."""
  opt = m.opt

  def unfinished(ctx):  # MJX's cond, less the trip count (the loop is unrolled)
    improvement = _mjx._rescale(m, d, ctx.prev_cost - ctx.cost)
    gradient = _mjx._rescale(m, d, _mjx.math.norm(ctx.grad))
    return (improvement >= opt.tolerance) & (gradient >= opt.tolerance)

  def body(ctx):  # MJX's body for Newton
    ctx = _linesearch(m, d, ctx)
    ctx = _mjx._update_constraint(m, d, ctx)
    ctx = _update_gradient(m, d, ctx, linsolve)
    return ctx.replace(search=-ctx.Mgrad, solver_niter=ctx.solver_niter + 1)

  # MJX's warm start, less one of its three Context.create: the context of the qacc chosen
  # is the one already made for it (it depends on d only through qacc), so it is selected.
  ctx = _mjx.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
  if not opt.disableflags & DisableBit.WARMSTART:
    warm = _mjx.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
    ctx = jax.tree.map(functools.partial(jnp.where, warm.cost < ctx.cost), warm, ctx)
  d = d.replace(qacc=ctx.qacc)

  ctx = _update_gradient(m, d, ctx, linsolve)
  ctx = ctx.replace(search=-ctx.Mgrad)  # as Context.create: the preconditioned gradient

  def trip(ctx, _=None):
    go = unfinished(ctx)
    new = body(ctx)
    return jax.tree.map(lambda n, o: jnp.where(go, n, o), new, ctx), None

  if opt.iterations <= UNROLL_MAX:
    for _ in range(int(opt.iterations)):
      ctx, _ = trip(ctx)
  else:  # e.g. MuJoCo's default 100 (tests): a scan, not a hundred copies to compile
    ctx, _ = jax.lax.scan(trip, ctx, None, length=int(opt.iterations))

  return d.tree_replace(
    {
      'qfrc_constraint': ctx.qfrc_constraint,
      'qacc': ctx.qacc,
      '_impl.efc_force': ctx.efc_force,
    }
  )
