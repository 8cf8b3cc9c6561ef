"""Fitness (§3.5, §4.1): Chebyshev distance on scripted body motions, the init/update/final
protocol both simulators share, and a user's own fitness added as one class."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import small_config

from mjxevo import config, fitness, train
from mjxevo.config import ConfigError
from mjxevo.sim import mujoco_cpu


def test_chebyshev_on_scripted_motions():
  xy0 = jnp.zeros(2)
  assert float(fitness.chebyshev(jnp.array([3.0, -1.0]), xy0)) == 3.0
  assert float(fitness.chebyshev(jnp.array([-0.5, -4.0]), xy0)) == 4.0
  # A diagonal walk gains nothing over a straight one of the same longest leg (§4.3).
  assert float(fitness.chebyshev(jnp.array([2.0, 2.0]), xy0)) == 2.0
  assert float(fitness.chebyshev(jnp.array([5.0, 1.0]), jnp.array([4.0, 3.0]))) == 2.0


def test_chebyshev_over_a_trajectory():
  t = np.linspace(0, 1, 11)
  circle = np.stack([np.cos(2 * np.pi * t) - 1, np.sin(2 * np.pi * t)], -1)
  d = np.asarray(fitness.chebyshev(circle, jnp.zeros(2)))
  assert d.shape == (11,)
  assert abs(d.max() - 2.0) < 1e-6 and abs(d[-1]) < 1e-6


# ------------------------------------------------------------- the protocol, both arrays


def _walk(xp, path):
  """fitness.Observation of each of ``path``'s (x, y) points (a body at z = 0.2)."""
  path = xp.asarray(path)
  qpos = xp.concatenate([path, xp.full(path.shape[:-1] + (1,), 0.2)], -1)
  return [fitness.Observation(q, xp.zeros(3)) for q in qpos]


def _run(fit, observations):
  state = fit.init(observations[0])
  for obs in observations[1:]:
    state = fit.update(state, obs)
  return fit.final(state, observations[-1])


# Out 3 m along −y and back to 1 m along +x: the final distance 1, the furthest 3.
PATH = [[0.0, 0.0], [0.0, -3.0], [0.5, -1.0], [1.0, 0.5]]


def test_chebyshev_fitnesses_final_and_max_on_numpy_and_jax():
  """One definition serves both simulators: numpy float64 (CPU MuJoCo) and jax (MJX)."""
  for fit, want in ((fitness.get('final'), 1.0), (fitness.get('max'), 3.0)):
    on_cpu = _run(fit, _walk(np, np.asarray(PATH, np.float64)))
    on_jax = _run(fit, _walk(jnp, PATH))
    assert not isinstance(on_cpu, jax.Array) and on_cpu.dtype == np.float64 and on_cpu == want
    assert isinstance(on_jax, jax.Array) and float(on_jax) == want


def test_chebyshev_fitnesses_under_jit_and_vmap_match_a_batch_in_numpy():
  """The MJX scan traces a fitness per robot under vmap; CPU MuJoCo calls it on the batch."""
  rng = np.random.default_rng(0)
  paths = rng.normal(size=(5, 7, 2))  # 5 robots, 7 states each
  for name in ('final', 'max'):
    fit = fitness.get(name)
    batch = _run(
      fit,
      [
        fitness.Observation(np.concatenate([p, np.zeros((5, 1))], -1), np.zeros((5, 3)))
        for p in paths.swapaxes(0, 1)
      ],
    )
    one = jax.jit(jax.vmap(lambda p: _run(fit, _walk(jnp, p))))(jnp.asarray(paths, jnp.float32))
    np.testing.assert_allclose(np.asarray(one), batch, rtol=1e-6)
    chebyshev = np.abs(paths - paths[:, :1]).max(-1)  # (5, 7)
    np.testing.assert_allclose(batch, chebyshev[:, -1] if name == 'final' else chebyshev.max(1))


def test_scored_zeroes_a_diverged_robot_whatever_its_value():
  value = np.array([1.5, np.nan, 2.0])
  out = fitness.scored(value, np.array([False, True, True]))
  assert out.tolist() == [1.5, 0.0, 0.0]


def test_unknown_fitness_is_one_line_naming_the_registered_ones():
  with pytest.raises(ConfigError, match=r"sim\.fitness='north': allowed: 'final', 'max', or mod"):
    config.from_dict({'sim': {'fitness': 'north'}})
  with pytest.raises(TypeError, match='fitness.Fitness'):
    fitness.register('north', lambda obs: 0.0)
  assert 'north' not in fitness.FITNESSES


# ------------------------------------------------ a new fitness: one class, one config value


class XDistance(fitness.Fitness):
  """Distance along +x: the body's x at the end less its x at the start (negative if the
  robot went backwards)."""

  def init(self, start):
    return start.qpos[..., 0]

  def update(self, x0, obs):
    return x0

  def final(self, x0, obs):
    return obs.qpos[..., 0] - x0


@pytest.fixture
def x_distance():
  fitness.register('x_distance', XDistance())
  yield
  del fitness.FITNESSES['x_distance']


def test_a_new_fitness_is_one_class_and_a_config_value(x_distance):
  """XDistance above, registered, selected by ``sim.fitness=x_distance``: both simulators
  score the robots by it (x displacement of the body; ≤ the Chebyshev distance), a diverged
  robot scores 0, and the two simulators agree (0.3 s: float32 MJX within 1e-4 m of the C
  engine)."""
  out = {}
  for backend in ('mjx', 'mujoco'):
    exp = train.make_experiment(
      small_config(sim={'backend': backend, 'fitness': 'x_distance', 'episode_s': 0.3})
    )
    assert isinstance(exp.sim.episode.fitness, XDistance)
    genomes = np.array(exp.controller.init(jax.random.PRNGKey(3), 4))
    genomes[2] = np.nan  # diverges at once
    if backend == 'mjx':
      o = jax.tree.map(np.asarray, jax.jit(lambda g: train.evaluate_batch(exp, g))(genomes))
      x0 = np.asarray(exp.sim.data0.qpos[:2])  # float32, as the scan's arithmetic
    else:
      o = mujoco_cpu.evaluate(exp.sim, genomes)
      x0 = exp.sim.model.qpos0[:2]  # float64: CPU MuJoCo scores in float64
    assert o.diverged.tolist() == [False, False, True, False]
    ok = ~o.diverged
    np.testing.assert_array_equal(o.fitness[ok], (o.final_xy[ok, 0] - x0[0]).astype(np.float32))
    assert o.fitness[2] == 0.0
    assert np.all(o.fitness[ok] <= np.abs(o.final_xy[ok] - x0).max(-1).astype(np.float32))
    assert np.all(np.abs(o.fitness[ok]) > 1e-3)  # the robots moved: a real comparison
    out[backend] = o
  np.testing.assert_allclose(out['mjx'].fitness, out['mujoco'].fitness, atol=1e-4)


def test_a_fitness_in_the_users_own_file_is_a_command_line_value(tmp_path):
  """README, "A fitness": my_fitness.py in the folder a user works in, and
  ``sim.fitness=my_fitness:XDistance``: train, resume and eval find it by the config value
  (CPU MuJoCo: no episode to compile); a module that does not import is one line."""
  import inspect
  import json
  import os
  import subprocess
  import sys

  # XDistance above, as a file of the user's own
  source = 'from mjxevo import fitness\n\n\n' + inspect.getsource(XDistance)
  (tmp_path / 'my_fitness.py').write_text(source)
  env = {**os.environ, 'JAX_PLATFORMS': 'cpu'}
  env.pop('PYTHONPATH', None)  # found in the working directory, as `python -m` finds it

  def mjxevo(*args):
    return subprocess.run(
      [sys.executable, '-m', 'mjxevo.cli', *args],
      cwd=tmp_path,
      env=env,
      capture_output=True,
      text=True,
      timeout=300,
    )

  tiny = ['population=4', 'generations=1', 'sim.episode_s=0.2', 'seeds=[0]', 'sim.backend=mujoco']
  r = mjxevo(
    'train', 'sim.fitness=my_fitness:XDistance', *tiny, 'run.progress=false', 'hydra.run.dir=run'
  )
  assert r.returncode == 0, r.stderr[-2000:]
  r = mjxevo('resume', 'run', 'generations=2')
  assert r.returncode == 0, r.stderr[-2000:]
  r = mjxevo('eval', 'run', '--json')
  assert r.returncode == 0, r.stderr[-2000:]
  out = json.loads(r.stdout)
  assert out['generation'] == 2 and out['fitness'] == out['saved_fitness']
  assert (
    json.loads((tmp_path / 'run' / 'config.json').read_text())['config']['sim']['fitness']
    == 'my_fitness:XDistance'
  )
  bad = mjxevo('train', 'sim.fitness=no_such_module:XDistance', *tiny)
  assert bad.returncode == 2 and bad.stderr.strip() == (
    "mjxevo: error: sim.fitness='no_such_module:XDistance': cannot import it "
    "(ModuleNotFoundError: No module named 'no_such_module')"
  )
