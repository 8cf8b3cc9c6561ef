"""Sweeps on Hydra's cluster launchers (issue 6): configs/hydra/launcher/ and `--multirun`.

A launcher decides where a sweep's jobs run, never what they compute: each job of a
submitit or Ray sweep must leave the same run folder as the same job run by Hydra's basic
launcher in this process. The sweep is tiny (CPU MuJoCo, 8 robots, 1 s, 2 generations) so
that a launcher's own start-up is most of the cost. submitit's local executor comes with
the test extra and runs by default; Ray (the `cluster` extra, a local Ray instance) is
slow and skipped where the plugin is not installed.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjxevo import cli, runio

SWEEP = [
  'preset=quick',
  'population=8',
  'sim.episode_s=1',
  'generations=2',
  'sim.backend=mujoco',
  'run.progress=false',
  'controller=modular,nonmodular',
]
JOBS = ['0-flat-modular', '1-flat-nonmodular']  # hydra.sweep.subdir of configs/config.yaml


def sweep(sweep_dir: Path, *launcher: str, **env_extra) -> subprocess.CompletedProcess:
  env = {k: v for k, v in os.environ.items() if not k.startswith(('MJXEVO_', 'SLURM_'))}
  r = subprocess.run(
    [
      sys.executable,
      '-m',
      'mjxevo.cli',
      'train',
      '--multirun',
      *launcher,
      *SWEEP,
      f'hydra.sweep.dir={sweep_dir}',
    ],
    env={**env, 'JAX_PLATFORMS': 'cpu', **env_extra},
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-3000:])
  return r


@pytest.fixture(scope='module')
def basic_sweep(tmp_path_factory) -> Path:
  """The same sweep under Hydra's basic launcher: the jobs one after another, here."""
  out = tmp_path_factory.mktemp('basic') / 'sweep'
  sweep(out)
  return out


def assert_same_jobs(got: Path, want: Path):
  drop = ('seconds', 'steps_per_s')
  for job in JOBS:
    a, b = got / job, want / job
    assert runio.read_config(a) == runio.read_config(b), job
    rows = [
      [{k: v for k, v in r.items() if k not in drop} for r in runio.read_metrics(x)] for x in (a, b)
    ]
    assert len(rows[0]) == 2 and rows[0] == rows[1], job  # 2 generations × 1 seed
    ca, cb = runio.load_champions(a), runio.load_champions(b)
    for k in ca:
      np.testing.assert_array_equal(ca[k], cb[k], err_msg=f'{job} {k}')
  assert runio.read_config(got / JOBS[1]).controller.kind == 'nonmodular'


def test_prevalidate_leaves_launcher_overrides_to_hydra():
  cfgs = cli.prevalidate(
    ['--multirun', 'hydra/launcher=ray', 'hydra.launcher.ray.remote.num_gpus=1', *SWEEP]
  )
  assert [c.controller.kind for c in cfgs] == ['modular', 'nonmodular']
  assert {(c.evolution.population, c.sim.steps, c.sim.backend) for c in cfgs} == {
    (8, 100, 'mujoco')
  }


@pytest.mark.filterwarnings(r"ignore:\s*'hydra/launcher/submitit_slurm' is validated")
def test_launcher_configs_carry_mjxevo_defaults_and_pass_the_plugin_schema():
  from hydra import compose, initialize_config_dir

  with initialize_config_dir(config_dir=cli.configs_dir(), version_base=None):
    slurm = compose(
      'config',
      overrides=['hydra/launcher=submitit_slurm', 'hydra.launcher.partition=gpu'],
      return_hydra_config=True,
    ).hydra.launcher
  assert slurm._target_.endswith('submitit_launcher.SlurmLauncher')
  assert (slurm.gpus_per_node, slurm.tasks_per_node, slurm.timeout_min, slurm.partition) == (
    1,
    1,
    720,
    'gpu',
  )


def test_submitit_local_sweep_gives_each_job_its_folder_and_the_basic_results(
  basic_sweep, tmp_path
):
  r = sweep(tmp_path / 'sweep', 'hydra/launcher=submitit_local')
  assert "Submitit 'local' sweep output dir" in r.stdout + r.stderr
  assert 'deprecated' not in r.stderr  # the schema-matching note is filtered (cli.py)
  assert_same_jobs(tmp_path / 'sweep', basic_sweep)


@pytest.mark.slow
@pytest.mark.skipif(
  importlib.util.find_spec('hydra_plugins.hydra_ray_launcher') is None,
  reason="Ray launcher not installed: pip install -e '.[cluster]'",
)
def test_ray_sweep_on_a_local_ray_instance(basic_sweep, tmp_path):
  # A single-node instance on the loopback address (Ray otherwise serves on this machine's
  # interface address, as a cluster head would), and without its dashboard server.
  r = sweep(
    tmp_path / 'sweep',
    'hydra/launcher=ray',
    '+hydra.launcher.ray.init.include_dashboard=false',
    RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER='0',
  )
  assert 'Ray Launcher is launching 2 jobs' in r.stdout + r.stderr
  assert 'Started a local Ray instance' in r.stdout + r.stderr
  assert 'deprecated' not in r.stderr
  assert_same_jobs(tmp_path / 'sweep', basic_sweep)


def test_resume_of_a_sweep_folder_replays_the_sweep(basic_sweep, tmp_path):
  """`mjxevo resume SWEEP_DIR` (Hydra's multirun.yaml) runs the sweep again with resume=true
  and the overrides given: here every job extended from 2 generations to 3."""
  import shutil

  copy = tmp_path / 'sweep'
  shutil.copytree(basic_sweep, copy)
  env = {k: v for k, v in os.environ.items() if not k.startswith(('MJXEVO_', 'SLURM_'))}
  r = subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', 'resume', str(copy), 'generations=3'],
    env={**env, 'JAX_PLATFORMS': 'cpu'},
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert r.returncode == 0, r.stderr[-3000:]
  assert r.stdout.count('resuming at generation 2') == 2
  for job in JOBS:
    got, want = runio.read_metrics(copy / job), runio.read_metrics(basic_sweep / job)
    assert [x['generation'] for x in got] == [0, 1, 2] and got[:2] == want
