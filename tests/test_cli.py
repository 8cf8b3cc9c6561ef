"""The command line: one clear line and exit status 2 for a user's mistake."""
import json
import subprocess
import sys

import pytest


def mjxevo(*args, timeout=120):
  return subprocess.run([sys.executable, '-m', 'mjxevo.cli', *args], capture_output=True,
                        text=True, timeout=timeout)


@pytest.mark.parametrize('override, words', [
    ('robot.legs=5', ['robot.legs=5', 'even']),
    ('evolution.population=-3', ['evolution.population=-3', 'allowed']),
    ('sim.solver=magic', ['sim.solver', "'newton'"]),
    ('controller=banana', ['controller/banana']),
    ('robot.nolegs=1', ['robot.nolegs']),
    ('seeds=[0,0]', ['run.seeds', 'distinct']),
])
def test_bad_value_gives_one_line_and_exit_2(override, words):
  r = mjxevo('train', override)
  assert r.returncode == 2, r.stderr
  lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
  assert len(lines) == 1, r.stderr
  assert lines[0].startswith('mjxevo: error: ')
  for w in words:
    assert w in lines[0]
  assert 'Traceback' not in r.stderr


def test_unknown_command_and_missing_run_folder(tmp_path):
  r = mjxevo('fly')
  assert r.returncode == 2 and "unknown command 'fly'" in r.stderr
  r = mjxevo('eval', str(tmp_path / 'nope'))
  assert r.returncode == 2 and 'no such run folder' in r.stderr
  r = mjxevo('eval', str(tmp_path))
  assert r.returncode == 2 and 'not a run folder' in r.stderr


def test_train_then_eval_json(tmp_path):
  run = tmp_path / 'run'  # in 2 chunks, which eval takes from the run's config
  r = mjxevo('train', 'generations=2', 'population=4', 'sim.episode_s=0.5', 'seeds=[3]',
             'run.eval_chunks=2', 'run.progress=false', f'hydra.run.dir={run}', timeout=300)
  assert r.returncode == 0, r.stderr
  r = mjxevo('eval', str(run), '--json', timeout=300)
  assert r.returncode == 0, r.stderr
  out = json.loads(r.stdout)  # stdout is exactly one JSON object
  assert out['seeds'] == [3] and out['generation'] == 2
  assert abs(out['fitness'][0] - out['saved_fitness'][0]) <= 1e-4 * max(1, out['saved_fitness'][0])
