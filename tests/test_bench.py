"""The quick benchmark harness runs and reports every field as a positive number.

Benchmarks, not timed tests: no speed is asserted here.
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ is a top-level package of the checkout
  sys.path.insert(0, str(ROOT))

from benchmarks import harness  # noqa: E402

FIELDS = ('compile_s', 'run_s', 'robot_steps_per_s', 's_per_generation')


def test_quick_harness_writes_json(tmp_path, capsys):
  out = tmp_path / 'bench.json'
  result = harness.cmd_bench(['--quick', '--sizes', '4', '--steps', '30', '--json', str(out),
                              'controller=modular'])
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
