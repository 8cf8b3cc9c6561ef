"""The library's surface (mjxevo/__init__.py): compose raises instead of exiting, and the
README's "Using mjxevo from Python" example runs as written."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mjxevo

README = Path(__file__).resolve().parents[1] / 'README.md'


def readme_example() -> str:
  text = README.read_text()
  section = text.split('\n## Using mjxevo from Python\n', 1)[1].split('\n## ', 1)[0]
  blocks = re.findall(r'```python\n(.*?)```', section, re.S)
  assert len(blocks) == 1, 'the section holds one Python example'
  return blocks[0]


def test_readme_example_runs_as_written(capsys):
  scope = {}
  exec(compile(readme_example(), str(README), 'exec'), scope)
  state, best, cfg = scope['state'], np.asarray(scope['best']), scope['cfg']
  p, g = cfg.evolution.population, scope['exp'].controller.genome_size
  assert best.shape == (cfg.evolution.generations,) and np.all(np.isfinite(best))
  assert state.population.shape == (p, g) and state.fitness.shape == (p,)
  assert bool(state.told) and np.asarray(state.fitness).max() == best[-1]
  assert 'best fitness of each generation:' in capsys.readouterr().out


def test_surface_is_named_and_resolves():
  assert set(mjxevo.__all__) >= {
    'compose',
    'make_experiment',
    'evaluate_batch',
    'Strategy',
    'paper_ga',
    'update_champion',
    'run',
    'ConfigError',
  }
  for name in mjxevo.__all__:
    assert getattr(mjxevo, name) is not None, name
  with pytest.raises(AttributeError):
    mjxevo.no_such_name  # noqa: B018


def test_import_loads_neither_jax_nor_mujoco():
  code = 'import sys, mjxevo; print(sorted({"jax", "mujoco", "hydra"} & set(sys.modules)))'
  out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == '[]'


@pytest.mark.parametrize(
  'override, message',
  [
    ('population=1', 'evolution.population=1'),
    ('experiment=nosuch', "Could not find 'experiment/nosuch'"),
    ('evolution.nosuch=1', 'nosuch'),
  ],
)
def test_compose_raises_the_commands_one_line(override, message):
  from mjxevo import cli, usage

  with pytest.raises(mjxevo.ConfigError) as e:
    mjxevo.compose([override])
  assert message in str(e.value) and '\n' not in str(e.value)
  with pytest.raises(SystemExit) as exit_:  # the command: the same line, exit status 2
    cli.compose([override])
  assert exit_.value.code == usage.EXIT_USER


def test_compose_applies_experiment_and_preset():
  cfg = mjxevo.compose(['experiment=hexapod', 'preset=quick', 'generations=7'])
  assert cfg.robot.legs == 6 and cfg.experiment == 'hexapod'
  assert (cfg.evolution.population, cfg.evolution.generations, cfg.sim.episode_s) == (64, 7, 20.0)
