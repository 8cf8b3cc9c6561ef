"""The episode spec (mjxevo.sim.episode): what physics knows of a run, and the one
divergence rule both simulators apply."""

import ast
import dataclasses
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import small_config

from mjxevo import config, fitness
from mjxevo.sim import deterministic, episode, mjx_step, solver

SIM = Path(episode.__file__).parent


def test_from_config_takes_the_sim_section_and_its_fitness():
  cfg = small_config(
    sim={
      'episode_s': 0.5,
      'dt': 0.005,
      'fitness': 'max',
      'diverge_speed': 50.0,
      'linsolve': 'block2',
      'broadphase': 'mjx',
      'unroll': 2,
      'threads': 3,
    }
  )
  spec = episode.EpisodeSpec.from_config(cfg)
  assert spec == episode.EpisodeSpec(
    steps=100,
    dt=0.005,
    fitness=fitness.FITNESSES['max'],
    diverge_speed=50.0,
    diverge_height=10.0,
    linesearch='exact',
    linsolve='block2',
    broadphase='mjx',
    unroll=2,
    threads=3,
  )
  assert isinstance(spec.fitness, fitness.ChebyshevMax)
  assert hash(spec) == hash(dataclasses.replace(spec))  # frozen: a static constant of a jit


def test_sim_does_not_import_the_config():
  """Physics takes an EpisodeSpec, never the application's Config (issue 20)."""
  for path in sorted(SIM.glob('*.py')):
    for node in ast.walk(ast.parse(path.read_text())):
      names = (
        [a.name for a in node.names]
        if isinstance(node, ast.Import)
        else [node.module or ''] + [f'{node.module}.{a.name}' for a in node.names]
        if isinstance(node, ast.ImportFrom)
        else []
      )
      assert not any(n.startswith('mjxevo.config') for n in names), (path.name, names)


def test_linsolve_methods_are_the_configs_less_auto():
  assert config.LINSOLVES == ('auto',) + solver.METHODS


def test_the_rollout_takes_the_configs_solver_choices():
  """sim/ cannot read the config's Literal fields (above): its dispatch is tied to them here."""
  for name in config.choices(config.SimConfig, 'linesearch'):
    assert mjx_step.solvers(name, 'elimination')[0] is not None
  assert mjx_step.collider(None, 'mjx') is None
  for name in config.choices(config.SimConfig, 'deterministic'):
    assert deterministic.resolve(name, 'cpu') in (True, False)
  for call, key in (
    (lambda: mjx_step.solvers('x'), 'linesearch'),
    (lambda: mjx_step.collider(None, 'x'), 'broadphase'),
    (lambda: deterministic.resolve('x', 'cpu'), 'deterministic'),
  ):
    with pytest.raises(ValueError) as e:
      call()
    named = re.findall(r"'([a-z]+)'", str(e.value).split(':', 1)[1])
    assert sorted(named) == sorted(config.choices(config.SimConfig, key)), str(e.value)


# A batch of five states, nq = 4 (x, y, z, a joint), nv = 3: healthy, NaN, too fast, too high,
# at exactly the speed limit (not below it: diverged).
QPOS = np.array(
  [[0, 0, 0.5, 1], [0, np.nan, 0.5, 1], [0, 0, 0.5, 1], [0, 0, -10.5, 1], [0, 0, 0.5, 1]],
  np.float64,
)
QVEL = np.array([[1, -2, 3], [0, 0, 0], [0, -101, 0], [0, 0, 0], [0, 0, 100]], np.float64)
HEALTHY = [True, False, False, False, False]


def test_healthy_is_one_rule_for_a_numpy_batch_and_a_traced_robot():
  spec = episode.EpisodeSpec.from_config(small_config())
  assert spec.healthy(QPOS, QVEL).tolist() == HEALTHY  # CPU MuJoCo: (N, nq) in numpy
  per_robot = jax.jit(jax.vmap(spec.healthy))(jnp.asarray(QPOS), jnp.asarray(QVEL))  # MJX
  assert np.asarray(per_robot).tolist() == HEALTHY
  lax = dataclasses.replace(spec, diverge_speed=1e3, diverge_height=20.0)
  assert lax.healthy(QPOS, QVEL).tolist() == [True, False, True, True, True]
