"""sim.deterministic (sim/deterministic.py) and sim.backend=warp (issue 21).

The fixed-order tree sums must leave no float scatter-add in the step's program (what a
GPU runs with atomics), agree with MJX's sums to float32 round-off, and change nothing at
the default ('off', and 'auto' on a CPU: the results hash and the step are those of runs
made before the option). MuJoCo Warp needs warp-lang and a GPU; here only its one-line
error is checked.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import small_config
from mujoco import mjx
from mujoco.mjx import warp as mjxw

from benchmarks import scatter_census
from mjxevo import config, train
from mjxevo.robots import table
from mjxevo.sim import deterministic, mjx_rollout, mjx_step

# Config().results_hash() before sim.deterministic existed (main at fa72c6d): the default
# 'off' must keep every recorded run's hashes.
DEFAULT_RESULTS_HASH = 'bfa76c03d949a286'


def test_segment_sum_is_jax_s():
  """Static ids, unsorted, one segment left empty: the same sums as jax.ops.segment_sum
  (bitwise for integers; floats added in row order)."""
  ids = np.array([2, 0, 2, 2, 0, 3])
  x = jnp.arange(6 * 3, dtype=jnp.int32).reshape(6, 3)
  np.testing.assert_array_equal(
    deterministic.segment_sum(x, ids, 5), jax.ops.segment_sum(x, ids, 5)
  )
  f = jax.random.normal(jax.random.PRNGKey(0), (6, 2, 2))
  got = deterministic.segment_sum(f, ids, 5)
  np.testing.assert_allclose(got, jax.ops.segment_sum(f, ids, 5), rtol=1e-6, atol=1e-7)
  np.testing.assert_array_equal(got[1], 0.0)
  np.testing.assert_array_equal(got[2], (f[0] + f[2]) + f[3])  # row order


def test_resolve_by_backend():
  assert deterministic.resolve('auto', 'cpu') is False
  assert deterministic.resolve('auto', 'gpu') is True
  assert deterministic.resolve('on', 'cpu') is True
  assert deterministic.resolve('off', 'gpu') is False
  assert deterministic.resolve('auto') is (jax.default_backend() == 'gpu')
  with pytest.raises(ValueError, match="sim.deterministic='yes': allowed 'auto', 'on', 'off'"):
    deterministic.resolve('yes')


def test_config_default_keeps_hashes_and_validates():
  cfg = config.Config()
  assert cfg.sim.deterministic == 'off'
  assert cfg.results_hash() == DEFAULT_RESULTS_HASH
  on = config.from_dict({'sim': {'deterministic': 'on'}})
  assert on.results_hash() != DEFAULT_RESULTS_HASH
  assert on.resume_hash() != cfg.resume_hash()
  with pytest.raises(config.ConfigError, match="sim.deterministic='maybe'.*'auto', 'on', 'off'"):
    config.from_dict({'sim': {'deterministic': 'maybe'}})


@pytest.fixture(scope='module')
def experiments():
  """Bumps (walls and floor contacts), 0.03 s: {sim.deterministic: Experiment} for the
  CPU default 'auto', 'off' and 'on'."""
  return {
    det: train.make_experiment(
      small_config(terrain={'kind': 'bumps'}, sim={'episode_s': 0.03, 'deterministic': det})
    )
    for det in ('auto', 'off', 'on')
  }


@pytest.fixture(scope='module')
def lowered(experiments):
  """{sim.deterministic: the lowered text of its episode of 4 robots} (traced, not compiled)."""
  out = {}
  for det, exp in experiments.items():
    g = exp.controller.init(jax.random.PRNGKey(0), 4)
    out[det] = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g)).lower(g).as_text(debug_info=True)
  return out


def test_fixed_sums_leave_no_float_scatter_add(lowered):
  """The census finds MJX's tree sums in the plain step (so it can fail) and none once
  they are fixed; the other scatters (integer adds, overwrites) stay."""
  found = {k: scatter_census.scatters(lowered[k]) for k in ('auto', 'on')}
  plain = [s for s in found['auto'] if s.float_add]
  assert len(plain) >= 3
  assert {f.split(':')[0] for s in plain for f in s.where} >= {'scan.py', 'smooth.py'}
  assert [s for s in found['on'] if s.float_add] == []
  assert len(found['on']) == len(found['auto']) - len(plain)


def _moving_state():
  """The quadruped settled on flat ground, then pushed, its servos driven: contacts and
  every tree sum active."""
  exp = train.make_experiment(small_config(sim={'episode_s': 0.03}))
  m = table.compile_model(exp.spec)
  d = mujoco.MjData(m)
  d.qpos[7:] = [0.4, 0.4, -0.3, -0.3]
  for _ in range(100):
    mujoco.mj_step(m, d)
  d.qvel[0:3], d.qvel[3:6] = [0.3, 0.1, -0.05], [0.2, -0.4, 0.5]
  d.ctrl[:] = [0.5, -0.25, 0.25, -0.5]
  mujoco.mj_forward(m, d)
  return m, d


def test_fixed_step_is_the_plain_step_to_round_off():
  """One step from a moving state in contact: what the tree sums feed (subtree centres,
  composite inertias, bias forces, accelerations) and the new state agree to float32
  round-off."""
  m, d = _moving_state()
  mx, dx = mjx.put_model(m), mjx.put_data(m, d)
  new = {det: jax.jit(mjx_step.make_step(m, deterministic=det))(mx, dx) for det in (False, True)}
  for field in ('subtree_com', 'qfrc_bias', 'qacc', 'qpos', 'qvel'):
    a, b = (np.asarray(getattr(new[k], field)) for k in (False, True))
    np.testing.assert_allclose(b, a, rtol=2e-5, atol=2e-5 * np.abs(a).max(), err_msg=field)
  a, b = (np.asarray(new[k]._impl.crb) for k in (False, True))
  np.testing.assert_allclose(b, a, rtol=2e-5, atol=2e-5 * np.abs(a).max(), err_msg='crb')


def test_cpu_default_is_the_plain_step(experiments, lowered):
  """'auto' on the CPU builds the program of 'off' (MJX's own tree sums, as before the
  option), op for op; so CPU results are unchanged (tests/test_strategies.py pins them)."""
  if jax.default_backend() == 'gpu':
    pytest.skip('the CPU default is checked on the CPU backend')
  assert experiments['auto'].sim.episode.deterministic == 'auto'
  assert lowered['auto'] == lowered['off'] != lowered['on']


@pytest.mark.skipif(mjxw.WARP_INSTALLED, reason='warp-lang is installed: no error to check')
def test_warp_backend_without_warp_is_one_line():
  cfg = small_config(sim={'backend': 'warp', 'episode_s': 0.03})
  with pytest.raises(config.ConfigError) as e:
    train.make_experiment(cfg)
  assert str(e.value) == mjx_rollout.WARP_MISSING
  assert str(e.value).startswith('sim.backend=warp needs the warp-lang package')
  assert '\n' not in str(e.value)


@pytest.mark.skipif(
  not (mjxw.WARP_INSTALLED and jax.default_backend() == 'gpu'),
  reason='MuJoCo Warp runs on a CUDA GPU with warp-lang installed (the device scripts: '
  'benchmarks/device_step21.sh)',
)
def test_warp_backend_walks_like_mjx():
  """The hand-designed trot on MuJoCo Warp and on MJX's step: 2 s, 8 robots; the same
  controller and episode, two engines, so the distances agree to a few per cent."""
  out = {}
  for backend in ('mjx', 'warp'):
    cfg = small_config(controller={'kind': 'hand'}, sim={'backend': backend})
    exp = train.make_experiment(cfg)
    g = jnp.zeros((8, 0), jnp.float32)
    out[backend] = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))(g)
  a, b = (np.asarray(out[k].fitness) for k in ('mjx', 'warp'))
  assert np.all(np.isfinite(b)) and not np.any(np.asarray(out['warp'].diverged))
  np.testing.assert_allclose(b, a, rtol=0.05)
