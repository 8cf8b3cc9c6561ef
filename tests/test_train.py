"""The compiled generation (§4.1) end to end on MJX, at test sizes."""
import jax
import numpy as np
import pytest

from mjxevo import config, evaluate, loop, runio, train
from conftest import small_config


@pytest.fixture(scope='module')
def exp(small_cfg):
  return train.make_experiment(small_cfg)


@pytest.fixture(scope='module')
def step(exp):
  compiled, _ = train.compile_step(exp, train.init_states(exp), exp.cfg.evolution.generations)
  return compiled


@pytest.fixture(scope='module')
def result(exp, step):
  return train.run_call(step, train.init_states(exp))


def test_metrics_shapes_and_values(exp, result):
  m = result.metrics
  seeds, gens = len(exp.cfg.run.seeds), exp.cfg.evolution.generations
  for k in ('best', 'mean', 'std', 'diverged', 'champion_fitness'):
    assert m[k].shape == (seeds, gens), k
  assert np.all(np.isfinite(m['best'])) and np.all(m['best'] > 0)
  assert np.all(m['best'] >= m['mean']) and np.all(m['std'] >= 0)
  assert np.all(m['diverged'] == 0)
  np.testing.assert_array_equal(np.asarray(result.state.generation), [gens] * seeds)


def test_same_seeds_give_identical_metrics(exp, step, result):
  again = train.run_call(step, train.init_states(exp))
  for k, v in result.metrics.items():
    np.testing.assert_array_equal(v, again.metrics[k], err_msg=k)
  np.testing.assert_array_equal(np.asarray(result.state.champion),
                                np.asarray(again.state.champion))


def test_seeds_evolve_differently(result):
  best = result.metrics['best']
  assert not np.array_equal(best[0], best[1])


def test_champion_never_drops_and_elite_is_reevaluated_equal(result):
  m = result.metrics
  assert np.all(np.diff(m['champion_fitness'], axis=1) >= 0)
  # The elite passes unchanged and the simulation is deterministic, so each
  # generation's best is at least the previous generation's best (§4.1 elitism).
  assert np.all(np.diff(m['best'], axis=1) >= 0)
  np.testing.assert_array_equal(m['champion_fitness'], np.maximum.accumulate(m['best'], axis=1))


def test_champion_reevaluates_to_its_fitness(exp, result):
  champs = np.asarray(result.state.champion)
  res = evaluate.evaluate_genomes(exp, champs)
  # A different batch size is a different compiled program: XLA may fuse float32 ops in
  # another order, so agreement is to float32 round-off over 200 steps, not bitwise.
  np.testing.assert_allclose(res['fitness'], np.asarray(result.state.champion_fitness),
                             rtol=1e-4)


def test_hand_designed_trot_moves_forward():
  cfg = small_config(controller={'kind': 'hand'}, sim={'episode_s': 8.0})
  exp = train.make_experiment(cfg)
  res = evaluate.evaluate_genomes(exp, np.zeros((1, 0), np.float32))
  x, y = res['final_xy'][0]
  assert not res['diverged'][0]
  assert x > 1.5 and abs(y) < x / 2, (x, y)  # forward (+x), mostly straight


def test_run_loop_writes_the_run_folder(tmp_path):
  cfg = small_config(evolution={'generations': 2, 'population': 4}, sim={'episode_s': 1.0})
  summary = loop.run(cfg, tmp_path, log=lambda *_: None)
  rows = runio.read_metrics(tmp_path)
  assert len(rows) == 2 * 2  # generations × seeds
  for r in rows:
    assert {'generation', 'seed', 'best', 'mean', 'std', 'diverged', 'seconds',
            'steps_per_s'} <= set(r)
  assert [r['generation'] for r in rows] == [0, 0, 1, 1]
  champs = runio.load_champions(tmp_path, 16)
  assert champs['genomes'].shape == (2, 16)
  np.testing.assert_allclose(champs['fitness'], summary['champion_fitness'])
  assert runio.read_config(tmp_path) == cfg


def test_hand_controller_cannot_be_trained(tmp_path):
  with pytest.raises(config.ConfigError, match='nothing to evolve'):
    loop.run(small_config(controller={'kind': 'hand'}), tmp_path)
