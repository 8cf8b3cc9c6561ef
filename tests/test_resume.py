"""Resume: a run killed at any moment and resumed ends exactly like the same run left alone.

Two halves. Subprocesses of `mjxevo train` on the CPU MuJoCo backend (a few seconds each:
nothing to compile but selection) are SIGKILLed from outside after the first checkpoint
appears, and from inside at named moments of a write (runio.crash_point), then resumed;
champions, checkpoints and metrics.jsonl (less its wall-clock fields) must equal those of
an uninterrupted run. Commands whose process is not what is checked (the uninterrupted run,
a resume, a refusal) run in the test's own process (mjxevo_here). On MJX the loop is driven
in-process, with the experiment and the compiled step shared by the whole module, and a
crash is an exception at the same points.
"""

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import memoise_compiles
from mujoco import mjx
from same_run import assert_same_run, metrics

from mjxevo import checkpoint, config, loop, runio
from mjxevo.runio import RunError, WriteError

MJXEVO = [sys.executable, '-m', 'mjxevo.cli']


def champions(run_dir):
  return runio.load_champions(run_dir)


def final_state(run_dir):
  ck = checkpoint.latest(run_dir)
  return ck.generation, dict(np.load(ck.path / 'state.npz'))


def tree(run_dir):
  """Every file of a run folder (but Hydra's log) with its bytes."""
  return {
    str(p.relative_to(run_dir)): p.read_bytes()
    for p in Path(run_dir).rglob('*')
    if p.is_file() and p.suffix != '.log'
  }


# ---------------------------------------------------------------------------- subprocesses

CPU_ARGS = [
  'population=6',
  'generations=8',
  'seeds=[0,1]',
  'sim.episode_s=1',
  'sim.backend=mujoco',
  'sim.threads=1',
  'run.generations_per_call=2',
  'run.checkpoint_every=2',
  'run.keep_checkpoints=2',
  'run.progress=false',
]


def env(crash=None, **extra):
  e = {**os.environ, 'JAX_PLATFORMS': 'cpu', 'HYDRA_FULL_ERROR': '0', **extra}
  e.pop('MJXEVO_CRASH_AT', None)
  if crash:
    e['MJXEVO_CRASH_AT'] = crash
  return e


def mjxevo(*args, crash=None, timeout=600, **environ):
  p = subprocess.run(
    [*MJXEVO, *args],
    env=env(crash, **environ),
    capture_output=True,
    text=True,
    timeout=timeout,
    cwd=Path(__file__).parent.parent,
  )
  return p


def mjxevo_here(mp: pytest.MonkeyPatch, *args):
  """(exit status, stdout, stderr) of ``mjxevo ARGS`` run in this process (cli.main), for a
  command whose own process is not what a test checks: in the environment :func:`env` gives
  a subprocess (set through ``mp``, as are sys.argv and logging.raiseExceptions), the root
  logger's handlers as they were before it (Hydra's, which write to the captured stdout and
  the run's log, closed)."""
  import contextlib
  import io
  import logging

  from mjxevo import cli

  mp.setenv('JAX_PLATFORMS', 'cpu')
  mp.setenv('HYDRA_FULL_ERROR', '0')
  mp.delenv('MJXEVO_CRASH_AT', raising=False)
  mp.setattr(sys, 'argv', list(sys.argv))  # cmd_train sets it for Hydra
  mp.setattr(logging, 'raiseExceptions', logging.raiseExceptions)  # train's app sets it
  root = logging.getLogger()
  handlers, level = list(root.handlers), root.level
  out, err = io.StringIO(), io.StringIO()
  try:
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
      cli.main(list(args))
    code = 0
  except SystemExit as e:
    code = e.code or 0
  finally:
    for h in root.handlers:
      if h not in handlers:
        h.close()
    root.handlers[:] = handlers
    root.setLevel(level)
  return code, out.getvalue(), err.getvalue()


def train_args(run_dir, *extra, args=CPU_ARGS):
  return ['train', *args, f'hydra.run.dir={run_dir}', *extra]


def kill_after_first_checkpoint(run_dir, *extra, args=CPU_ARGS, **environ):
  """Starts a run and SIGKILLs it from outside once its first checkpoint is published."""
  p = subprocess.Popen(
    [*MJXEVO, *train_args(run_dir, *extra, args=args)],
    env=env(**environ),
    stdout=subprocess.DEVNULL,
    stderr=subprocess.DEVNULL,
    cwd=Path(__file__).parent.parent,
  )
  deadline = time.monotonic() + 300
  while time.monotonic() < deadline and p.poll() is None:
    if list((run_dir / 'checkpoints').glob('gen_*')):
      p.send_signal(signal.SIGKILL)
      break
    time.sleep(0.01)
  return p.wait()


@pytest.fixture(scope='module')
def cpu_reference(tmp_path_factory):
  """The run left alone, trained in this process (mjxevo_here): the runs it is compared
  with are killed in processes of their own."""
  run_dir = tmp_path_factory.mktemp('cpu') / 'reference'
  with pytest.MonkeyPatch.context() as mp:
    code, _, err = mjxevo_here(mp, *train_args(run_dir))
  assert code == 0, err
  assert len(runio.read_metrics(run_dir)) == 16  # 8 generations × 2 seeds
  return run_dir


def test_sigkill_then_crashes_mid_write_then_resume_equals_uninterrupted(
  cpu_reference, tmp_path, monkeypatch
):
  """Killed three times in processes of its own, then resumed (in this process: it reads
  only the folder)."""
  run_dir = tmp_path / 'run'
  assert kill_after_first_checkpoint(run_dir) == -signal.SIGKILL
  assert len(runio.read_metrics(run_dir)) < 16

  # killed inside an append: half a line of the second call's rows is on disk
  p = mjxevo(*train_args(run_dir, 'resume=true'), crash='metrics.append@2')
  assert p.returncode == -signal.SIGKILL, p.stderr
  assert not (run_dir / 'metrics.jsonl').read_bytes().endswith(b'\n')

  # killed with a complete checkpoint built but not yet published
  p = mjxevo(*train_args(run_dir, 'resume=true'), crash='checkpoint.rename@1')
  assert p.returncode == -signal.SIGKILL, p.stderr
  assert list((run_dir / 'checkpoints').glob('.tmp-gen_*'))

  code, out, err = mjxevo_here(monkeypatch, 'resume', str(run_dir))
  assert code == 0, err
  assert 'resuming at generation' in out
  assert_same_run(cpu_reference, run_dir)
  assert sorted(os.listdir(run_dir / 'checkpoints')) == ['gen_00000006', 'gen_00000008']


def test_resume_refuses_a_changed_config_and_touches_nothing(cpu_reference, tmp_path, monkeypatch):
  """The commands in this process (mjxevo_here): a refusal is one line on stderr and exit
  status 2, whatever process it runs in."""
  run_dir = tmp_path / 'run'
  shutil.copytree(cpu_reference, run_dir)
  before = tree(run_dir)
  code, _, err = mjxevo_here(monkeypatch, 'resume', str(run_dir), 'population=8', 'sim.dt=0.02')
  err = err.strip()
  assert code == 2 and err.count('\n') == 0 and 'Traceback' not in err, err
  assert 'config differs in evolution.population, sim.dt' in err
  assert tree(run_dir) == before  # Hydra's .hydra/ record put back too
  # a fresh run into a used folder would overwrite it: refused
  code, _, err = mjxevo_here(monkeypatch, *train_args(run_dir))
  assert code == 2 and 'already holds a run' in err
  assert tree(run_dir) == before


@pytest.mark.slow
@pytest.mark.parametrize(
  'crash',
  [
    'metrics.append@1',
    'write:champions.npz@2',
    'checkpoint.commit@1',
    'checkpoint.rename@2',
    'checkpoint.prune@1',
    'checkpoint.saved@3',
    'write:config.json@1',
  ],
)
def test_crash_at_each_point_then_resume(cpu_reference, tmp_path, crash):
  run_dir = tmp_path / 'run'
  p = mjxevo(*train_args(run_dir), crash=crash)
  assert p.returncode == -signal.SIGKILL, p.stderr
  p = mjxevo('resume', str(run_dir))
  assert p.returncode == 0, p.stderr
  assert_same_run(cpu_reference, run_dir)


@pytest.mark.slow
@pytest.mark.parametrize('delay', [0.5, 2.0, 4.0, 6.0])
def test_sigkill_at_random_moments_then_resume(cpu_reference, tmp_path, delay):
  run_dir = tmp_path / 'run'
  for _ in range(3):  # killed up to three times, each `delay` s after it started
    p = subprocess.Popen(
      [*MJXEVO, *train_args(run_dir, 'resume=true')],
      env=env(),
      stdout=subprocess.DEVNULL,
      stderr=subprocess.DEVNULL,
    )
    try:
      p.wait(timeout=delay)
    except subprocess.TimeoutExpired:
      p.kill()
      p.wait()
  p = mjxevo(*train_args(run_dir, 'resume=true'))
  assert p.returncode == 0, p.stderr
  assert_same_run(cpu_reference, run_dir)


MJX_ARGS = [
  'population=4',
  'generations=6',
  'seeds=[0,1]',
  'sim.episode_s=2',
  'run.generations_per_call=2',
  'run.checkpoint_every=2',
  'run.progress=false',
]


@pytest.mark.slow
def test_mjx_subprocess_sigkill_then_resume(tmp_path):
  """The same on MJX, three real processes (a shared compilation cache saves recompiles)."""
  cache = {'JAX_COMPILATION_CACHE_DIR': str(tmp_path / 'jax-cache')}
  p = mjxevo(*train_args(tmp_path / 'reference', args=MJX_ARGS), **cache)
  assert p.returncode == 0, p.stderr
  run_dir = tmp_path / 'run'
  assert kill_after_first_checkpoint(run_dir, args=MJX_ARGS, **cache) == -signal.SIGKILL
  assert len(runio.read_metrics(run_dir)) < 12
  p = mjxevo('resume', str(run_dir), **cache)
  assert p.returncode == 0, p.stderr
  assert_same_run(tmp_path / 'reference', run_dir)


# ---------------------------------------------------------------------------- MJX in-process

MJX = config.from_dict(
  {
    'population': 4,
    'generations': 4,
    'seeds': [0, 1],
    'sim': {'episode_s': 1.0},
    'run': {
      'generations_per_call': 2,
      'checkpoint_every': 2,
      'keep_checkpoints': 2,
      'progress': False,
    },
  }
)


class SimulatedCrash(BaseException):
  """A kill, in-process: not an Exception, so no `except Exception` handles it."""


@pytest.fixture(scope='module')
def shared_compiles():
  """make_experiment and compile_step memoised for the module: one MJX compile in all."""
  with pytest.MonkeyPatch.context() as mp:
    # The initial state's forward pass, jitted: 12 s instead of ~40 s eagerly (reported).
    mp.setattr(mjx, 'forward', jax.jit(mjx.forward))
    yield memoise_compiles(mp)


def run(cfg, run_dir, **run_kw):
  return loop.run(
    cfg.replace(run=dataclasses.replace(cfg.run, **run_kw)), run_dir, log=lambda *_: None
  )


def changed(cfg, section, **kw):
  return cfg.replace(**{section: dataclasses.replace(getattr(cfg, section), **kw)})


def crash_at(monkeypatch, target):
  name, _, count = target.partition('@')
  hits = [0]

  def crash_point(point):
    if point == name:
      hits[0] += 1
      if hits[0] == int(count or 1):
        raise SimulatedCrash(target)

  monkeypatch.setattr(runio, 'crash_point', crash_point)
  monkeypatch.setattr(checkpoint, 'crash_point', crash_point)


@pytest.fixture(scope='module')
def mjx_reference(shared_compiles, tmp_path_factory):
  run_dir = tmp_path_factory.mktemp('mjx') / 'reference'
  summary = run(MJX, run_dir)
  assert summary['generations'] == 4 and len(summary['champion_fitness']) == 2
  return run_dir


def test_mjx_same_config_same_bits(mjx_reference, tmp_path):
  """Determinism: a second run of the same config and seeds gives identical metrics."""
  run(MJX, tmp_path / 'again')
  assert_same_run(mjx_reference, tmp_path / 'again')
  rows = runio.read_metrics(mjx_reference)
  assert [(r['generation'], r['seed']) for r in rows] == [(g, s) for g in range(4) for s in (0, 1)]
  assert all(np.isfinite(r['best']) and r['best'] > 0 for r in rows)
  # the champion only improves, and equals the best seen so far
  for s in (0, 1):
    best = np.maximum.accumulate([r['best'] for r in rows if r['seed'] == s])
    np.testing.assert_array_equal([r['champion'] for r in rows if r['seed'] == s], best)


@pytest.mark.parametrize(
  'target', ['checkpoint.saved@1', 'metrics.append@2', 'checkpoint.rename@2']
)
def test_mjx_crash_then_resume_equals_uninterrupted(mjx_reference, tmp_path, monkeypatch, target):
  run_dir = tmp_path / 'run'
  crash_at(monkeypatch, target)
  with pytest.raises(SimulatedCrash):
    run(MJX, run_dir)
  monkeypatch.undo()
  summary = run(MJX, run_dir, resume=True)
  assert summary['resumed_from'] == 2  # the checkpoint after the first call
  assert_same_run(mjx_reference, run_dir)


def test_mjx_extending_a_finished_run_equals_the_longer_run(mjx_reference, tmp_path):
  run_dir = tmp_path / 'run'
  run(changed(MJX, 'evolution', generations=2), run_dir)
  assert len(runio.read_metrics(run_dir)) == 4
  summary = run(MJX, run_dir, resume=True, checkpoint_every=1, log_every=3)
  assert summary['resumed_from'] == 2
  assert_same_run(mjx_reference, run_dir)
  # resuming a finished run again does nothing, and changes nothing
  before = tree(run_dir)
  run(MJX, run_dir, resume=True)
  assert metrics(run_dir) == metrics(mjx_reference) and tree(run_dir).keys() == before.keys()


def test_mjx_refused_resumes_leave_the_folder_as_it_was(mjx_reference, tmp_path):
  run_dir = tmp_path / 'run'
  shutil.copytree(mjx_reference, run_dir)
  before = tree(run_dir)
  cases = [
    (
      changed(MJX, 'sim', diverge_speed=50.0),
      'differs in sim.diverge_speed (sim.diverge_speed 100.0 → 50.0)',
    ),
    (changed(MJX, 'run', generations_per_call=1), 'differs in run.generations_per_call'),
    (changed(MJX, 'run', seeds=(0, 2)), 'differs in run.seeds'),
    (changed(MJX, 'evolution', generations=3), 'checkpoint is at generation 4, past generations=3'),
  ]
  for cfg, needle in cases:
    with pytest.raises(RunError) as e:
      run(cfg, run_dir, resume=True)
    assert needle in str(e.value) and '\n' not in str(e.value), str(e.value)
  with pytest.raises(RunError, match='already holds a run'):
    run(MJX, run_dir)
  assert tree(run_dir) == before


def test_mjx_full_disk_mid_run_then_resume(mjx_reference, tmp_path, monkeypatch):
  """ENOSPC on the 2nd call's writes: one line, whole lines only; resumed: as if never."""
  run_dir = tmp_path / 'run'
  real, appends = os.fsync, [0]

  def fsync(fd):
    if os.readlink(f'/proc/self/fd/{fd}') == str(run_dir / 'metrics.jsonl'):
      appends[0] += 1
      if appends[0] == 2:  # the disk is full when the second call's rows are flushed
        raise OSError(28, os.strerror(28))
    return real(fd)

  monkeypatch.setattr(os, 'fsync', fsync)
  with pytest.raises(WriteError) as e:
    run(MJX, run_dir)
  monkeypatch.undo()
  msg = str(e.value)
  assert '\n' not in msg and 'No space left on device' in msg
  assert 'checkpoint of generation 2 is intact' in msg and 'mjxevo resume' in msg
  assert (run_dir / 'metrics.jsonl').read_bytes().endswith(b'\n')
  assert checkpoint.latest(run_dir).generation == 2
  run(MJX, run_dir, resume=True)
  assert_same_run(mjx_reference, run_dir)


def test_mjx_resume_of_a_checkpoint_from_before_champion_lanes(mjx_reference, tmp_path):
  """A run checkpointed before EvoState.champion_lane resumes (checkpoint.ADDED) and
  computes the same numbers; its champions count as scored at robot 0 until beaten."""
  import collections

  run_dir = tmp_path / 'run'
  shutil.copytree(mjx_reference, run_dir)
  shutil.rmtree(run_dir / 'checkpoints' / 'gen_00000004')
  ck = checkpoint.latest(run_dir)
  with np.load(ck.path / 'state.npz') as z:
    arrays = dict(z)
  # Then there was no strategy state either (EvoState.strategy, checkpoint.UNREAD).
  before = collections.namedtuple(
    'EvoState', [k for k in arrays if k != 'champion_lane' and not k.startswith('strategy.')]
  )
  checkpoint.save(
    run_dir,
    before(**{k: arrays[k] for k in before._fields}),
    generation=2,
    config_doc=ck.meta['run'],
    metrics=ck.meta['metrics'],
    keep=2,
  )
  champs = runio.load_champions(run_dir)
  np.savez(run_dir / 'champions.npz', **{k: champs[k] for k in runio.CHAMPION_KEYS})
  lines = []
  loop.run(MJX.replace(run=dataclasses.replace(MJX.run, resume=True)), run_dir, log=lines.append)
  assert any('the checkpoint of generation 2 predates champion lanes' in x for x in lines)
  assert metrics(run_dir) == metrics(mjx_reference)
  ca, cb = champions(mjx_reference), champions(run_dir)
  for k in ('seeds', 'genomes', 'fitness', 'generation'):
    np.testing.assert_array_equal(ca[k], cb[k])
  # A seed whose champion improved after generation 2 knows its lane again; others: 0.
  rows = metrics(mjx_reference)
  beaten = [[r['champion'] for r in rows if r['seed'] == s][1:] for s in (0, 1)]
  beaten = np.array([b[-1] > b[0] for b in beaten])
  np.testing.assert_array_equal(cb['lanes'], np.where(beaten, ca['lanes'], 0))
  (ga, sa), (gb, sb) = final_state(mjx_reference), final_state(run_dir)
  assert ga == gb == 4 and sorted(sa) == sorted(sb)
  for k in sa:
    np.testing.assert_array_equal(sb[k], sa[k] if k != 'champion_lane' else cb['lanes'])
