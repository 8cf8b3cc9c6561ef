"""Batches (batch.py): the runs of a sweep in one compiled generation, each in its own folder.

`mjxevo train --multirun ... hydra/launcher=batched` trains the jobs that can share a batch
as one (hydra_plugins/mjxevo_launcher/): checked here on a 2-controller × 2-sigma sweep
(population 8, 0.3 s episodes) against each job run apart, to the bit where every job's
robots form chunks of their own (run.eval_chunks=1); killed between two jobs' checkpoints
and resumed by `mjxevo resume SWEEP_DIR`; and jobs that cannot share a batch run alone with
a note. Grouping and the batch's lane layout are checked without simulation.
"""

import dataclasses
import os
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import small_config
from same_run import assert_same_run, metrics

from mjxevo import batch, checkpoint, cli, config, evaluate, loop, runio, train
from mjxevo.config import ConfigError
from mjxevo.runio import RunError

TINY = [
  'population=8',
  'sim.episode_s=0.3',
  'generations=2',
  'seeds=[0,1]',
  'run.progress=false',
  'run.checkpoint_every=1',
  'run.keep_checkpoints=1',
]
SWEEP = ['controller=modular,nonmodular', 'evolution.sigma=0.1,0.4']
JOBS = {
  '0-flat-modular': ['controller=modular', 'evolution.sigma=0.1'],
  '1-flat-modular': ['controller=modular', 'evolution.sigma=0.4'],
  '2-flat-nonmodular': ['controller=nonmodular', 'evolution.sigma=0.1'],
  '3-flat-nonmodular': ['controller=nonmodular', 'evolution.sigma=0.4'],
}


def quiet(*_):
  pass


def train_sweep(sweep_dir, *extra):
  """The batched sweep, in this process (its compiles shared with the other tests)."""
  cli.main(
    [
      'train',
      '--multirun',
      'hydra/launcher=batched',
      *TINY,
      *SWEEP,
      'run.eval_chunks=1',
      f'hydra.sweep.dir={sweep_dir}',
      *extra,
    ]
  )


def folders(m: batch.Membership, run_dir: Path) -> list[Path]:
  """Every run folder of the batch ``m`` records, in order, seen from the run's folder."""
  return [Path(os.path.normpath(m.root_of(run_dir) / x.dir)) for x in m.members]


@pytest.fixture(scope='module')
def batched(shared, tmp_path_factory):
  sweep_dir = tmp_path_factory.mktemp('batched') / 'sweep'
  train_sweep(sweep_dir)
  return sweep_dir


def test_a_batched_sweep_writes_one_ordinary_run_folder_per_job(batched):
  for i, (job, overrides) in enumerate(JOBS.items()):
    d = batched / job
    cfg, member = runio.read_run(d)
    alone = cli.compose_config(TINY + overrides + ['run.eval_chunks=1'])
    assert cfg == batch.mark([alone, alone])[0]  # the job's own config, marked as batched
    assert member.index == i and member.root == '..'
    assert [m.dir for m in member.members] == list(JOBS)
    assert folders(member, d) == [batched / j for j in JOBS]
    assert (d / '.hydra' / 'overrides.yaml').is_file()  # Hydra's record, as for any job
    assert [(r['generation'], r['seed']) for r in metrics(d)] == [
      (g, s) for g in (0, 1) for s in (0, 1)
    ]
    assert checkpoint.generations(d) == [1, 2]  # a batch keeps 2 whatever keep_checkpoints
  # one call stepped them all: the same wall-clock fields in every log
  seconds = [[r['seconds'] for r in runio.read_metrics(batched / j)] for j in JOBS]
  assert all(s == seconds[0] for s in seconds)
  assert runio.run_folders([batched]) == [batched / j for j in JOBS]
  assert runio.batches_at(batched) == [[batched / j for j in JOBS]]
  with pytest.raises(
    RunError,
    match=r'holds a batch of 4 runs trained together: name one, '
    r'e\.g\. .*0-flat-modular$',
  ):
    runio.read_config(batched)


# A modular job (tiled into the non-modular genome space) and a non-modular one; the other
# two differ from them only in σ, a constant of their own strategy (-m slow).
@pytest.mark.parametrize(
  'job', [pytest.param(j, marks=pytest.mark.slow) if j[0] in '03' else j for j in JOBS]
)
def test_each_job_equals_its_separate_run_to_the_bit(batched, tmp_path, job):
  """run.eval_chunks=1: each job's robots are one chunk of the batch, shaped as its own run
  evaluates them (one chunk of its 16 robots), so every number of every job is its own."""
  alone = cli.compose_config(TINY + JOBS[job])
  loop.run(alone, tmp_path / 'alone', log=quiet)
  assert_same_run(batched / job, tmp_path / 'alone')


def test_eval_of_a_batched_job_reproduces_its_saved_fitness(batched):
  """A modular job, re-evaluated in its batch (in the non-modular genome space, the other
  jobs' blocks filled with copies), at each champion's lane: the saved fitness exactly."""
  res = evaluate.evaluate_run(batched / '1-flat-modular')
  assert res['controller'] == 'modular' and res['lanes'] == 8
  assert res['fitness'] == res['saved_fitness']


class Crash(BaseException):
  """A kill, in-process: not an Exception, so no `except Exception` handles it."""


def test_a_killed_batch_resumes_to_the_uninterrupted_sweep(batched, tmp_path, monkeypatch, capsys):
  """Killed at the 6th checkpoint (generation 2 of jobs 0 and 1 saved, of 2 and 3 not),
  `mjxevo resume SWEEP_DIR` replays the sweep (multirun.yaml) with resume=true: jobs 0 and 1
  go back to generation 1, and every job ends as in the sweep never stopped."""
  hits = [0]

  def crash_point(name):
    if name == 'checkpoint.saved':
      hits[0] += 1
      if hits[0] == 6:
        raise Crash(name)

  monkeypatch.setattr(runio, 'crash_point', crash_point)
  monkeypatch.setattr(checkpoint, 'crash_point', crash_point)
  sweep_dir = tmp_path / 'sweep'
  with pytest.raises(Crash):
    train_sweep(sweep_dir)
  monkeypatch.undo()
  assert [checkpoint.generations(sweep_dir / j)[-1] for j in JOBS] == [2, 2, 1, 1]
  with pytest.raises(SystemExit) as e:  # a job alone: refused in one line, untouched
    cli.main(['resume', str(sweep_dir / '3-flat-nonmodular')])
  assert e.value.code == 2
  err = capsys.readouterr().err.strip()
  assert (
    err.endswith(
      f'3-flat-nonmodular is run 4 of a batch of 4 trained together; resume '
      f'the batch: mjxevo resume {sweep_dir}'
    )
    and '\n' not in err
  )
  cli.main(['resume', str(sweep_dir)])
  assert 'all resume at 1' in capsys.readouterr().out
  for job in JOBS:
    assert_same_run(batched / job, sweep_dir / job)


def test_jobs_that_cannot_share_a_batch_run_alone_with_a_note(tmp_path, capsys):
  """CPU MuJoCo steps each robot on the host, so its jobs are ordinary runs, one by one."""
  cli.main(
    [
      'train',
      '--multirun',
      'hydra/launcher=batched',
      *TINY,
      'sim.backend=mujoco',
      'controller=modular,nonmodular',
      f'hydra.sweep.dir={tmp_path / "sweep"}',
    ]
  )
  out = capsys.readouterr().out
  for i in (0, 1):
    assert f'mjxevo: job {i} runs alone (sim.backend=mujoco: a batch is one MJX batch)\n' in out
  for job in ('0-flat-modular', '1-flat-nonmodular'):
    cfg, member = runio.read_run(tmp_path / 'sweep' / job)
    assert member is None and not cfg.controller.paired
    assert len(metrics(tmp_path / 'sweep' / job)) == 4


# ---------------------------------------------------------------------------- no simulation


def test_jobs_are_grouped_by_everything_that_shapes_the_model_and_the_episode():
  compose = cli.compose_config
  cfgs = [
    compose(['controller=modular', 'evolution.sigma=0.1']),
    compose(['controller=nonmodular', 'evolution.mutation_prob=0.2', 'seeds=[3,4]']),
    compose(['experiment=bumps']),
    compose(['controller=modular', 'population=50', 'evolution.tournament=3']),
    compose(['sim.backend=mujoco']),
    compose(['experiment=bumps', 'controller=nonmodular']),
    compose(['generations=7']),
  ]
  groups, notes = batch.group(cfgs)
  assert groups == [[0, 1, 3], [2, 5], [4], [6]]
  assert notes == [
    "job 2 cannot share a batch with job 0 (experiment: 'bumps', not 'flat'): batch 2",
    'job 4 runs alone (sim.backend=mujoco: a batch is one MJX batch)',
    'job 6 cannot share a batch with job 0 (evolution.generations: 7, not 500): batch 4',
  ]
  # run.eval_chunks may differ where the chunks hold as many robots
  a = compose(['run.eval_chunks=2', 'seeds=[0,1]'])
  b = compose(['run.eval_chunks=1', 'controller=nonmodular'])
  c = compose(['run.eval_chunks=1', 'seeds=[0,1]'])
  assert batch.group([a, b, c])[0] == [[0, 1], [2]]
  assert 'chunk robots: 400, not 200' in batch.group([a, b, c])[1][0]


def test_a_batch_that_cannot_be_one_is_refused_in_one_line(tmp_path):
  a, b = small_config(), small_config(sim={'dt': 0.02})
  with pytest.raises(ConfigError) as e:
    loop.run_batch([(a, tmp_path / 'a'), (b, tmp_path / 'b')], tmp_path, log=quiet)
  assert str(e.value) == (
    'runs 0 and 1 cannot share a batch (sim.dt: 0.02, not 0.01); they '
    'differ in more than the controller, evolution settings and seeds'
  )
  with pytest.raises(ConfigError, match='need folders of their own inside its root'):
    loop.run_batch([(a, tmp_path / 'a'), (a, tmp_path / 'a')], tmp_path, log=quiet)
  assert not any(tmp_path.iterdir())
  paired = small_config(controller={'paired': True})
  with pytest.raises(ConfigError, match='controller.paired=true marks the runs of a batch'):
    loop.run(paired, tmp_path / 'r', log=quiet)


@pytest.mark.parametrize('chunks', [0, 1])
def test_batch_lanes_are_where_the_batch_evaluates_each_robot(monkeypatch, chunks):
  """train.batch_lanes (what eval and the recordings re-simulate) against evaluate_runs
  itself, for three runs of other seeds and populations, its episodes replaced by one
  reporting each robot's batch size, lane and identity (no simulation). chunks=1: each run
  its own chunks, all of 8 robots; 0: one batch of all 32."""
  from mjxevo.sim import mjx_rollout

  cfgs = [
    small_config(run={'seeds': [0, 1], 'eval_chunks': 2 * chunks}, evolution={'population': 8}),
    small_config(
      run={'seeds': [5], 'eval_chunks': chunks},
      evolution={'population': 8},
      controller={'kind': 'nonmodular'},
    ),
    small_config(
      run={'seeds': [1, 2, 3, 4], 'eval_chunks': chunks, 'shard': 'population'},
      evolution={'population': 2},
    ),
  ]

  def report(sim, x):
    n = x.shape[0]
    return mjx_rollout.Outcome(x[:, 0], jax.numpy.full(n, n), jax.numpy.arange(n))

  monkeypatch.setattr(mjx_rollout, 'evaluate', report)
  ids = [
    np.arange(k, k + len(c.run.seeds) * c.evolution.population, dtype=np.float32).reshape(
      len(c.run.seeds), -1, 1
    )
    for k, c in zip((0, 100, 200), cfgs)
  ]
  host = train.Experiment(cfgs[1], None, None, None)
  outs = [jax.tree.map(np.asarray, o) for o in train.evaluate_runs(host, cfgs, ids)]
  for i, (c, out) in enumerate(zip(cfgs, outs)):
    np.testing.assert_array_equal(out.fitness, ids[i][..., 0])  # every robot back in place
    for robot in range(c.evolution.population):
      b, lanes = train.batch_lanes(cfgs, i, [robot] * len(c.run.seeds))
      assert b == (8 if chunks else 32)
      assert (out.diverged == b).all() and lanes == out.final_xy[:, robot].tolist()


def test_a_batch_record_round_trips_and_lays_out_its_runs():
  cfgs = batch.mark(
    [
      small_config(),
      small_config(
        controller={'kind': 'nonmodular'}, evolution={'population': 4}, run={'seeds': [7]}
      ),
    ]
  )
  root = Path('/x/sweep')
  ms = batch.memberships(cfgs, [root / '0-a', root / 'b' / '1-b'], root)
  assert [m.root for m in ms] == ['..', '../..'] and [m.index for m in ms] == [0, 1]
  for m in ms:
    assert batch.Membership.from_doc(m.to_doc()) == m
  assert folders(ms[1], root / 'b' / '1-b') == [root / '0-a', root / 'b' / '1-b']
  lay = batch.layouts(cfgs[0], ms[0])
  assert [(c.controller.kind, len(c.run.seeds), c.evolution.population) for c in lay] == [
    ('modular', 2, 8),
    ('nonmodular', 1, 4),
  ]
  assert batch.host(lay).controller.kind == 'nonmodular'
  assert batch.host(cfgs[:1]) is cfgs[0] and batch.layouts(cfgs[0], None) == [cfgs[0]]
  with pytest.raises(ValueError):
    batch.Membership.from_doc({**ms[0].to_doc(), 'index': 2})
  doc = runio.config_doc(cfgs[1], ms[1])
  assert runio.run_from_doc(doc, root) == (cfgs[1], ms[1])
  doc['batch']['members'][1]['population'] = 5  # the record no longer describes the config
  with pytest.raises(RunError, match='corrupt \\(its batch record does not describe its config'):
    runio.run_from_doc(doc, root)
  assert config.from_dict(cfgs[0].to_dict()) == cfgs[0]
  assert dataclasses.replace(cfgs[0].controller, paired=False) == small_config().controller
