"""mjxevo study (study.py): settings, the folder, and the toy study killed, resumed, reported."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjxevo import checkpoint, study, study_pieces
from mjxevo.config import ConfigError
from mjxevo.runio import RunError, read_metrics


def test_defaults_are_the_paper_s_workload():
  s = study.from_dict({})
  assert s.experiments == ('flat', 'bumps', 'hexapod', 'universal')
  assert (len(s.seeds), s.generations, s.population, s.episode_s) == (10, 500, 200, 60.0)
  assert s.schedule() == [25, 50, 100, 250, 500]
  assert s.robust_generations(120) == [25, 50, 75, 100]
  assert s.robust_generations(500) == list(range(25, 501, 25))
  # start 0's trajectories are kept at the milestones and the last generation only
  assert [g for g in s.robust_generations(500) if s.recorded(g)] == [25, 50, 100, 250, 500]
  assert study.from_dict({'generations': 130}).recorded(130)
  assert 'only' not in study.from_dict({'only': ['flat']}).doc()  # a piece's, not the study's
  job = study.job_overrides(s, 'bumps', 'nonmodular')
  assert 'controller=nonmodular' in job and 'experiment=bumps' in job and 'population=200' in job


def test_the_committed_study_folder_continues_with_the_paper_s_settings(tmp_path):
  """benchmarks/reproduction/study (the GPU pieces' data) is a study of today's settings:
  the same command continues it, each job from the generation its last piece logged."""
  import shutil

  src = Path(__file__).parents[1] / 'benchmarks' / 'reproduction' / 'study'
  shutil.copytree(src, tmp_path / 'study')
  s = study.from_dict({})
  assert study.open_study(s, tmp_path / 'study') == json.loads((src / 'study.json').read_text())
  pieces = [json.loads(line) for line in (src / 'pieces.jsonl').read_text().splitlines()]
  logged = [max((j['to'] for p in pieces for j in p['jobs'] if j['experiment'] == e), default=0)
            for e in s.experiments]  # fmt: skip
  assert [study.reached_generation(tmp_path / 'study', e) for e in s.experiments] == logged
  assert all(study.hand_path(tmp_path / 'study', e).is_file() for e in s.experiments)


@pytest.mark.parametrize(
  'raw, key',
  [
    ({'seeds': []}, 'study.seeds'),
    ({'generations': 0}, 'study.generations'),
    ({'robust_eps': -1}, 'study.robust_eps'),
    ({'experiments': ['flat', 'flat']}, 'study.experiments'),
    ({'budget_s': 50, 'reserve_s': 60}, 'study.reserve_s'),
    ({'genrations': 5}, 'study.genrations'),
    ({'milestones': [20, 50]}, 'study.milestones'),  # 20: never re-evaluated (every 25)
    ({'only': ['flat', 'stairs']}, 'study.only'),
  ],
)
def test_bad_settings_are_one_line_errors(raw, key):
  with pytest.raises(ConfigError) as e:
    study.from_dict(raw)
  assert str(e.value).startswith(key) and '\n' not in str(e.value)


def test_a_study_folder_refuses_other_results_settings(tmp_path):
  s = study.from_dict({'seeds': [0, 1], 'generations': 4})
  study.open_study(s, tmp_path / 'st')
  study.open_study(
    study.from_dict({'seeds': [0, 1], 'generations': 8, 'budget_s': 100}), tmp_path / 'st'
  )  # may grow
  with pytest.raises(RunError, match='study.population was 200, now 100'):
    study.open_study(study.from_dict({'seeds': [0, 1], 'population': 100}), tmp_path / 'st')
  (tmp_path / 'other').mkdir()
  (tmp_path / 'other' / 'x').write_text('')
  with pytest.raises(RunError, match='not empty and holds no study.json'):
    study.open_study(s, tmp_path / 'other')


def test_cli_takes_any_study_key_and_refuses_unknown_ones(tmp_path):
  def study_cli(*args):
    return subprocess.run(
      [sys.executable, '-m', 'mjxevo.cli', 'study', *args],
      cwd=tmp_path,
      capture_output=True,
      text=True,
      timeout=300,
      env={**os.environ, 'JAX_PLATFORMS': 'cpu'},
    )

  # figure6.yaml names no budget: the key is added; 0 is refused before anything runs
  bad = study_cli('study.budget_s=0', f'study.dir={tmp_path / "st"}')
  assert bad.returncode == 2 and bad.stderr.strip() == (
    'mjxevo: error: study.budget_s=0: a number > 0'
  )
  typo = study_cli('study.budgett_s=10')
  assert typo.returncode == 2 and 'study.budgett_s: no such key' in typo.stderr
  assert not (tmp_path / 'st').exists()


def _save_checkpoints(root, generations):
  """Checkpoints of a small state in the flat job's run folders: {controller: generations}."""
  for c, gens in generations.items():
    run_dir = study.job_dir(root, 'flat') / c
    run_dir.mkdir(parents=True)
    for g in gens:
      state = {'x': np.full(3, g, np.float32)}
      checkpoint.save(run_dir, state, generation=g, config_doc={}, metrics={}, keep=99)


def _held(root):
  return {c: checkpoint.generations(study.job_dir(root, 'flat') / c) for c in study.CONTROLLERS}


def test_pruning_keeps_where_a_resume_begins_and_survives_a_kill(tmp_path):
  """prune_checkpoints, at the end of a job's piece: each run keeps the newest generation
  both runs have saved (and any newer); killed in the middle, it leaves that one whole."""
  ahead = tmp_path / 'ahead'  # killed between the two runs' checkpoints of 23
  _save_checkpoints(ahead, {'modular': [10, 20, 23], 'nonmodular': [10, 20]})
  assert study.prune_checkpoints(ahead, 'flat') == 20
  assert _held(ahead) == {'modular': [20, 23], 'nonmodular': [20]}
  lost = tmp_path / 'lost'  # a run without the other's newest (resume.plan refuses it)
  _save_checkpoints(lost, {'modular': [23], 'nonmodular': [10, 20]})
  study.prune_checkpoints(lost, 'flat')
  assert _held(lost) == {'modular': [23], 'nonmodular': [10, 20]}  # nothing removed

  root = tmp_path / 'killed'
  _save_checkpoints(root, {c: [10, 20, 30] for c in study.CONTROLLERS})
  killed = subprocess.run(  # SIGKILLed with modular's 20 moved aside, not yet deleted
    [
      sys.executable,
      '-c',
      f'from mjxevo import study; study.prune_checkpoints({str(root)!r}, "flat")',
    ],
    env={
      **os.environ,
      'JAX_PLATFORMS': 'cpu',
      'PYTHONPATH': str(Path(__file__).parents[1]),
      'MJXEVO_CRASH_AT': 'checkpoint.prune@2',
    },
    capture_output=True,
    timeout=300,
  )
  assert killed.returncode == -9, killed.stderr[-2000:]
  assert _held(root) == {'modular': [30], 'nonmodular': [10, 20, 30]}
  assert study.reached_generation(root, 'flat') == 30  # verified: resumable where it was
  assert study.prune_checkpoints(root, 'flat') == 30
  assert _held(root) == {c: [30] for c in study.CONTROLLERS}
  checkpoint.clean(study.job_dir(root, 'flat') / 'modular')  # what the next run does first
  assert sorted(
    p.name for p in (study.job_dir(root, 'flat') / 'modular' / 'checkpoints').iterdir()
  ) == ['gen_00000030']


def _study(args, env, cwd):
  return subprocess.run(
    [sys.executable, '-m', 'mjxevo.cli', 'study', *args],
    env=env,
    cwd=cwd,
    capture_output=True,
    text=True,
    timeout=900,
  )


# (experiments, the checkpoint.saved hit to kill at: each run's checkpoint is one hit, so
# the kill lands between flat's two runs' checkpoints of generation 2)
TOYS = {'flat': (('flat',), 3), 'flat+bumps': (('flat', 'bumps'), 5)}


@pytest.mark.parametrize('toy', ['flat', pytest.param('flat+bumps', marks=pytest.mark.slow)])
def test_toy_study_killed_resumed_and_reported(tmp_path, toy):
  """The whole study at toy size (configs/study/toy.yaml: 2 seeds, 2 generations of 8 robots,
  0.2 s episodes; the default run's pieces take its flat experiment alone (study.only, ~6
  compiles fewer), and `-m slow` both of flat and bumps): killed by SIGKILL between the two
  halves' checkpoints of flat's second generation, continued by the same command with
  generations grown to 3 and milestones [1, 3] (so generation 2 is re-evaluated without its
  trajectories), then reported."""
  experiments, kill_at = TOYS[toy]
  root = tmp_path / 'toy'
  env = {
    **os.environ,
    'JAX_PLATFORMS': 'cpu',
    'PYTHONPATH': str(Path(__file__).parents[1]),
    # one cache for both processes: the resumed one compiles nothing again
    'JAX_COMPILATION_CACHE_DIR': str(tmp_path / 'cache'),
    'JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS': '0',
  }
  # the kill, not the budget, stops the first piece
  args = [
    'study=toy',
    f'study.dir={root}',
    'study.budget_s=3000',
    f'study.only=[{",".join(experiments)}]',
  ]
  killed = _study(args, {**env, 'MJXEVO_CRASH_AT': f'checkpoint.saved@{kill_at}'}, tmp_path)
  assert killed.returncode == -9, killed.stdout[-2000:] + killed.stderr[-2000:]
  assert study.reached_generation(root, 'flat') == 1
  assert (root / 'robust' / experiments[-1] / 'g0001.npz').is_file()
  done = _study([*args, 'study.generations=3', 'study.milestones=[1,3]'], env, tmp_path)
  assert done.returncode == 0, done.stderr[-2000:]
  status = ', '.join(f'{e} {3 if e in experiments else 0}/3' for e in ('flat', 'bumps'))
  head = 'done' if len(experiments) == 2 else 'stopped'
  assert f'mjxevo study: {head}: {status}' in done.stdout
  # a piece's study.only leaves the study's experiments as they were
  assert json.loads((root / 'study.json').read_text())['experiments'] == ['flat', 'bumps']
  assert not study.job_dir(root, 'bumps').exists() or len(experiments) == 2

  pieces = [json.loads(x) for x in (root / 'pieces.jsonl').read_text().splitlines()]
  assert [p['stopped'] for p in pieces] == ['running', 'done']
  assert pieces[1]['device'] == 'cpu' and pieces[1]['mujoco_mjx']
  # e.g. 'AuthenticAMD avx2'
  assert pieces[1]['cpu'] == study_pieces.host_cpu() and pieces[1]['cpu']
  from mjxevo import resume, runio

  for e in experiments:
    assert study.reached_generation(root, e) == 3
    dirs = [study.job_dir(root, e) / c for c in study.CONTROLLERS]
    for d in dirs:
      rows = read_metrics(d)
      assert sorted((r['generation'], r['seed']) for r in rows) == [
        (g, s) for g in (0, 1, 2) for s in (0, 1)
      ]  # nothing lost, nothing doubled
      assert checkpoint.generations(d) == [3]  # pruned when the job's piece ended
    # ... and the next piece resumes there, as loop.run_batch plans it
    runs = [runio.read_run(d) for d in dirs]
    again = [
      (c.replace(run=dataclasses.replace(c.run, resume=True)), d) for (c, _), d in zip(runs, dirs)
    ]
    begins = resume.plan(again, [m for _, m in runs], print)
    assert [(b.generation, b.checkpoint.generation) for b in begins] == [(3, 3), (3, 3)]
    for g in (1, 2, 3):
      with np.load(study.robust_path(root, e, g)) as z:
        assert z['fitness'].shape == (4, 4) and list(z['controllers']) == [
          'modular',
          'modular',
          'nonmodular',
          'nonmodular',
        ]
        assert int(z['generation']) == g and z['final_xy'].shape == (4, 4, 2)
        # trajectories at the milestones (1 of the first piece's, 3 of the second's) and the
        # last generation; not at 2
        if g == 2:
          assert not {'time', 'angles', 'xy'} & set(z.files)
        else:
          assert z['angles'].shape[:2] == (4, 10) and z['xy'].shape == (4, 10, 2)
        # start 0 is the unperturbed episode; the perturbed ones stay within round-off of
        # it over 20 steps, far from the spread of 60 s
        np.testing.assert_allclose(
          z['fitness'], z['fitness'][:, :1].repeat(4, 1), rtol=1e-3, atol=1e-5
        )
      with np.load(study.history_path(root, e, 'modular', g)) as h:
        assert int(h['generation']) == g
    with np.load(study.hand_path(root, e)) as z:
      assert z['fitness'].shape == (4,) and not z['diverged'].any()

  report = subprocess.run(
    [
      sys.executable,
      '-m',
      'mjxevo.cli',
      'study-report',
      str(root),
      '--out',
      str(tmp_path / 'report'),
    ],
    env=env,
    cwd=tmp_path,
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert report.returncode == 0, report.stderr[-2000:]
  assert (tmp_path / 'report' / 'REPORT.md').is_file()
  assert (tmp_path / 'report' / 'index.html').is_file()
