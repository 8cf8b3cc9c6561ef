"""The quick benchmark harness runs and reports every field as a positive number.

Benchmarks, not timed tests: no speed is asserted here.
"""

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ is a top-level package of the checkout
  sys.path.insert(0, str(ROOT))

from benchmarks import harness  # noqa: E402

FIELDS = ('compile_s', 'run_s', 'robot_steps_per_s', 's_per_generation')


def test_quick_harness_writes_json(tmp_path, capsys):
  out = tmp_path / 'bench.json'
  result = harness.cmd_bench(
    ['--quick', '--sizes', '4', '--steps', '30', '--json', str(out), 'controller=modular']
  )
  table = capsys.readouterr().out
  data = json.loads(out.read_text())
  assert data['rows'] == json.loads(json.dumps(result['rows']))
  backends = [r['backend'] for r in data['rows']]
  assert backends == ['mjx', 'mujoco']  # MJX on CPU is the first row when JAX is on the CPU
  for r in data['rows']:
    assert r['robots'] == 4 and r['steps'] == 30
    for f in FIELDS:
      assert r[f] > 0, (r['backend'], f)
    assert 0 <= r['diverged_rate'] <= 1
    assert r['mean_fitness'] > 0
  mjx, cpu = data['rows']
  # Same genomes, same steps: the per-generation time is the run time scaled to 6,000 steps.
  assert abs(mjx['s_per_generation'] - mjx['run_s'] * 6000 / 30) < 1e-9
  assert data['versions']['jax'] and data['versions']['mujoco']
  assert data['config']['controller'] == 'modular'
  assert '×CPU MuJoCo' in table and 'mujoco' in table


@pytest.mark.slow  # ~35 s (a subprocess compiling the sharded step); sharded evaluation
# itself is checked in the default run by tests/test_distributed.py
def test_devices_rows_split_the_robots_and_agree_with_one_device(tmp_path, capsys):
  """--devices 2: the same robots on two virtual CPU devices, measured in a subprocess."""
  out = tmp_path / 'bench.json'
  harness.cmd_bench(
    [
      '--sizes',
      '4',
      '--steps',
      '30',
      '--devices',
      '2',
      '--no-cpu',
      '--repeats',
      '1',
      '--json',
      str(out),
      'controller=modular',
    ]
  )
  table = capsys.readouterr().out
  one, two = json.loads(out.read_text())['rows']
  assert 'devices' not in one and two['devices'] == 2
  assert two['device'] == 'cpu:cpu ×2 virtual' and two['robots'] == 4 and two['steps'] == 30
  for f in FIELDS:
    assert two[f] > 0, f
  # Same genomes, split over two devices: the same episodes up to float32 round-off
  # (measured 9e-7 relative at 4 robots × 30 steps; longer episodes amplify it).
  assert abs(two['mean_fitness'] - one['mean_fitness']) <= 1e-5 * abs(one['mean_fitness'])
  assert 'devices' in table and '×2 virtual' in table


def test_devices_that_do_not_divide_the_sizes_are_refused(capsys):
  import pytest

  with pytest.raises(SystemExit):
    harness.parse(['--sizes', '6', '--devices', '4'])
  assert (
    capsys.readouterr()
    .err.strip()
    .splitlines()[-1]
    .endswith(
      '--sizes 6 cannot be split evenly over --devices 4; use sizes that are multiples of '
      'every device count'
    )
  )


def _scaled_sine(x):
  import jax.numpy as jnp

  return jnp.sin(x) * 2.0 + 1.0  # one elementwise fusion on every backend


def test_profile_names_each_fusion_s_source_line():
  """benchmarks.profile_step names a kernel's source from the compiled HLO's stack frames."""
  import inspect

  import jax
  import jax.numpy as jnp

  from benchmarks import profile_step

  x = jnp.ones((64,))
  text = jax.jit(lambda x: _scaled_sine(x) * x).lower(x).compile().as_text()
  sources = profile_step.hlo_sources(text)
  lines, first = inspect.getsourcelines(_scaled_sine)
  line = first + next(i for i, text in enumerate(lines) if 'return' in text)
  assert sources and all('.' not in name for name in sources)  # as a profile names kernels
  assert any(f'test_bench.py:{line} _scaled_sine' in s for v in sources.values() for s in v), (
    sources
  )
  assert profile_step._stage([]) == '(no fusion: library call or copy)'
  assert profile_step._stage(['math.py:1 f [smooth.py:96 kinematics]']) == 'smooth.py:96 kinematics'


def test_strategy_comparison_runs_resumes_and_tables(tmp_path, capsys):
  """benchmarks/strategies.py end to end at toy size (CPU MuJoCo): two strategies advanced
  to generation 2 across two calls (the first stopped by its budget after one call), one
  table row and one figure curve each."""
  from benchmarks import strategies

  args = [
    '--out',
    str(tmp_path),
    '--seeds',
    '2',
    '--robust-starts',
    '0',
    '--experiments',
    'flat',
    '--controllers',
    'modular',
    '--strategies',
    'paper,openes',
    'population=4',
    'generations=2',
    'sim.episode_s=0.2',
    'sim.backend=mujoco',
    'sim.threads=1',
  ]
  assert strategies.targets(500) == [25, 50, 100, 250, 500] and strategies.targets(2) == [2]
  assert strategies.main([*args, '--budget-s', '0.001']) == 0
  assert 'stopped' in capsys.readouterr().out
  first = json.loads((tmp_path / 'strategies.json').read_text())['runs']
  assert [(r['strategy'], r['generation']) for r in first] == [('paper', 1)]
  assert strategies.main(args) == 0
  assert 'all runs complete' in capsys.readouterr().out
  doc = json.loads((tmp_path / 'strategies.json').read_text())
  rows = doc['runs']
  assert [(r['strategy'], r['generation'], r['generations']) for r in rows] == [
    ('paper', 2, 2),
    ('openes', 2, 2),
  ]
  assert all(len(r['saved']) == 2 and min(r['saved']) > 0 for r in rows)
  md = (tmp_path / 'strategies.md').read_text()
  assert '| flat | modular | GA (§4.1) | 2/2 | 4 × 0.2 s | 2 |' in md and '| OpenES |' in md
  assert (tmp_path / 'strategies.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
  assert strategies.main([a if a != 'paper,openes' else 'paper,nes' for a in args]) == 2
  assert "Could not find 'evolution/nes'" in capsys.readouterr().err


def test_census_sampling_finds_the_legs_frequency():
  """benchmarks.census_sampling.dominant_hz: a leg turning full circles at 2 Hz (a complex
  signal) and one swinging at 3 Hz (a real one), sampled at 0.01 s."""
  from benchmarks import census_sampling

  t = np.arange(3000) * 0.01
  turning = np.stack([2 * np.pi * 2.0 * t + k for k in range(4)], axis=1)[..., None]
  swinging = np.stack([0.4 * np.sin(2 * np.pi * 3.0 * t + k) for k in range(4)], axis=1)[..., None]
  assert census_sampling.dominant_hz(turning, 0.01) == pytest.approx(2.0, abs=0.04)
  assert census_sampling.dominant_hz(swinging, 0.01) == pytest.approx(3.0, abs=0.04)


def test_census_sampling_places_gait_changes_against_the_walls():
  """benchmarks.census_sampling.named_changes: only changes between named gaits count, each
  with the body's |xy|∞ then and the wall first reached nearest in time (reach thresholds 9,
  14, 19 and 40 m; the body moves at 0.5 m/s along -y: it reaches the first three at 18, 28
  and 38 s and never the last)."""
  from benchmarks import census_sampling
  from mjxevo.analysis import gait

  t = np.arange(1, 601) * 0.1
  xy = np.stack([np.zeros_like(t), -0.5 * t], axis=1)
  changes = (
    gait.GaitChange(20.0, 'walk', 'pace'),
    gait.GaitChange(24.0, 'pace', gait.IRREGULAR),
    gait.GaitChange(26.5, gait.IRREGULAR, 'trot'),
    gait.GaitChange(40.0, 'trot', 'walk'),
  )
  rep = SimpleNamespace(changes=changes)
  rows = census_sampling.named_changes(t, xy, rep, (9.0, 14.0, 19.0, 40.0))
  assert [(r.from_label, r.to_label) for r in rows] == [('walk', 'pace'), ('trot', 'walk')]
  assert [r.cheb for r in rows] == pytest.approx([10.0, 20.0], abs=0.06)
  assert [r.wall for r in rows] == [9.0, 19.0]
  assert [r.wall_time for r in rows] == pytest.approx([18.0, 38.0], abs=0.11)
  assert census_sampling.named_changes(t, xy, rep, ())[0].wall is None
  assert census_sampling.named_changes(t, xy, None, (9.0,)) == []
