"""sim/solver.py: the exact line search and the small SPD solves of the default MJX step.

Against brute force and numpy here; against the C engine (one step to float64 round-off, the
hand-designed controllers' fitness) in tests/test_backends.py, which runs the default step.
"""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjxevo.sim import mjx_step, solver

sys.path.insert(0, str(Path(__file__).parent))
from test_backends import _sliding_state  # noqa: E402


def _cost(alpha, jaref, jv, d, always, g1, g2):
  x = jaref[None, :] + alpha[:, None] * jv[None, :]
  act = (x < 0) | always[None, :]
  return g1 * alpha + g2 * alpha**2 + 0.5 * np.sum(np.where(act, d * x * x, 0.0), axis=1)


@pytest.mark.parametrize('seed', range(6))
def test_exact_step_is_the_minimiser(seed):
  """Random piecewise quadratics (48 rows, some rows equality, some with Jv = 0): the step
  is the grid minimiser to its spacing, and no grid point costs less."""
  r = np.random.default_rng(seed)
  n = 48
  jaref, jv = r.normal(size=n), r.normal(size=n) * (r.random(n) > 0.2)
  d = r.random(n) * 10
  always = np.arange(n) < (seed % 3)
  g1, g2 = r.normal() * 5, r.random() + 0.01
  with jax.enable_x64(True):
    alpha = float(solver.exact_step(*map(jnp.asarray, (jaref, jv, d, always)), g1, g2))
  grid = np.linspace(alpha - 5, alpha + 5, 200_001)
  costs = _cost(grid, jaref, jv, d, always, g1, g2)
  assert abs(grid[np.argmin(costs)] - alpha) <= 1e-4
  assert _cost(np.array([alpha]), jaref, jv, d, always, g1, g2)[0] <= costs.min() + 1e-12


def test_exact_step_without_direction_is_zero():
  z = jnp.zeros(4)
  assert float(solver.exact_step(z, z, jnp.ones(4), z > 1, 0.0, 0.0)) == 0.0


@pytest.mark.parametrize('method', solver.METHODS)
@pytest.mark.parametrize('n', [10, 13])  # 13: a last block smaller than the others
def test_spd_solve(method, n):
  r = np.random.default_rng(n)
  q = r.normal(size=(n, n))
  a, b = q @ q.T + np.eye(n), r.normal(size=n)
  with jax.enable_x64(True):
    x = np.asarray(solver.spd_solve(jnp.asarray(a), jnp.asarray(b), method))
  np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-9, atol=1e-12)


def test_spd_solve_refuses_unknown_method():
  with pytest.raises(ValueError, match="'block2'"):
    solver.spd_solve(jnp.eye(2), jnp.ones(2), 'lu')


def test_supports_refuses_elliptic_cones():
  exp, m, _ = _sliding_state()
  m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
  assert 'pyramidal' in solver.supports(m)
  with pytest.raises(ValueError, match='pyramidal'):
    mjx_step.make_step(m, 'exact')


def test_converged_solves_agree_with_mjx_s():
  """Converged (100 Newton iterations, MJX's search capped at 50), float64, feet sliding:
  the exact search and MJX's zoom search reach the same accelerations, and both are the C
  engine's (the default step's agreement at 4 iterations: tests/test_backends.py)."""
  exp, m, d = _sliding_state()  # at the C engine's 100/50
  ref = mujoco.MjData(m)
  ref.qpos[:], ref.qvel[:], ref.ctrl[:] = d.qpos, d.qvel, d.ctrl
  ref.qacc_warmstart[:] = d.qacc_warmstart
  mujoco.mj_step(m, ref)
  with jax.enable_x64(True):
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    # block3 (nv = 10: blocks of 3, 3, 3, 1) also solves M⁻¹·qfrc_smooth itself.
    out = {
      ls: np.asarray(jax.jit(mjx_step.make_step(m, *ls.split('-')))(mx, dx).qvel)
      for ls in ('exact', 'mjx', 'exact-block3')
    }
  assert np.max(np.abs(out['exact'] - out['mjx'])) < 1e-10
  assert np.max(np.abs(out['exact'] - ref.qvel)) < 1e-10  # measured 4.5e-14
  assert np.max(np.abs(out['exact-block3'] - ref.qvel)) < 1e-10
