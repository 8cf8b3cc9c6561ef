"""Sharding over (virtual CPU) devices: the same runs, partitioned by XLA."""

import dataclasses
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mjxevo import checkpoint, config, distributed, runio
from mjxevo.config import ConfigError, RunConfig

SCRIPT = r"""
import json, os, sys
sys.path.insert(0, {tests!r})
import numpy as np
from conftest import small_config
from mjxevo import train, distributed
out = {{}}
for mode in {modes!r}:  # 'single' or a shard axis, then ':k' for run.eval_chunks=k
  where, _, chunks = mode.partition(':')
  run = {{'eval_chunks': int(chunks or 0), 'shard': 'seeds' if where == 'single' else where}}
  if where == 'single' and {axis!r}:
    run['shard'] = {axis!r}  # a single device cuts its chunks along run.shard too
  cfg = small_config(evolution={{'population': 8, 'generations': {gens}}},
                     sim={{'episode_s': 1.0}}, run=run)
  exp = train.make_experiment(cfg)
  st = train.init_states(exp)
  if where != 'single':
    st = distributed.place(st, distributed.make_mesh('all'), where)
  c, _ = train.compile_step(exp, st, {gens})
  r = train.run_call(c, st)
  out[mode] = {{k: np.asarray(v).tolist() for k, v in r.metrics.items()}}
  out[mode]['champion'] = np.asarray(r.state.champion).tolist()
  out[mode]['population'] = np.asarray(r.state.population).tolist()
  out[mode]['sharding'] = str(r.state.population.sharding.spec
                              if hasattr(r.state.population.sharding, 'spec') else 'single')
print(json.dumps(out))
"""

# XLA's CPU dots on one thread: Eigen's multi-threaded kernels round differently when the
# devices of one process share XLA's thread pool (see assert_close).
ONE_THREAD = '--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1'


def run_on_devices(n, modes, gens=2, flags='', axis=''):
  env = {
    **os.environ,
    'JAX_PLATFORMS': 'cpu',
    'XLA_FLAGS': f'--xla_force_host_platform_device_count={n} {flags}'.strip(),
  }
  code = SCRIPT.format(tests=str(Path(__file__).parent), modes=list(modes), gens=gens, axis=axis)
  r = subprocess.run(
    [sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=600
  )
  assert r.returncode == 0, r.stderr[-2000:]
  return json.loads(r.stdout.strip().splitlines()[-1])


def assert_close(a, b):
  """Agreement to float32 round-off, not bitwise, by default: why (issue 6).

  Measured on this CPU backend (AVX-512, 2 virtual devices; population 8, 2 seeds, 1 s
  episodes), evaluating the same 16 genomes:
  - GSPMD's partitioned program is not the cause: jit on seed-sharded input and a
    ``shard_map`` of the same evaluation agree to the bit.
  - A device of a 2-device run computes differently from one device given the same 8
    genomes, because of Eigen's multi-threaded dot kernels (XLA's intra-op pool is shared
    by the devices); with ``--xla_cpu_multi_thread_eigen=false`` the two agree to the bit.
  - Even single-threaded, a robot's float32 result depends on the size of the batch it is
    evaluated in: against batches of 8, batches of 12/16/20/24/32 differ in 8/6/13/7/32 of
    their lanes, by up to 6e-5 relative (multi-threaded, one genome copied into 16 lanes:
    lanes 8-15 leave lane 0's trajectory at step 13 of 100). No padding or shard size
    (multiples of 8 or 16) removes this. The op was not isolated: each MJX stage jitted
    alone, plain and batched dots and the transcendental ops are lane-invariant; the
    dependence appears only in the whole fused episode, whose emitted code depends on the
    batch shape.
  A single-device run of the default ``run.eval_chunks=0`` (one chunk per device)
  evaluates seeds × population robots in one batch, a run over k devices k batches of 1/k
  of it, so they round differently, and contact dynamics amplify round-off over an
  episode: best and mean differ by up to 4e-5 (relative) after two generations. The same
  ``run.eval_chunks`` on both removes the second cause, single-threaded Eigen the first:
  then they are equal to the bit
  (test_seed_sharded_run_matches_single_device_and_equals_it_chunked_alike).
  """
  import numpy as np

  for k in ('best', 'mean', 'champion_fitness', 'champion'):
    np.testing.assert_allclose(a[k], b[k], rtol=1e-3, atol=1e-5, err_msg=k)
  assert a['diverged'] == b['diverged']


def assert_same(a, b):
  """Metrics, champions and next populations identical to the bit."""
  import numpy as np

  for k in ('best', 'mean', 'std', 'champion_fitness', 'diverged', 'champion', 'population'):
    np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def test_seed_sharded_run_matches_single_device_and_equals_it_chunked_alike():
  """A seed-sharded run agrees with the default single-device run (one chunk) to float32
  round-off (assert_close), and equals to the bit a single device evaluating 2 chunks
  (assert_same), over 3 generations; one subprocess for the three runs (each costs a
  compile).

  With single-threaded Eigen (ONE_THREAD) each chunk runs the program each device of the
  sharded run runs, on the same 8 robots, in the same lanes. Measured 2026-12-12 (this
  2-core CPU): both equal to the bit in every metric, champion and population over 3
  generations, for run.shard=seeds and =population; the unchunked single-device run differs
  from them from the first generation on (best of seed 1 by 1.4e-5 relative, mean by
  2.5e-6). The
  sharded run's genomes never leave their device (XLA's partitioned program has no
  collective before the episode). With XLA's default multi-threaded Eigen the chunked run
  still differs from the sharded one (after 3 generations best by 1.1e-6, mean by 9.4e-4,
  std by 3.1e-2 relative; champions and populations equal).
  """
  out = run_on_devices(2, ['single', 'single:2', 'seeds'], gens=3, flags=ONE_THREAD)
  assert out['seeds']['sharding'] in ("PartitionSpec('devices',)", "P('devices',)")
  assert len(out['seeds']['best'][0]) == 3
  assert_close(out['seeds'], out['single'])
  assert_same(out['single:2'], out['seeds'])


@pytest.mark.slow
def test_population_sharded_run_matches_single_device():
  out = run_on_devices(2, ['single', 'population'])
  assert out['population']['sharding'] in ("PartitionSpec(None, 'devices')", "P(None, 'devices')")
  assert_close(out['population'], out['single'])


@pytest.mark.slow
def test_chunked_single_device_run_equals_population_sharded_run():
  """As above with run.shard=population: a chunk is half of each seed's population."""
  out = run_on_devices(2, ['single:2', 'population'], gens=3, flags=ONE_THREAD, axis='population')
  assert out['population']['sharding'] in ("PartitionSpec(None, 'devices')", "P(None, 'devices')")
  assert_same(out['single:2'], out['population'])


UNEVEN = r"""
import jax.numpy as jnp
from mjxevo import distributed
from mjxevo.config import ConfigError
from mjxevo.train import EvoState
def state(seeds, pop):
  return EvoState(jnp.zeros((seeds, 2), jnp.uint32), jnp.zeros((seeds, pop, 16)),
                  jnp.zeros(seeds, jnp.int32), jnp.zeros((seeds, 16)), jnp.zeros(seeds),
                  jnp.zeros(seeds, jnp.int32))
mesh = distributed.make_mesh('all')
for st, axis in ((state(3, 8), 'seeds'), (state(3, 8), 'rows'), (state(1, 7), 'population')):
  try:
    distributed.state_sharding(mesh, st, axis)
  except ConfigError as e:
    print(e)
"""


def test_uneven_seed_or_population_split_and_bad_axis_are_refused_clearly():
  env = {
    **os.environ,
    'XLA_FLAGS': '--xla_force_host_platform_device_count=2',
    'JAX_PLATFORMS': 'cpu',
  }
  r = subprocess.run(
    [sys.executable, '-c', UNEVEN], env=env, capture_output=True, text=True, timeout=120
  )
  assert r.returncode == 0, r.stderr[-2000:]
  lines = r.stdout.strip().splitlines()
  assert lines[-3] == (
    'run.seeds: 3 seeds cannot be split evenly over 2 devices; use a '
    'multiple of 2, or run.shard=population'
  )
  assert lines[-2].startswith("run.shard='rows': allowed")
  assert lines[-1] == (
    'evolution.population=7 cannot be split evenly over 2 devices; use a multiple of 2'
  )


def test_eval_chunks_that_do_not_fit_are_refused_in_one_line():
  from mjxevo import train

  with pytest.raises(ConfigError) as e:
    config.from_dict({'evolution': {'population': 8}, 'run': {'seeds': [0, 1], 'eval_chunks': 3}})
  assert str(e.value) == 'run.eval_chunks=3: must divide the 2 × 8 = 16 robots of a generation'
  with pytest.raises(ConfigError) as e:
    config.from_dict(
      {
        'evolution': {'population': 8},
        'run': {'seeds': [0, 1], 'eval_chunks': 16, 'shard': 'population'},
      }
    )
  assert str(e.value) == (
    'run.eval_chunks=16: with run.shard=population must divide evolution.population (8)'
  )
  cfg = config.from_dict(
    {'evolution': {'population': 8}, 'run': {'seeds': [0, 1, 2, 3], 'eval_chunks': 2}}
  )
  train.check_chunks(cfg, 2)
  with pytest.raises(ConfigError) as e:
    train.check_chunks(cfg, 4)
  assert str(e.value) == (
    'run.eval_chunks=2: a run over 4 devices needs a multiple of 4 (each '
    'device evaluates an equal share of the chunks)'
  )


def test_mesh_choices():
  assert distributed.make_mesh('one').devices.size == 1
  with pytest.raises(ConfigError, match="run.devices='some'"):
    distributed.make_mesh('some')


@pytest.mark.slow
def test_train_with_all_devices_from_the_command_line(tmp_path):
  import numpy as np

  env = {
    **os.environ,
    'XLA_FLAGS': '--xla_force_host_platform_device_count=2',
    'JAX_PLATFORMS': 'cpu',
  }
  rows = {}
  for devices in ('one', 'all'):
    run = tmp_path / devices
    r = subprocess.run(
      [
        sys.executable,
        '-m',
        'mjxevo.cli',
        'train',
        'generations=2',
        'population=4',
        'sim.episode_s=0.5',
        'seeds=[0,1]',
        'run.progress=false',
        f'run.devices={devices}',
        f'hydra.run.dir={run}',
      ],
      env=env,
      capture_output=True,
      text=True,
      timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    rows[devices] = [json.loads(x) for x in (run / 'metrics.jsonl').read_text().splitlines()]
  assert len(rows['all']) == len(rows['one']) == 4
  np.testing.assert_allclose(
    [x['best'] for x in rows['all']], [x['best'] for x in rows['one']], rtol=1e-3
  )


# ---------------------------------------------------------------------------- processes
# JAX's multi-controller runtime on localhost: each process a `mjxevo train` of its own,
# with its own virtual CPU device, joined through a coordinator on a free port (issue 6).


def _env(devices: int, **extra) -> dict:
  env = {k: v for k, v in os.environ.items() if not k.startswith(('MJXEVO_', 'SLURM_'))}
  return {
    **env,
    'XLA_FLAGS': f'--xla_force_host_platform_device_count={devices}',
    'JAX_PLATFORMS': 'cpu',
    **extra,
  }


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(('127.0.0.1', 0))
    return s.getsockname()[1]


def train_processes(tmp: Path, per_process: list[list[str]], timeout=600):
  """Runs one `mjxevo train` per argument list as the processes of one distributed run.

  Output goes to files, not pipes: a process blocked on a full pipe would stall the others
  in their next collective. Returns (returncode, stderr) of each.
  """
  env = _env(
    1, MJXEVO_COORDINATOR=f'127.0.0.1:{_free_port()}', MJXEVO_NUM_PROCESSES=str(len(per_process))
  )
  procs, logs = [], []
  try:
    for i, args in enumerate(per_process):
      log = tmp / f'process{i}-{_free_port()}.log'
      logs.append(log)
      with open(log, 'w') as f:
        procs.append(
          subprocess.Popen(
            [sys.executable, '-m', 'mjxevo.cli', 'train', *args],
            env={**env, 'MJXEVO_PROCESS_ID': str(i)},
            stdout=f,
            stderr=subprocess.STDOUT,
          )
        )
    codes = [p.wait(timeout=timeout) for p in procs]
  finally:
    for p in procs:
      if p.poll() is None:
        p.kill()
        p.wait()
  return [(c, log.read_text()) for c, log in zip(codes, logs)]


TINY = [
  'generations=2',
  'population=8',
  'sim.episode_s=0.5',
  'seeds=[0,1]',
  'run.progress=false',
  'run.devices=all',
]


def train_one_process(run: Path, *extra: str, devices=2):
  r = subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', 'train', *TINY, *extra, f'hydra.run.dir={run}'],
    env=_env(devices),
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert r.returncode == 0, r.stderr[-3000:]


def _files(run: Path) -> set[str]:
  return {str(p.relative_to(run)) for p in run.rglob('*') if p.is_file()}


def _same_run(a: Path, b: Path):
  """Same metrics (but timings), champions and checkpointed state, to the bit."""
  import numpy as np

  ma, mb = (runio.read_metrics(r) for r in (a, b))
  drop = ('seconds', 'steps_per_s')
  assert [{k: v for k, v in x.items() if k not in drop} for x in ma] == [
    {k: v for k, v in x.items() if k not in drop} for x in mb
  ]
  ca, cb = (runio.load_champions(r) for r in (a, b))
  for k in ca:
    np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)
  ka, kb = (checkpoint.latest(r) for r in (a, b))
  assert ka.generation == kb.generation
  with np.load(ka.path / 'state.npz') as za, np.load(kb.path / 'state.npz') as zb:
    assert za.files == zb.files
    for k in za.files:
      np.testing.assert_array_equal(za[k], zb[k], err_msg=k)
  return ma


@pytest.fixture(scope='module')
def two_process_run(tmp_path_factory):
  """Two processes × 1 device (process 0 → a/, process 1 → b/) and 1 process × 2 devices."""
  tmp = tmp_path_factory.mktemp('processes')
  a, b, one = tmp / 'a', tmp / 'b', tmp / 'one'
  out = train_processes(tmp, [[*TINY, f'hydra.run.dir={a}'], [*TINY, f'hydra.run.dir={b}']])
  for code, log in out:
    assert code == 0, log[-3000:]
  train_one_process(one)
  return a, b, one, out


def test_two_processes_on_localhost_match_one_process_and_only_process_0_writes(two_process_run):
  """Process 0 was given a/, process 1 b/: b/ stays empty, so process 1 wrote nothing.

  Against one process on two devices the results are identical to the bit: each device
  runs the same per-device program on the same seed in both layouts, and gathering over
  processes only moves bytes. (Against a single device they agree to float32 round-off
  only, as the sharded tests above show.)
  """
  a, b, one, out = two_process_run
  assert b.is_dir() and _files(b) == set()  # Hydra made the folder; nothing was written in it
  assert _files(a) == _files(one)
  assert {
    'config.json',
    'model.xml',
    'metrics.jsonl',
    'champions.npz',
    '.hydra/config.yaml',
  } <= _files(a)
  rows = _same_run(a, one)
  assert [(r['generation'], r['seed']) for r in rows] == [(0, 0), (0, 1), (1, 0), (1, 1)]
  assert 'on cpu (2 processes, 2 devices)' in out[0][1]
  assert 'process 1 of 2 joined; only process 0 writes the run folder' in out[1][1]
  assert 'mjxevo: done' not in out[1][1]  # one voice: process 1 does not log the run


def test_processes_that_see_different_checkpoints_refuse_together(two_process_run, tmp_path):
  a = two_process_run[0]
  shared, other = tmp_path / 'shared', tmp_path / 'elsewhere'
  shutil.copytree(a, shared)
  out = train_processes(
    tmp_path,
    [
      [*TINY, 'resume=true', f'hydra.run.dir={shared}'],
      [*TINY, 'resume=true', f'hydra.run.dir={other}'],
    ],
  )
  want = (
    'mjxevo: error: the processes see different checkpoints in {} (process 0: '
    'generation 2, process 1: generation 0 (no checkpoint)); the run folder must be one '
    'folder that every host shares'
  )
  for (code, log), run in zip(out, (shared, other)):
    assert code == 2, log[-3000:]
    assert log.strip().splitlines()[-1] == want.format(run)
  assert runio.read_metrics(shared) == runio.read_metrics(a)  # refused: left as it was


def test_one_device_over_two_processes_is_refused_by_both(tmp_path):
  args = [*TINY, 'run.devices=one', f'hydra.run.dir={tmp_path / "run"}']
  for code, log in train_processes(tmp_path, [args, args]):
    assert code == 2, log[-3000:]
    assert log.strip().splitlines()[-1] == (
      'mjxevo: error: run.devices=one: this run has 2 processes, each of which must hold a '
      'part of it; use run.devices=all'
    )


@pytest.mark.slow
def test_two_processes_resume_from_the_shared_checkpoint_like_one(two_process_run, tmp_path):
  a, _, one, _ = two_process_run
  shared, single = tmp_path / 'shared', tmp_path / 'single'
  shutil.copytree(a, shared)
  shutil.copytree(one, single)
  more = ['generations=3', 'resume=true']
  out = train_processes(tmp_path, [[*TINY, *more, f'hydra.run.dir={shared}']] * 2)
  for code, log in out:
    assert code == 0, log[-3000:]
  assert 'resuming at generation 2' in out[0][1]
  train_one_process(single, *more)
  assert len(_same_run(shared, single)) == 6


def test_a_distributed_run_needs_one_named_run_folder():
  r = subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', 'train', *TINY],
    env=_env(1, MJXEVO_COORDINATOR='127.0.0.1:1', MJXEVO_NUM_PROCESSES='2', MJXEVO_PROCESS_ID='0'),
    capture_output=True,
    text=True,
    timeout=120,
  )
  assert r.returncode == 2 and r.stderr.count('\n') == 1, r.stderr
  assert 'needs one run folder that all of them name: add hydra.run.dir=PATH' in r.stderr


RUN = RunConfig()
SLURM_STEP = {
  'SLURM_JOB_ID': '77',
  'SLURM_STEP_NODELIST': 'node[001-002]',
  'SLURM_NTASKS': '4',
  'SLURM_PROCID': '3',
  'SLURM_LOCALID': '1',
}


def test_plan_takes_the_config_then_the_environment():
  env = {
    'MJXEVO_COORDINATOR': 'node001:1234',
    'MJXEVO_NUM_PROCESSES': '2',
    'MJXEVO_PROCESS_ID': '1',
  }
  assert distributed.plan(RUN, {}) is None
  assert distributed.plan(RUN, env) == ('node001:1234', 2, 1)
  mine = dataclasses.replace(RUN, coordinator='[::1]:99', num_processes=3, process_id=0)
  assert distributed.plan(mine, env) == ('[::1]:99', 3, 0)
  assert distributed.plan(dataclasses.replace(RUN, distributed='off'), env) is None
  # Under an srun step of several tasks JAX reads coordinator, count and rank from SLURM;
  # one task, or a batch script outside any step (no SLURM_STEP_NODELIST), is a lone run.
  assert distributed.plan(RUN, SLURM_STEP) == (None, None, None)
  assert distributed.plan(RUN, {**SLURM_STEP, 'SLURM_NTASKS': '1'}) is None
  assert (
    distributed.plan(RUN, {k: v for k, v in SLURM_STEP.items() if k != 'SLURM_STEP_NODELIST'})
    is None
  )
  assert distributed.plan(dataclasses.replace(RUN, distributed='on'), {}) == (None, None, None)
  assert distributed.plan(RUN, {'MJXEVO_DISTRIBUTED': '1'}) == (None, None, None)


@pytest.mark.parametrize(
  'run, env, message',
  [
    (
      {},
      {'MJXEVO_COORDINATOR': 'node001'},
      "MJXEVO_COORDINATOR='node001': expected host:port, e.g. node001:12345 (port 1..65535)",
    ),
    (
      {},
      {'MJXEVO_COORDINATOR': 'h:1', 'MJXEVO_NUM_PROCESSES': 'two'},
      "MJXEVO_NUM_PROCESSES='two': expected an integer 1..100000",
    ),
    (
      {},
      {'MJXEVO_COORDINATOR': 'h:1', 'MJXEVO_NUM_PROCESSES': '2', 'MJXEVO_PROCESS_ID': '2'},
      'MJXEVO_PROCESS_ID=2: allowed 0..1 for 2 processes',
    ),
    (
      {},
      {'MJXEVO_COORDINATOR': 'h:1', 'MJXEVO_PROCESS_ID': '0'},
      'run.coordinator=h:1: run.num_processes is not set (nor MJXEVO_NUM_PROCESSES), and no '
      'SLURM step to read it from',
    ),
    (
      {'num_processes': 2},
      {},
      'run.num_processes=2: a run of several processes needs run.coordinator=host:port (or '
      "MJXEVO_COORDINATOR), process 0's address",
    ),
  ],
)
def test_plan_refuses_bad_values_in_one_line(run, env, message):
  with pytest.raises(ConfigError) as e:
    distributed.plan(dataclasses.replace(RUN, **run), env)
  assert str(e.value) == message


def test_process_id_beyond_the_process_count_is_refused():
  with pytest.raises(ConfigError) as e:
    config.from_dict({'run': {'num_processes': 2, 'process_id': 2}})
  assert str(e.value) == (
    'run.process_id=2: allowed: -1 (from the environment) or 0..1 (run.num_processes=2)'
  )
