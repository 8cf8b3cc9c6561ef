"""The compiled generation (§4.1) end to end on MJX, at test sizes."""

import jax
import numpy as np
import pytest
from conftest import small_config

from mjxevo import checkpoint, config, evaluate, loop, runio, train

# The module's run (conftest.small_config) in one call of its three generations.
CFG = small_config(run={'generations_per_call': 3})


@pytest.fixture(scope='module')
def exp(shared):
  return train.make_experiment(CFG)


@pytest.fixture(scope='module')
def step(exp):
  """The step of the module's run, compiled as loop.run compiles it (a batch of one, its own
  host), so that test_run_loop_writes_the_run_folder's loop.run finds it in the module's
  ``shared`` memo (conftest.memoise_compiles); called with one state, as a run alone's."""
  compiled, _ = train.compile_step(
    (exp,), (train.init_states(exp),), exp.cfg.evolution.generations, exp
  )

  def one(state):
    (st,), (m,) = compiled((state,))
    return st, m

  return one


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
  np.testing.assert_array_equal(np.asarray(result.state.champion), np.asarray(again.state.champion))


def test_seeds_evolve_differently(result):
  best = result.metrics['best']
  assert not np.array_equal(best[0], best[1])


def test_champion_never_drops_and_elite_is_reevaluated_equal(result):
  m = result.metrics
  assert np.all(np.diff(m['champion_fitness'], axis=1) >= 0)
  # The elite passes unchanged and the simulation is deterministic, so each
  # generation's best is at least the previous generation's best (§4.1 elitism). That
  # needs the elite at robot 0 to round as the lane it was found at: here each seed's 8
  # robots are lanes 0-7 or 8-15 of the batch of 16, which round alike on this CPU; in
  # general they need not (EvoState.champion_lane, test_record's lanes).
  assert np.all(np.diff(m['best'], axis=1) >= 0)
  np.testing.assert_array_equal(m['champion_fitness'], np.maximum.accumulate(m['best'], axis=1))


def test_advance_keeps_the_lane_where_the_champion_scored(exp):
  """EvoState.champion_lane: the population index j whose score became champion_fitness,
  kept until a robot scores above it (the elite's copy at robot 0 too)."""
  advance = jax.jit(train.make_advance(exp))
  st = jax.tree.map(lambda x: x[0], train.init_states(exp))
  assert int(st.champion_lane) == 0 and float(st.champion_fitness) == -np.inf
  p = exp.cfg.evolution.population
  alive, dead = np.zeros(p, bool), np.ones(p, bool)

  def fit(**at):  # 1.0 everywhere but at the named lanes (l3=2.0: lane 3 scores 2.0)
    f = np.ones(p, np.float32)
    for k, v in at.items():
      f[int(k[1:])] = v
    return f

  none, _ = advance(st, fit(l5=2.0), dead)  # every robot diverged: still no champion
  assert float(none.champion_fitness) == -np.inf and int(none.champion_lane) == 0
  found, m = advance(st, fit(l5=2.0), alive)
  assert int(found.champion_lane) == 5 and float(found.champion_fitness) == 2.0
  np.testing.assert_array_equal(found.champion, st.population[5])
  assert found.champion_lane.dtype == np.int32 and float(m.champion_fitness) == 2.0
  # Not beaten: the elite scores lower at robot 0 than where it was found; lane kept. A
  # diverged robot's score never counts.
  div = alive.copy()
  div[2] = True
  kept, _ = advance(found, fit(l0=1.5, l2=9.0), div)
  assert int(kept.champion_lane) == 5 and float(kept.champion_fitness) == 2.0
  np.testing.assert_array_equal(kept.champion, found.champion)
  beaten, _ = advance(kept, fit(l0=2.5), alive)  # the elite's copy beats it at robot 0
  assert int(beaten.champion_lane) == 0 and float(beaten.champion_fitness) == 2.5
  np.testing.assert_array_equal(beaten.champion, kept.population[0])


def test_eval_of_a_trained_run_reproduces_its_saved_fitness(exp, result, tmp_path, monkeypatch):
  """`mjxevo eval` reads each champion at its own lane of a batch shaped as in training:
  the saved fitness to the bit (the lane spread is round-off, reported beside it)."""
  st = result.state
  runio.write_config(tmp_path, exp.cfg, exp.spec.xml)
  runio.save_champions(
    tmp_path,
    exp.cfg.run.seeds,
    np.asarray(st.champion),
    np.asarray(st.champion_fitness),
    exp.cfg.evolution.generations,
    np.asarray(st.champion_lane),
  )
  monkeypatch.setattr(train, 'make_experiment', lambda cfg: exp if cfg == exp.cfg else None)
  res = evaluate.evaluate_run(tmp_path)
  assert res['champion_lane'] == np.asarray(st.champion_lane).tolist()
  assert res['fitness'] == np.asarray(st.champion_fitness).tolist()
  assert res['lanes'] == exp.cfg.evolution.population
  assert all(
    lo <= f <= hi
    for lo, f, hi in zip(res['lane_fitness_min'], res['fitness'], res['lane_fitness_max'])
  )


def test_run_loop_writes_the_run_folder(tmp_path, step):
  """The module's run in one call of its three generations: the program of ``step``, taken
  from the module's ``shared`` memo instead of compiled again."""
  summary = loop.run(CFG, tmp_path, log=lambda *_: None)
  rows = runio.read_metrics(tmp_path)
  assert len(rows) == 3 * 2  # generations × seeds
  for r in rows:
    assert {
      'generation',
      'seed',
      'best',
      'mean',
      'std',
      'diverged',
      'seconds',
      'steps_per_s',
    } <= set(r)
  assert [r['generation'] for r in rows] == [0, 0, 1, 1, 2, 2]
  champs = runio.load_champions(tmp_path, 16)
  assert champs['genomes'].shape == (2, 16)
  np.testing.assert_allclose(champs['fitness'], summary['champion_fitness'])
  saved = np.load(checkpoint.latest(tmp_path).path / 'state.npz')
  np.testing.assert_array_equal(champs['lanes'], saved['champion_lane'])
  assert runio.read_config(tmp_path) == CFG


def test_hand_controller_cannot_be_trained(tmp_path):
  with pytest.raises(config.ConfigError, match='nothing to evolve'):
    loop.run(small_config(controller={'kind': 'hand'}), tmp_path)
