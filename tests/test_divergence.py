"""Divergence contained: an unstable model runs to the end with finite metrics, its diverged
robots frozen, scored 0 and counted, and a champion that is never one of them.

The injected instability: velocity servos 25 times stiffer than the robot's (kv 200) and
allowed 17 times its torque. At dt 0.01 s that step is unstable: a network that commands a
change of speed gets its joint kicked to ~160 rad/s in a step, past sim.diverge_speed (100),
while one that asks for little stays stable; about 10 random robots in 16 diverge. A slow
test drives every robot past the limits (kv 10^6).
"""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from mjxevo import config, loop, runio, train

UNSTABLE = config.from_dict(
  {
    'population': 16,
    'generations': 3,
    'seeds': [0, 1],
    'robot': {'servo_kv': 200.0, 'torque_limit': 200.0},
    'sim': {'episode_s': 1.0},
    'run': {'generations_per_call': 3, 'progress': False},
  }
)


@pytest.fixture(scope='module')
def unstable_run(tmp_path_factory):
  """The run, with the Experiment and compiled step it used (kept: they are not cheap)."""
  run_dir = tmp_path_factory.mktemp('unstable') / 'run'
  built, compiled = [], []
  real_make, real_compile = train.make_experiment, train.compile_step
  with pytest.MonkeyPatch.context() as mp:
    # The initial state's forward pass, jitted: 12 s instead of ~40 s eagerly (reported).
    mp.setattr(mjx, 'forward', jax.jit(mjx.forward))
    mp.setattr(train, 'make_experiment', lambda cfg: built.append(real_make(cfg)) or built[-1])
    mp.setattr(train, 'compile_step', lambda *a: compiled.append(real_compile(*a)) or compiled[-1])
    summary = loop.run(UNSTABLE, run_dir, log=lambda *_: None)
  return run_dir, summary, built[0], compiled[0][0]


def test_run_completes_with_finite_metrics_and_counts_divergence(unstable_run):
  run_dir, summary, _, _ = unstable_run
  rows = runio.read_metrics(run_dir)
  assert [(r['generation'], r['seed']) for r in rows] == [(g, s) for g in range(3) for s in (0, 1)]
  for r in rows:
    for k in ('best', 'mean', 'std', 'champion'):
      assert math.isfinite(r[k]), (k, r)
    assert 0 <= r['diverged'] < UNSTABLE.evolution.population  # some, never all
    assert r['best'] > 0 and r['mean'] < r['best']  # diverged ones pull the mean down
  assert sum(r['diverged'] for r in rows) > len(rows)  # more than one per generation
  assert all(np.isfinite(summary['champion_fitness']))


def test_champion_is_never_a_diverged_robot(unstable_run):
  run_dir, summary, exp, step = unstable_run
  champs = runio.load_champions(run_dir, exp.controller.genome_size)
  assert np.all(champs['fitness'] > 0)  # diverged robots score exactly 0
  np.testing.assert_array_equal(champs['fitness'], np.float32(summary['champion_fitness']))
  # Re-evaluated by the very program training ran, every robot of a population the
  # champion: none diverges, and generation 0 scores the saved fitness. To float32 rounding,
  # not always bit for bit: XLA's CPU code may take another vectorised path for some lanes
  # of a batch (a lane has differed by 1 ulp), and best is the max over lanes. This unstable
  # servo amplifies such a difference: on an AVX-512 CPU one lane of 16 ends 0.8 % off
  # (mean 0.40798 against 0.40818), so the mean is held to 1 %.
  pop = UNSTABLE.evolution.population
  state = train.init_states(exp)._replace(
    population=jnp.asarray(np.repeat(champs['genomes'][:, None], pop, axis=1))
  )
  m = train.run_call(step, (state,)).metrics[0]  # the loop's step: a batch of one
  assert np.all(m['diverged'][:, 0] == 0)
  np.testing.assert_allclose(m['best'][:, 0], champs['fitness'], rtol=1e-6)
  np.testing.assert_allclose(m['mean'][:, 0], champs['fitness'], rtol=1e-2)


@pytest.mark.slow
def test_every_robot_nan_still_completes(tmp_path):
  """kv 10^6: every robot blows up within its first steps; all are scored 0, nothing NaN.
  A diverged robot is never the champion, so no seed has one: null in metrics.jsonl (strict
  JSON, no -Infinity) and in the summary."""
  cfg = config.from_dict(
    {
      **UNSTABLE.to_dict(),
      'robot': {'servo_kv': 1e6, 'torque_limit': 1e6},
      'evolution': {'population': 4, 'generations': 2},
    }
  )
  summary = loop.run(cfg, tmp_path / 'run', log=lambda *_: None)

  def strict(token):
    raise AssertionError(f'metrics.jsonl holds {token}, which is not JSON')

  lines = (tmp_path / 'run' / 'metrics.jsonl').read_text().splitlines()
  rows = [json.loads(line, parse_constant=strict) for line in lines]
  assert rows == runio.read_metrics(tmp_path / 'run') and len(rows) == 4
  for r in rows:
    assert r['diverged'] == 4 and r['best'] == r['mean'] == r['std'] == 0.0
    assert r['champion'] is None
  assert summary['champion_fitness'] == [None] * len(cfg.run.seeds)
