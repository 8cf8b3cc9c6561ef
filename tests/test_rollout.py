"""MJX episodes (mjxevo.sim.mjx_rollout): divergence, freezing, determinism, recording."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import small_config

from mjxevo import train
from mjxevo.sim import mjx_rollout

STEPS = 150


@pytest.fixture(scope='module')
def exp():
  return train.make_experiment(small_config(sim={'episode_s': STEPS * 0.01}))


@pytest.fixture(scope='module')
def genomes(exp):
  g = np.array(exp.controller.init(jax.random.PRNGKey(3), 4))
  g[2] = np.nan  # NaN weights: NaN commands, NaN state after the first step
  return g


@pytest.fixture(scope='module')
def evaluate(exp):
  """The module's one evaluation program (a batch of 4)."""
  f = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))
  return lambda g: jax.tree.map(np.asarray, f(jnp.asarray(g)))


@pytest.fixture(scope='module')
def outcomes(evaluate, genomes):
  return evaluate(genomes)


def test_diverged_robot_scored_zero_and_counted(outcomes):
  o = outcomes
  assert o.diverged.tolist() == [False, False, True, False]
  assert o.fitness[2] == 0.0
  assert np.all(np.isfinite(o.fitness)) and np.all(np.isfinite(o.final_xy))
  assert np.all(o.fitness[[0, 1, 3]] > 0)


def test_diverged_neighbour_does_not_change_others(evaluate, genomes, outcomes):
  """Robots are independent: the healthy ones score as they do without the NaN one.

  (A NaN state is one case of the divergence rule, EpisodeSpec.healthy, which the episode
  applies after every step; its other cases, too fast and too high, are checked on the rule
  itself: tests/test_episode.py.)"""
  o = evaluate(genomes[[0, 1, 3, 3]])
  np.testing.assert_allclose(o.fitness[:3], outcomes.fitness[[0, 1, 3]], rtol=1e-5)


@pytest.mark.slow  # a program of its own; the pinned runs (test_strategies) hold evaluate's bits
def test_evaluate_is_the_vmapped_episode_to_the_bit(exp, genomes, outcomes):
  """evaluate scans the vmapped step (mjx_rollout._lockstep); a vmap of episode, the scan of
  one robot, is batched by the scan's rule into the same numbers, NaN neighbour included."""
  f = jax.jit(jax.vmap(lambda g: mjx_rollout.episode(exp.sim, g)))
  o = jax.tree.map(np.asarray, f(jnp.asarray(genomes)))
  for a, b in zip(o, outcomes):
    np.testing.assert_array_equal(a, b)


def test_record_agrees_with_episode(exp, genomes, outcomes):
  """record steps the batch as evaluate does and keeps one lane: that lane's episode, to the
  bit, whichever lane (traced: one compile) and whatever its neighbours (a diverged one
  here). A robot stepped alone or in a batch of another size rounds otherwise, and a
  chaotic episode amplifies it: for genome 0, 12% apart at 1.5 s with the C engine's
  capsule–plane frames, which a near-vertical leg's float32 axis sets poorly
  (mjx_step.plane_capsule_frames; benchmarks/NOTES.md §1)."""
  f = jax.jit(lambda g, lane: mjx_rollout.record(exp.sim, g, lane, 10))
  o = outcomes
  for lane in (0, 2, 3):
    tr = jax.tree.map(np.asarray, f(jnp.asarray(genomes), lane))
    assert tr.qpos.shape == (STEPS // 10, exp.sim.model.nq)
    assert tr.angles.shape == (STEPS // 10, exp.spec.n_legs, exp.spec.n_joints)
    assert tr.ctrl.shape == (STEPS // 10, exp.sim.model.nu)
    assert (tr.outcome.fitness, tr.outcome.diverged) == (o.fitness[lane], o.diverged[lane])
    np.testing.assert_array_equal(tr.outcome.final_xy, o.final_xy[lane])
    if not o.diverged[lane]:
      np.testing.assert_array_equal(tr.qpos[-1, :2], o.final_xy[lane])
