"""The command line a user meets: --help for every command, one clear line and exit status 2
for a mistake, progress bars that suit both a terminal and a log file."""

import io
import json
import subprocess
import sys

import pytest


def mjxevo(*args, timeout=120):
  return subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', *args], capture_output=True, text=True, timeout=timeout
  )


@pytest.mark.parametrize(
  'override, words',
  [
    ('robot.legs=5', ['robot.legs=5', '4, 6, 8, 10, 12']),
    ('evolution.population=-3', ['evolution.population=-3', 'allowed']),
    ('sim.solver=magic', ['sim.solver', "'newton'"]),
    ('controller=banana', ['controller/banana']),
    ('robot.nolegs=1', ['robot.nolegs']),
    ('seeds=[0,0]', ['run.seeds', 'distinct']),
  ],
)
def test_bad_value_gives_one_line_and_exit_2(capsys, override, words):
  code, _, err = _help(capsys, 'train', override)  # in this process: the shell's below
  lines = [ln for ln in err.splitlines() if ln.strip()]
  assert code == 2 and len(lines) == 1, err
  assert lines[0].startswith('mjxevo: error: ')
  for w in words:
    assert w in lines[0]


def test_a_bad_value_from_the_shell_is_one_line_and_exit_2():
  r = mjxevo('train', 'robot.legs=5')
  assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
  assert [ln for ln in r.stderr.splitlines() if ln.strip()] == [
    'mjxevo: error: robot.legs=5: allowed: 4, 6, 8, 10, 12 (rows of two legs)'
  ]


def test_unknown_command_and_missing_run_folder(tmp_path, capsys):
  code, _, err = _help(capsys, 'fly')
  assert code == 2 and "unknown command 'fly'" in err
  code, _, err = _help(capsys, 'eval', str(tmp_path / 'nope'))
  assert code == 2 and 'no such run folder' in err
  code, _, err = _help(capsys, 'eval', str(tmp_path))
  assert code == 2 and 'not a run folder' in err


def test_train_then_eval_json(tmp_path):
  run = tmp_path / 'run'  # in 2 chunks, which eval takes from the run's config
  r = mjxevo(
    'train',
    'generations=2',
    'population=4',
    'sim.episode_s=0.5',
    'seeds=[3]',
    'run.eval_chunks=2',
    'run.progress=false',
    f'hydra.run.dir={run}',
    timeout=300,
  )
  assert r.returncode == 0, r.stderr
  r = mjxevo('eval', str(run), '--json', timeout=300)
  assert r.returncode == 0, r.stderr
  out = json.loads(r.stdout)  # stdout is exactly one JSON object
  assert out['seeds'] == [3] and out['generation'] == 2
  assert abs(out['fitness'][0] - out['saved_fitness'][0]) <= 1e-4 * max(1, out['saved_fitness'][0])


# ------------------------------------------------------------------------------ --help


def _help(capsys, *argv):
  """(exit status, stdout, stderr) of cli.main(argv), in this process."""
  from mjxevo import cli

  try:
    cli.main(list(argv))
    code = 0
  except SystemExit as e:
    code = e.code or 0
  out, err = capsys.readouterr()
  return code, out, err


COMMANDS = ['train', 'resume', 'eval', 'gait', 'render', 'report', 'study', 'study-report', 'bench']


def test_the_commands_listed_here_are_all_of_them():
  from mjxevo import cli

  assert sorted(cli.COMMANDS) == sorted(COMMANDS)


@pytest.mark.parametrize('flag', ['--help', '-h'])
@pytest.mark.parametrize('name', COMMANDS)
def test_every_command_answers_help_with_its_usage(capsys, name, flag):
  code, out, err = _help(capsys, name, flag)
  assert code == 0 and err == '', err
  assert out.startswith(f'usage: mjxevo {name} '), out[:200]
  assert _help(capsys, 'help', name) == (code, out, err)  # `mjxevo help COMMAND`


def test_help_of_train_is_mjxevos_and_hydras_stays_reachable(capsys):
  code, out, _ = _help(capsys, 'train', 'experiment=flat', '--help')
  assert code == 0
  assert 'experiment: bumps, flat, hexapod, universal' in out  # the config groups
  assert 'controller: hand, modular, nonmodular, pair' in out and '--multirun' in out
  code, out, _ = _help(capsys, 'train', '--hydra-help')
  assert code == 0 and '== Flags ==' in out and '--cfg' in out


def test_help_exits_0_from_the_shell():
  r = mjxevo('eval', '--help')
  assert r.returncode == 0 and r.stderr == '', r.stderr
  assert r.stdout.startswith('usage: mjxevo eval RUN_DIR [--json] [--record [--every K]]')
  r = mjxevo()
  assert r.returncode == 0 and 'mjxevo COMMAND --help' in r.stdout


@pytest.mark.parametrize(
  'argv, message',
  [
    (['eval', '--bogus'], 'eval: unrecognized arguments: --bogus'),
    (['eval', '{run}', 'population=4'], 'eval RUN_DIR takes no overrides'),
    (['eval', '{missing}', '--json'], 'missing: no such run folder'),
    (['eval', '{run}', '--every=', '--record'], '--every: expected a number of control steps'),
    (['resume'], 'usage: mjxevo resume RUN_DIR [OVERRIDES...]'),
    (['resume', 'generations=5'], 'usage: mjxevo resume RUN_DIR [OVERRIDES...]'),
    (['resume', '{run}', '--bogus'], 'resume: unrecognized arguments: --bogus'),
    (['resume', '{missing}', 'generations=5'], 'missing: no such run folder'),
    (['resume', '{run}'], 'not a run folder (no config.json, no .hydra/overrides.yaml)'),
  ],
)
def test_eval_and_resume_mistakes_are_one_line(tmp_path, capsys, argv, message):
  argv = [a.format(run=tmp_path, missing=tmp_path / 'missing') for a in argv]
  code, out, err = _help(capsys, *argv)
  lines = err.strip().splitlines()
  assert code == 2 and len(lines) == 1 and lines[0].startswith('mjxevo: error: '), err
  assert message in lines[0], lines[0]


# -------------------------------------------------------------------- progress bars


class _Clock:
  def __init__(self):
    self.t = 100.0

  def __call__(self):
    return self.t


class _Terminal(io.StringIO):
  def isatty(self):
    return True


def test_progress_in_a_log_is_a_whole_line_every_interval(monkeypatch):
  from mjxevo import progress

  clock = _Clock()
  monkeypatch.setattr(progress.time, 'monotonic', clock)
  log = io.StringIO()
  bar = progress.bar(total=100, unit='gen', stream=log, interval_s=10.0)
  for _ in range(100):  # a generation a second for 100 s
    clock.t += 1.0
    bar.update(1)
    bar.set_postfix(best=0.5, steps_s='1.2e+06')
  bar.close()
  text = log.getvalue()
  lines = text.splitlines()
  assert '\r' not in text and text.endswith('\n')
  assert len(lines) == 10, text  # one per 10 s, the last at 100/100
  assert lines[0].startswith(' 10%') and '10/100 [00:10<01:30' in lines[0]
  assert lines[-1].startswith('100%') and '100/100' in lines[-1]
  assert all(ln.endswith('gen/s, best=0.5, steps_s=1.2e+06]') for ln in lines)


def test_progress_shorter_than_the_interval_writes_its_last_line_only():
  from mjxevo import progress

  log = io.StringIO()
  for _ in progress.bar(range(600), desc='render seed 1', unit='frame', stream=log):
    pass
  lines = log.getvalue().splitlines()
  assert len(lines) == 1 and lines[0].startswith('render seed 1: 100%') and '600/600' in lines[0]
  log = io.StringIO()
  with progress.bar(total=3, initial=1, desc='record', stream=log) as bar:
    bar.set_postfix_str('2 robots')
    bar.update(2)
  assert log.getvalue().count('\n') == 1 and '3/3' in log.getvalue()
  assert '2 robots' in log.getvalue()


def test_progress_on_a_terminal_is_tqdms_bar_and_disabled_is_silent():
  from tqdm import tqdm

  from mjxevo import progress

  term = _Terminal()
  bar = progress.bar(total=5, unit='gen', stream=term)
  assert isinstance(bar, tqdm)
  bar.update(5)
  bar.close()
  assert '\r' in term.getvalue() and '5/5' in term.getvalue()  # redrawn in place, as before
  for stream in (io.StringIO(), _Terminal()):
    for _ in progress.bar(range(3), enabled=False, stream=stream):
      pass
    assert stream.getvalue() == ''


def test_the_packages_bars_are_made_by_the_progress_helper(monkeypatch):
  from mjxevo import config, loop_report, progress
  from mjxevo.analysis import record

  monkeypatch.setattr(sys, 'stderr', io.StringIO())
  cfg = config.from_dict({})
  assert isinstance(loop_report.progress_bar(cfg, 10, 2), progress.LogBar)
  assert isinstance(record._progress(2, 'record run', True), progress.LogBar)
  monkeypatch.setattr(sys, 'stderr', _Terminal())
  bar = loop_report.progress_bar(cfg, 10, 2)
  assert not isinstance(bar, progress.LogBar) and bar.n == 2
  bar.close()


# ------------------------------------------------------------------- Hydra's own flags


@pytest.mark.parametrize(
  'flag, sections',
  [
    (['--cfg', 'job'], {'job'}),
    (['-c', 'job'], {'job'}),
    (['--cfg=job'], {'job'}),
    (['--cfg', 'hydra'], {'hydra'}),
    (['-c', 'all'], {'job', 'hydra'}),
  ],
)
def test_cfg_prints_the_composed_config_and_trains_nothing(
  capsys, monkeypatch, tmp_path, flag, sections
):
  """`--cfg job` as Hydra users type it: the flag's value is not an override, and overrides
  may follow it."""
  import yaml

  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  run = tmp_path / 'run'
  code, out, err = _help(
    capsys, 'train', 'robot.leg_length=0.55', *flag, 'population=6', f'hydra.run.dir={run}'
  )
  assert code == 0, err
  doc = yaml.safe_load(out)
  assert ('hydra' in doc) == ('hydra' in sections)
  if 'job' in sections:
    assert doc['robot']['leg_length'] == 0.55 and doc['population'] == 6
  else:
    assert set(doc) == {'hydra'}
  if 'hydra' in sections:
    assert doc['hydra']['run']['dir'] == str(run)
    assert doc['hydra']['overrides']['task'] == ['robot.leg_length=0.55', 'population=6']
  assert not (run / 'config.json').exists() and not (run / '.hydra').exists()
