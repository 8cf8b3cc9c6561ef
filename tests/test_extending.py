"""What the README's "Extending mjxevo" shows a user doing, outside the package: a robot
variant is one YAML file in a folder of their own, found with Hydra's ``--config-dir`` and
selected with ``robot=NAME``; train, resume and eval all find it. (A new fitness, one class
and ``sim.fitness=NAME``: tests/test_fitness.py.)"""

import json
import math
import sys

import mujoco
import pytest
from conftest import memoise_compiles

from mjxevo import cli, runio

# The README's example, word for word.
LONGLEG = """\
# A quadruped on 0.6 m legs (the paper's are 0.45 m), their mass scaled with their length.
leg_length: 0.6
leg_mass: 0.33
"""
# On CPU MuJoCo: the robot variant, not the physics backend, is under test, and the C engine
# has no episode to compile (MJX takes any robot alike: tests/test_robot.py).
TINY = [
  'population=4',
  'generations=1',
  'sim.episode_s=0.1',
  'seeds=[0]',
  'run.progress=false',
  'sim.backend=mujoco',
]


@pytest.fixture
def user(tmp_path, monkeypatch):
  """The user's working folder, their own my_configs/robot/longleg.yaml in it."""
  (tmp_path / 'my_configs' / 'robot').mkdir(parents=True)
  (tmp_path / 'my_configs' / 'robot' / 'longleg.yaml').write_text(LONGLEG)
  monkeypatch.chdir(tmp_path)
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  return tmp_path


def test_a_new_robot_variant_is_one_yaml_in_the_users_folder(user, capsys, monkeypatch):
  run = user / 'runs' / 'longleg'
  memoise_compiles(monkeypatch)  # resume's generation is train's program: one compile
  cli.main(['train', 'robot=longleg', '--config-dir', 'my_configs', *TINY, f'hydra.run.dir={run}'])
  cfg = runio.read_config(run)
  assert (cfg.robot.leg_length, cfg.robot.leg_mass) == (0.6, 0.33)
  stock = cli.compose_config(TINY)
  assert stock.robot.leg_length == 0.45 and cfg.results_hash() != stock.results_hash()
  assert cfg.replace(robot=stock.robot).results_hash() == stock.results_hash()  # only the robot
  m = mujoco.MjModel.from_xml_path(str(run / 'model.xml'))  # the model the run simulated
  assert [2 * m.geom(f'{leg}_leg').size[1] for leg in ('LF', 'RF', 'LR', 'RR')] == pytest.approx(
    [0.6] * 4
  )
  assert m.body('torso').pos[2] > 0.6  # it starts standing on its longer legs
  # with any experiment, and with Hydra's own override in place of --config-dir
  bumps = cli.compose_config(
    ['experiment=bumps', 'robot=longleg', 'hydra.searchpath=[file://my_configs]']
  )
  assert bumps.terrain.kind == 'bumps' and bumps.robot == cfg.robot
  rows = runio.read_metrics(run)
  assert [r['generation'] for r in rows] == [0]
  assert all(math.isfinite(r['best']) and r['best'] > 0 and r['diverged'] == 0 for r in rows)

  # resume replays the config folder (Hydra records it in .hydra/hydra.yaml)
  cli.main(['resume', str(run), 'generations=2'])
  assert runio.read_config(run).robot.leg_length == 0.6
  assert [r['generation'] for r in runio.read_metrics(run)] == [0, 1]

  # eval composes with it too: the hand-designed trot on the user's robot and on the stock
  # one, 0.1 s each
  hand = ['controller=hand', 'sim.episode_s=0.1', 'sim.backend=mujoco', '--json']
  fitness = []
  for robot in (['robot=longleg', '-cd', 'my_configs'], []):
    capsys.readouterr()
    cli.main(['eval', *robot, *hand])
    out = json.loads(capsys.readouterr().out.splitlines()[-1])  # after the train's log lines
    assert not out['diverged'][0] and math.isfinite(out['fitness'][0]) and out['fitness'][0] > 0
    fitness.append(out['fitness'][0])
  assert fitness[0] != fitness[1]


def test_without_the_config_folder_the_variant_is_one_line_naming_the_options(user, capsys):
  with pytest.raises(SystemExit) as e:
    cli.main(['train', 'robot=longleg', *TINY])
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0
  assert "Could not find 'robot/longleg'" in err and 'quadruped' in err
  with pytest.raises(SystemExit) as e:
    cli.main(['train', 'robot=longleg', '-cd', 'nowhere', *TINY])
  assert e.value.code == 2 and '--config-dir nowhere: no such folder' in capsys.readouterr().err
