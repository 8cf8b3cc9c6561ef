"""Sharding over (virtual CPU) devices: the same runs, partitioned by XLA."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjxevo import distributed
from mjxevo.config import ConfigError

SCRIPT = r'''
import json, os, sys
sys.path.insert(0, {tests!r})
import numpy as np
from conftest import small_config
from mjxevo import train, distributed
cfg = small_config(evolution={{'population': 8, 'generations': 2}}, sim={{'episode_s': 1.0}})
exp = train.make_experiment(cfg)
out = {{}}
for mode in {modes!r}:
  st = train.init_states(exp)
  if mode != 'single':
    st = distributed.place(st, distributed.make_mesh('all'), mode)
  c, _ = train.compile_step(exp, st, 2)
  r = train.run_call(c, st)
  out[mode] = {{k: np.asarray(v).tolist() for k, v in r.metrics.items()}}
  out[mode]['champion'] = np.asarray(r.state.champion).tolist()
  out[mode]['sharding'] = str(r.state.population.sharding.spec
                              if hasattr(r.state.population.sharding, 'spec') else 'single')
print(json.dumps(out))
'''


def run_on_devices(n, modes):
  env = {**os.environ, 'XLA_FLAGS': f'--xla_force_host_platform_device_count={n}',
         'JAX_PLATFORMS': 'cpu'}
  code = SCRIPT.format(tests=str(Path(__file__).parent), modes=list(modes))
  r = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                     timeout=600)
  assert r.returncode == 0, r.stderr[-2000:]
  return json.loads(r.stdout.strip().splitlines()[-1])


def assert_close(a, b):
  import numpy as np
  for k in ('best', 'mean', 'champion_fitness', 'champion'):
    # XLA compiles a partitioned program differently (per-device batch shapes), so float32
    # ops may round differently, and contact dynamics amplify round-off over an episode:
    # measured on 2 virtual CPU devices, means differed by up to 4e-5 (relative) after two
    # generations of 1 s episodes. Agreement is to that level, not bitwise (issue 6).
    np.testing.assert_allclose(a[k], b[k], rtol=1e-3, atol=1e-5, err_msg=k)
  assert a['diverged'] == b['diverged']


def test_seed_sharded_run_matches_single_device():
  out = run_on_devices(2, ['single', 'seeds'])
  assert out['seeds']['sharding'] in ("PartitionSpec('devices',)", "P('devices',)")
  assert_close(out['seeds'], out['single'])


@pytest.mark.slow
def test_population_sharded_run_matches_single_device():
  out = run_on_devices(2, ['single', 'population'])
  assert out['population']['sharding'] in ("PartitionSpec(None, 'devices')", "P(None, 'devices')")
  assert_close(out['population'], out['single'])


UNEVEN = r'''
import jax.numpy as jnp
from mjxevo import distributed
from mjxevo.config import ConfigError
from mjxevo.train import EvoState
state = EvoState(jnp.zeros((3, 2), jnp.uint32), jnp.zeros((3, 8, 16)), jnp.zeros(3, jnp.int32),
                 jnp.zeros((3, 16)), jnp.zeros(3))
mesh = distributed.make_mesh('all')
for axis in ('seeds', 'rows'):
  try:
    distributed.state_sharding(mesh, state, axis)
  except ConfigError as e:
    print(e)
'''


def test_uneven_seed_split_and_bad_axis_are_refused_clearly():
  env = {**os.environ, 'XLA_FLAGS': '--xla_force_host_platform_device_count=2',
         'JAX_PLATFORMS': 'cpu'}
  r = subprocess.run([sys.executable, '-c', UNEVEN], env=env, capture_output=True, text=True,
                     timeout=120)
  assert r.returncode == 0, r.stderr[-2000:]
  lines = r.stdout.strip().splitlines()
  assert lines[-2] == ('run.seeds: 3 seeds cannot be split evenly over 2 devices; use a '
                       'multiple of 2, or run.shard=population')
  assert lines[-1].startswith("run.shard='rows': allowed")


def test_mesh_choices():
  assert distributed.make_mesh('one').devices.size == 1
  with pytest.raises(ConfigError, match="run.devices='some'"):
    distributed.make_mesh('some')


@pytest.mark.slow
def test_train_with_all_devices_from_the_command_line(tmp_path):
  import numpy as np
  env = {**os.environ, 'XLA_FLAGS': '--xla_force_host_platform_device_count=2',
         'JAX_PLATFORMS': 'cpu'}
  rows = {}
  for devices in ('one', 'all'):
    run = tmp_path / devices
    r = subprocess.run([sys.executable, '-m', 'mjxevo.cli', 'train', 'generations=2',
                        'population=4', 'sim.episode_s=0.5', 'seeds=[0,1]', 'run.progress=false',
                        f'run.devices={devices}', f'hydra.run.dir={run}'],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows[devices] = [json.loads(x) for x in (run / 'metrics.jsonl').read_text().splitlines()]
  assert len(rows['all']) == len(rows['one']) == 4
  np.testing.assert_allclose([x['best'] for x in rows['all']], [x['best'] for x in rows['one']],
                             rtol=1e-3)
