"""Recording champions (analysis.record, on MJX or CPU MuJoCo), `mjxevo eval --record`, `gait`.

Each MJX compile costs 10-20 s on a 2-core CPU, so the module's run folder is written
without training (a real config, model and champions.npz of two random genomes, as
loop.run leaves them) and recorded once; the recorder compiled by the fixture is reused
(record._recorder caches it per config and batch size). Its run is cut into two
chunks, one seed's 16 robots each, so that training's evaluation maps over chunks and
the champions are recorded in batches of 16 at their lanes (LANES). Where XLA's CPU code
rounds lanes 8-15 of a batch of 16 otherwise than lanes 0-7 (it depends on the CPU and the
build: benchmarks/NOTES.md §3), seed 0's champion, scored at lane 11, walks another episode
at robot 0's lane: where eval and the recordings once re-simulated every champion. That
the recording of a *trained* champion reproduces its saved fitness is checked end to end in
test_report (slow).
"""

import dataclasses
import json
import shutil

import jax
import numpy as np
import pytest

from mjxevo import cli, config, runio, train
from mjxevo.analysis import gait, gait_patterns, record

EVERY = 2
GENERATION = 2
CFG = config.from_dict(
  {
    'evolution': {'population': 16, 'generations': 2},
    'sim': {'episode_s': 3.0},
    'run': {'seeds': [0, 1], 'progress': False, 'eval_chunks': 2},
  }
)
LANES = (11, 3)  # where each seed's champion scored its saved fitness (champions.npz)


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory):
  d = tmp_path_factory.mktemp('runs') / 'flat-modular'
  d.mkdir()
  exp = train.make_experiment(CFG)
  runio.write_config(d, CFG, exp.spec.xml)
  genomes = np.asarray(exp.controller.init(jax.random.PRNGKey(3), 2))
  runio.save_champions(d, CFG.run.seeds, genomes, np.zeros(2), GENERATION, LANES)
  return d


@pytest.fixture(scope='module')
def recs(run_dir):
  return record.record_run(run_dir, EVERY, progress=False)


@pytest.fixture
def copy(run_dir, recs, tmp_path):
  """A copy of the recorded run that a test may change."""
  return shutil.copytree(run_dir, tmp_path / run_dir.name)


@pytest.fixture
def no_simulation(monkeypatch):
  def refuse(*a, **k):
    raise AssertionError('should not simulate: the recordings are fresh')

  monkeypatch.setattr(record, 'simulate', refuse)


def test_recording_samples_the_episode_at_the_chosen_rate(recs, run_dir):
  n = CFG.sim.steps // EVERY
  assert sorted(recs) == [0, 1]
  for seed, rec in recs.items():
    assert rec.seed == seed and rec.every == EVERY and rec.dt == pytest.approx(0.02)
    np.testing.assert_allclose(rec.time, 0.02 * np.arange(1, n + 1), rtol=1e-6)
    assert rec.qpos.shape == (n, 11) and rec.angles.shape == (n, 4, 1)
    assert rec.ctrl.shape == (n, 4)
    np.testing.assert_array_equal(rec.angles[:, :, 0], rec.qpos[:, 7:11])
    np.testing.assert_allclose(np.linalg.norm(rec.qpos[:, 3:7], axis=1), 1.0, atol=1e-4)
    assert np.all(np.isfinite(rec.qpos)) and not rec.diverged
    assert rec.leg_names == ('LF', 'RF', 'LR', 'RR') and rec.joint_names == ('hip',)
    assert (rec.controller, rec.experiment, rec.generation) == ('modular', 'flat', GENERATION)
    assert rec.results_hash == CFG.results_hash()
    np.testing.assert_array_equal(rec.genome, runio.load_champions(run_dir)['genomes'][seed])
    assert rec.champion_lane == LANES[seed]


def test_recorded_fitness_is_the_distance_of_the_recorded_path(recs, run_dir):
  """§4.1: Chebyshev distance from the start to the last recorded pose."""
  import mujoco

  xy0 = mujoco.MjModel.from_xml_string((run_dir / 'model.xml').read_text()).qpos0[:2]
  for rec in recs.values():
    np.testing.assert_allclose(rec.final_xy, rec.qpos[-1, :2], atol=1e-6)
    assert rec.fitness == pytest.approx(np.max(np.abs(rec.qpos[-1, :2] - xy0)), abs=1e-5)
  assert recs[0].fitness != recs[1].fitness  # two genomes, two episodes


def test_recording_and_eval_are_the_episode_that_training_scored(recs, run_dir, monkeypatch):
  """Each champion, recorded at its lane of a chunk of its copies, has to the bit the outcome
  that training's evaluation (train.evaluate_population, the batch filled as `mjxevo eval`
  fills it) gives it at its lane: the same episode, not merely a close one; `mjxevo eval`
  reads its own. Whether another lane of the same copies rounds otherwise, so that a wrong
  lane would show here, is XLA's and the CPU's, not ours (NOTES.md §3: on one machine lanes
  8-15 round otherwise on mujoco 4.0.1 and 4.1 alike, on another not); that the recorder
  steps the lane it is given is test_rollout.test_record_agrees_with_episode's, with
  distinct genomes, where the lane matters by construction."""
  from mjxevo import evaluate

  # The recorder's experiment (its model built once), with the run's chunks.
  exp = dataclasses.replace(record._experiment(record._sim_config(CFG)), cfg=CFG)
  genomes = runio.load_champions(run_dir)['genomes']
  pop = np.repeat(genomes[:, None], CFG.evolution.population, axis=1)
  out = jax.tree.map(np.asarray, jax.jit(lambda p: train.evaluate_population(exp, p))(pop))
  rows = [0, 1]
  assert [recs[s].fitness for s in rows] == out.fitness[rows, LANES].tolist()
  for s in rows:
    np.testing.assert_array_equal(recs[s].final_xy, out.final_xy[s, LANES[s]])

  def scored(cfg, membership, e, champions):  # in_training_batch, as compiled above
    assert membership is None and np.array_equal(champions, genomes)  # a run alone
    return {
      'backend': 'mjx',
      'seconds': 0.0,
      'fitness': out.fitness.reshape(-1).tolist(),
      'diverged': out.diverged.reshape(-1).tolist(),
      'final_xy': out.final_xy.reshape(-1, 2).tolist(),
    }

  monkeypatch.setattr(train, 'make_experiment', lambda cfg: exp)
  monkeypatch.setattr(evaluate, 'in_training_batch', scored)
  res = evaluate.evaluate_run(run_dir)
  assert res['champion_lane'] == list(LANES) and res['lanes'] == CFG.evolution.population
  assert res['fitness'] == [recs[s].fitness for s in rows]
  assert res['final_xy'] == out.final_xy[rows, LANES].tolist()
  assert res['lane_fitness_max'] == out.fitness.max(1).tolist()


@pytest.mark.parametrize('shard', ['seeds', 'population'])
@pytest.mark.parametrize('chunks', [0, 1, 2, 4])
def test_champion_lanes_are_where_training_evaluates_those_robots(monkeypatch, shard, chunks):
  """train.batch_lanes of a run alone against evaluate_population itself, its episodes
  replaced by one that reports each robot's lane and batch size: no simulation."""
  from mjxevo.sim import mjx_rollout

  cfg = config.from_dict(
    {
      'evolution': {'population': 8},
      'run': {'seeds': [0, 1, 2], 'shard': shard, 'eval_chunks': chunks},
    }
  )

  def report(sim, x):  # in Outcome's fields: each robot's index (x[:, 0]), batch size, lane
    n = x.shape[0]
    return mjx_rollout.Outcome(x[:, 0], jax.numpy.full(n, n), jax.numpy.arange(n))

  monkeypatch.setattr(mjx_rollout, 'evaluate', report)
  robots = np.arange(3 * 8, dtype=np.float32).reshape(3, 8, 1)
  out = train.evaluate_population(train.Experiment(cfg, None, None, None), robots)
  np.testing.assert_array_equal(out.fitness, robots[..., 0])  # every robot back in place
  for at in ([0, 0, 0], [5, 0, 7], [3, 6, 1]):
    b, where = train.batch_lanes([cfg], 0, at)
    assert b == 24 // (chunks or 1) and np.all(np.asarray(out.diverged) == b)
    assert where == np.asarray(out.final_xy)[[0, 1, 2], at].tolist()
  with pytest.raises(ValueError, match=r'robot 8: a population index must be in 0\.\.7'):
    train.batch_lanes([cfg], 0, [0, 8, 0])


def test_recordings_are_saved_atomically_and_load_back(recs, run_dir):
  folder = run_dir / 'recordings'
  assert sorted(p.name for p in folder.iterdir()) == ['seed0.npz', 'seed1.npz']  # no temp
  back = record.load(folder / 'seed1.npz')
  for name, value in recs[1]._asdict().items():
    if isinstance(value, np.ndarray):
      np.testing.assert_array_equal(getattr(back, name), value, err_msg=name)
    else:
      assert getattr(back, name) == value, name


def test_fresh_recordings_are_reused(copy, no_simulation):
  recs = record.run_recordings(copy, progress=False)
  assert sorted(recs) == [0, 1] and all(r.every == EVERY for r in recs.values())
  assert list(record.run_recordings(copy, [1], progress=False)) == [1]


def test_stale_corrupt_or_missing_recordings_are_redone(copy, recs, run_dir, monkeypatch):
  calls = []

  def fake_record_run(run_dir, every=1, seeds=None, progress=True):
    calls.append((list(seeds), every))
    return {s: recs[s] for s in seeds}

  monkeypatch.setattr(record, 'record_run', fake_record_run)
  record.run_recordings(copy, progress=False)
  assert calls == []
  record.run_recordings(copy, every=1, progress=False)  # another rate was asked for
  assert calls == [([0, 1], 1)]
  calls.clear()
  (copy / 'recordings' / 'seed1.npz').unlink()
  record.run_recordings(copy, progress=False)
  assert calls == [([1], 1)]
  calls.clear()
  (copy / 'recordings' / 'seed0.npz').write_bytes(b'not a recording')
  with pytest.raises(runio.RunError, match='corrupt or not a recording'):
    record.load(copy / 'recordings' / 'seed0.npz')
  record.run_recordings(copy, [0], progress=False)
  assert calls == [([0], 1)]
  calls.clear()
  with np.load(run_dir / 'recordings' / 'seed0.npz') as z:  # recorded at robot 0's lane
    np.savez(copy / 'recordings' / 'seed0.npz', **{**z, 'format': np.int64(2)})
  with pytest.raises(runio.RunError, match='recording format 2, this version reads 3'):
    record.load(copy / 'recordings' / 'seed0.npz')
  record.run_recordings(copy, [0], progress=False)
  assert calls == [([0], 1)]
  calls.clear()
  shutil.copytree(run_dir / 'recordings', copy / 'recordings', dirs_exist_ok=True)
  champs = runio.load_champions(copy)  # the run went on: a newer champion for seed 1
  champs['genomes'][1] += 0.1
  runio.save_champions(
    copy, champs['seeds'], champs['genomes'], champs['fitness'], GENERATION + 1, champs['lanes']
  )
  record.run_recordings(copy, progress=False)
  assert calls == [([1], 1)]
  calls.clear()
  shutil.copytree(run_dir / 'recordings', copy / 'recordings', dirs_exist_ok=True)
  champs = runio.load_champions(run_dir)  # the elite's copy beat seed 0's score at robot 0
  runio.save_champions(
    copy, champs['seeds'], champs['genomes'], champs['fitness'] + 1, GENERATION + 1, [0, LANES[1]]
  )
  record.run_recordings(copy, progress=False)
  assert calls == [([0], 1)]


def test_cli_eval_record_saves_every_champion(copy, capsys, monkeypatch):
  """`eval RUN --record`: evaluation as before (stubbed here: its compile is tested
  elsewhere), then each champion recorded."""
  from mjxevo import evaluate

  stub = {
    'experiment': 'flat',
    'controller': 'modular',
    'seeds': [0, 1],
    'saved_fitness': [0.0, 0.0],
    'fitness': [1.0, 2.0],
    'diverged': [False, False],
  }
  monkeypatch.setattr(evaluate, 'evaluate_run', lambda run_dir: dict(stub))
  shutil.rmtree(copy / 'recordings')
  cli.main(['eval', str(copy), '--record', '--every', str(EVERY)])
  paths = [copy / 'recordings' / f'seed{s}.npz' for s in (0, 1)]
  assert capsys.readouterr().out.splitlines() == [
    'flat / modular seed 0: fitness 1.0000 (saved 0.0000)',
    'flat / modular seed 1: fitness 2.0000 (saved 0.0000)',
    *[f'recorded {p}' for p in paths],
  ]
  assert all(record.load(p).every == EVERY for p in paths)
  cli.main(['eval', str(copy), '--json', '--record', f'--every={EVERY}'])
  result = json.loads(capsys.readouterr().out)
  assert result['recordings'] == [str(p) for p in paths]
  assert result['fitness'] == stub['fitness']


@pytest.mark.slow
def test_recording_reproduces_evaluation(copy, capsys):
  """The recorded episode is the one `eval` (and training) scores: same fitness (§4.1)."""
  cli.main(['eval', str(copy), '--record', '--every', str(EVERY), '--json'])
  result = json.loads(capsys.readouterr().out)
  recs = [record.load(p) for p in result['recordings']]
  assert [r.fitness for r in recs] == result['fitness']


def test_cli_gait_json_and_text(copy, capsys, no_simulation):
  cli.main(['gait', str(copy), '--json'])
  rows = json.loads(capsys.readouterr().out)
  recs = {s: record.load(record.path_for(copy, s)) for s in (0, 1)}
  assert [(r['run'], r['seed'], r['controller']) for r in rows] == [
    ('flat-modular', 0, 'modular'),
    ('flat-modular', 1, 'modular'),
  ]
  for r in rows:
    assert r['fitness'] == pytest.approx(recs[r['seed']].fitness)
    assert r['label'] in (*gait_patterns.QUADRUPED_PATTERNS, gait.IRREGULAR)
    assert (r['report'] is None) == bool(r['note'])
  cli.main(['gait', str(copy), '--seed', '1'])
  out = capsys.readouterr().out.splitlines()
  assert out[0] == f'flat-modular (flat / modular, generation {GENERATION})'
  assert len(out) == 2 and out[1].startswith('  seed 1: fitness ')


@pytest.mark.parametrize(
  'argv, message',
  [
    (['gait', '{missing}'], 'no such run folder'),
    (['gait', '{nochamps}'], 'no champions.npz'),
    (['gait', '{run}', '--seed', '9'], 'seed 9: not a seed of this run; seeds: 0, 1'),
    (['gait', '{run}', '--every', '0'], "argument --every: '0': expected a positive integer"),
    (['gait', '{run}', '--every', '1000'], "more than the episode's 300 control steps"),
    (['eval', '{run}', '--every', '2'], '--every sets the sampling rate of --record'),
    (['eval', '{run}', '--record', '--every', '301'], "more than the episode's 300 control"),
    (['eval', '{run}', '--record', '--every'], '--every: expected a number of control steps'),
    (['eval', '{run}', '--record', '--every', 'x'], "--every: 'x': expected a positive integer"),
    (['eval', 'controller=hand', '--record'], '--record saves the champions of a run folder'),
    (['eval', '{missing}', '--record'], 'no such run folder'),
  ],
)
def test_cli_mistakes_are_one_line(run_dir, recs, tmp_path, capsys, argv, message):
  nochamps = tmp_path / 'nochamps'
  nochamps.mkdir()
  runio.write_config(nochamps, CFG, (run_dir / 'model.xml').read_text())
  argv = [a.format(run=run_dir, missing=tmp_path / 'missing', nochamps=nochamps) for a in argv]
  with pytest.raises(SystemExit) as e:
    cli.main(argv)
  assert e.value.code == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and err[0].startswith('mjxevo: error: ') and message in err[0], err


def test_hand_designed_trot_is_labelled_trot_and_walks_forward():
  """§3.2, Fig. 4: the hand-designed controller (default period) on flat ground trots, and
  walks forward (+x), mostly straight."""
  cfg = record.hand_config(config.from_dict({'sim': {'episode_s': 10.0}}))
  rec = record.record_config(cfg)
  report = gait.analyze(rec.angles, rec.dt, rec.leg_names)
  assert report.label == 'trot', report.summary()
  assert report.period == pytest.approx(cfg.controller.hand_period, rel=0.02)
  assert report.locked == () and report.changes == ()
  assert all(w.label == 'trot' for w in report.windows)
  rel = (np.array(report.phases) - np.array([0.0, 0.5, 0.5, 0.0]) + 0.5) % 1.0 - 0.5
  assert np.max(np.abs(rel)) < 0.05  # diagonal pairs together, half a period apart
  x, y = rec.final_xy
  assert rec.fitness > 1.0 and not rec.diverged and x > 1.5 and abs(y) < x / 2, (x, y)


def test_run_trained_on_cpu_mujoco_is_recorded_on_cpu_mujoco(tmp_path):
  """sim.backend=mujoco: the champion is re-simulated on the C engine that scored it (MJX's
  float32 episodes part from it: benchmarks/NOTES.md §1), so its recording reproduces the
  saved fitness to the bit and its path is the one that fitness measures."""
  from mjxevo.sim import mujoco_cpu

  cfg = CFG.replace(sim=dataclasses.replace(CFG.sim, backend='mujoco'))
  d = tmp_path / 'flat-modular-cpu'
  d.mkdir()
  exp = train.make_experiment(cfg)
  genomes = np.asarray(exp.controller.init(jax.random.PRNGKey(3), 2))
  scored = mujoco_cpu.evaluate(exp.sim, genomes)
  runio.write_config(d, cfg, exp.spec.xml)
  runio.save_champions(d, cfg.run.seeds, genomes, scored.fitness, GENERATION, [0, 0])
  recs = record.record_run(d, EVERY, progress=False)
  n = cfg.sim.steps // EVERY
  for seed, rec in recs.items():
    assert rec.qpos.shape == (n, 11) and rec.ctrl.shape == (n, 4) and not rec.diverged
    np.testing.assert_allclose(rec.time, 0.02 * np.arange(1, n + 1), rtol=1e-6)
    np.testing.assert_array_equal(rec.angles[:, :, 0], rec.qpos[:, 7:11])
    assert rec.fitness == scored.fitness[seed]
    np.testing.assert_array_equal(rec.final_xy, rec.qpos[-1, :2])
  assert recs[0].fitness != recs[1].fitness
