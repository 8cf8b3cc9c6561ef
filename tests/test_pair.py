"""controller=pair: Figure 6's two evolved controllers in one compiled generation.

Both populations are evaluated in one batch (the modular genomes tiled into the
non-modular genome space, networks.as_nonmodular), each evolves on its own, and each half
is an ordinary run folder. The pair is checked against the two controllers run apart (to
the bit where the batch is cut as theirs is), and its halves' crash and resume.
"""
import dataclasses

import numpy as np
import pytest

from mjxevo import checkpoint, config, evaluate, loop, runio, train
from mjxevo.runio import RunError
from conftest import memoise_compiles, small_config

SIZES = dict(evolution={'generations': 4, 'population': 4}, sim={'episode_s': 1.0})
RUN = {'generations_per_call': 2, 'checkpoint_every': 2, 'keep_checkpoints': 1}
# Two evaluation chunks: the modular seeds' robots, then the non-modular ones', each batch
# shaped as a run of one controller evaluates its own (train.evaluate_population).
PAIR = small_config(controller={'kind': 'pair'}, run={**RUN, 'eval_chunks': 2}, **SIZES)
CLOCK = ('seconds', 'steps_per_s')


def quiet(*_):
  pass


@pytest.fixture(scope='module')
def shared():
  """One compile per program for the module (conftest.memoise_compiles)."""
  with pytest.MonkeyPatch.context() as mp:
    yield memoise_compiles(mp)


def run(cfg, run_dir, **run_kw):
  return loop.run(cfg.replace(run=dataclasses.replace(cfg.run, **run_kw)), run_dir, log=quiet)


def rows(run_dir):
  return [{k: v for k, v in r.items() if k not in CLOCK} for r in runio.read_metrics(run_dir)]


def assert_same_half(a, b):
  assert rows(a) == rows(b)
  ca, cb = runio.load_champions(a), runio.load_champions(b)
  for k in ('seeds', 'genomes', 'fitness', 'generation', 'lanes'):
    np.testing.assert_array_equal(ca[k], cb[k])
  ka, kb = checkpoint.latest(a), checkpoint.latest(b)
  assert ka.generation == kb.generation
  sa, sb = np.load(ka.path / 'state.npz'), np.load(kb.path / 'state.npz')
  assert sorted(sa.files) == sorted(sb.files)
  for k in sa.files:
    np.testing.assert_array_equal(sa[k], sb[k])


@pytest.fixture(scope='module')
def reference(shared, tmp_path_factory):
  root = tmp_path_factory.mktemp('pair') / 'reference'
  return root, run(PAIR, root)


def test_pair_writes_one_ordinary_run_folder_per_controller(reference):
  root, summary = reference
  assert [s['run_dir'] for s in summary['runs']] == [str(root / k) for k in config.PAIR]
  sizes = {'modular': 16, 'nonmodular': 64}  # the quadruped's module, and four of them
  for half, s in zip(config.PAIR, summary['runs']):
    d = root / half
    cfg = runio.read_config(d)
    assert cfg == config.pair_halves(PAIR)[config.PAIR.index(half)]
    assert cfg.controller.kind == half and cfg.controller.paired
    got = runio.read_metrics(d)
    assert [(r['generation'], r['seed']) for r in got] == [(g, s) for g in range(4)
                                                          for s in (0, 1)]
    assert all(np.isfinite(r['best']) and r['best'] > 0 and r['diverged'] == 0 for r in got)
    champs = runio.load_champions(d, sizes[half])
    assert champs['genomes'].shape == (2, sizes[half])
    np.testing.assert_array_equal(champs['fitness'], s['champion_fitness'])
    assert checkpoint.generations(d) == [2, 4]  # keep_checkpoints=1: a pair keeps 2 (loop.py)
  # one call steps both halves: the same wall-clock fields in both logs
  a, b = (runio.read_metrics(root / k) for k in config.PAIR)
  assert [r['seconds'] for r in a] == [r['seconds'] for r in b]
  assert runio.read_pair_config(root) == PAIR  # what `mjxevo resume ROOT` reads back
  assert runio.holds_run(root) == 'modular/config.json'


# The non-modular half is its own controller in its own batch; the modular half, tiled into
# the non-modular genome space, is the case that could differ (the other: -m slow).
@pytest.mark.parametrize('half', ['modular', pytest.param('nonmodular', marks=pytest.mark.slow)])
def test_each_half_equals_its_controller_run_alone_to_the_bit(reference, tmp_path, half):
  """The same populations, networks and per-chunk program as the controller's own run: the
  pair changes how many robots one call steps, not a number of either evolution."""
  root, _ = reference
  alone = small_config(controller={'kind': half}, run=RUN, **SIZES)
  run(alone, tmp_path / half)
  assert rows(root / half) == rows(tmp_path / half)
  assert_same_half(root / half, tmp_path / half)


class Crash(BaseException):
  """A kill, in-process: not an Exception, so no `except Exception` handles it."""


def killed(monkeypatch, crash: str, run_dir):
  """Runs PAIR into run_dir until runio.crash_point ``name@k`` is reached the k-th time."""
  name, _, count = crash.partition('@')
  hits = [0]

  def crash_point(point):
    if point == name:
      hits[0] += 1
      if hits[0] == int(count):
        raise Crash(crash)

  monkeypatch.setattr(runio, 'crash_point', crash_point)
  monkeypatch.setattr(checkpoint, 'crash_point', crash_point)
  with pytest.raises(Crash):
    run(PAIR, run_dir)
  monkeypatch.undo()


@pytest.mark.parametrize('crash', ['checkpoint.saved@1', 'checkpoint.saved@3',
                                   'metrics.append@3'])
def test_killed_between_the_halves_then_resumed_equals_uninterrupted(reference, tmp_path,
                                                                     monkeypatch, crash):
  """@1: the modular half checkpointed at generation 2, the other not yet, so both start
  over; @3: modular at 4, non-modular at 2, so modular goes back to 2; metrics.append@3: the
  second call's modular rows half written."""
  root, _ = reference
  killed(monkeypatch, crash, tmp_path / 'run')
  saved = [checkpoint.generations(tmp_path / 'run' / k) for k in config.PAIR]
  assert saved[0] != saved[1] or crash.startswith('metrics')
  summary = run(PAIR, tmp_path / 'run', resume=True)
  assert [s['resumed_from'] for s in summary['runs']] == [min(g[-1] if g else 0
                                                              for g in saved)] * 2
  for k in config.PAIR:
    assert_same_half(root / k, tmp_path / 'run' / k)


def test_a_refused_pair_resume_leaves_both_halves_as_they_were(reference, tmp_path,
                                                               monkeypatch):
  """modular saved at 4, non-modular at 2, then non-modular's log edited: the resume is
  refused before modular's newer checkpoint is discarded or its log cut."""
  run_dir = tmp_path / 'run'
  killed(monkeypatch, 'checkpoint.saved@3', run_dir)
  log = run_dir / 'nonmodular' / runio.METRICS
  log.write_bytes(b'{"edited": 1}' + log.read_bytes()[13:])
  before = {p: p.read_bytes() for p in run_dir.rglob('*') if p.is_file()}
  with pytest.raises(RunError, match='differ from what the checkpoint of generation 2'):
    run(PAIR, run_dir, resume=True)
  assert {p: p.read_bytes() for p in run_dir.rglob('*') if p.is_file()} == before
  assert checkpoint.generations(run_dir / 'modular') == [2, 4]


def test_a_half_resumes_only_with_its_pair(reference, tmp_path):
  root, _ = reference
  half = runio.read_config(root / 'modular')
  with pytest.raises(RunError, match=r'modular half of a controller=pair run; resume the two '
                                     r'halves together: mjxevo resume .*reference$'):
    run(half, root / 'modular', resume=True)


def test_folders_of_the_other_kind_are_refused_untouched(reference, tmp_path):
  root, _ = reference
  before = sorted(p for p in root.rglob('*'))
  single = small_config(controller={'kind': 'modular'}, run=RUN, **SIZES)
  with pytest.raises(RunError, match=r'already holds a run \(modular/config.json\)'):
    run(single, root)
  assert sorted(p for p in root.rglob('*')) == before
  (tmp_path / 'one').mkdir()
  (tmp_path / 'one' / 'config.json').write_text('{}')
  with pytest.raises(RunError, match='holds a single-controller run \\(config.json\\); a '
                                     'controller=pair run needs a folder of its own'):
    run(PAIR, tmp_path / 'one')


@pytest.mark.parametrize('section, kw, match', [
    ('sim', {'backend': 'mujoco'}, "controller=pair evaluates both populations in one MJX "
                                   "batch: needs 'mjx'"),
    ('run', {'devices': 'all'}, "controller=pair runs on one device: needs 'one'"),
])
def test_pair_settings_it_cannot_run_are_refused_in_one_line(section, kw, match):
  raw = {'controller': {'kind': 'pair'}, section: kw}
  with pytest.raises(config.ConfigError, match=match) as e:
    config.from_dict(raw)
  assert '\n' not in str(e.value)


def test_paired_is_not_set_by_hand_and_a_pair_is_not_evaluated(tmp_path):
  with pytest.raises(config.ConfigError, match='controller.paired'):
    config.from_dict({'controller': {'kind': 'hand', 'paired': True}})
  by_hand = small_config(controller={'kind': 'modular', 'paired': True})
  with pytest.raises(config.ConfigError, match='marks the halves of a controller=pair run'):
    run(by_hand, tmp_path / 'run')
  assert not (tmp_path / 'run').exists()
  with pytest.raises(config.ConfigError, match='evaluate or benchmark one of them'):
    evaluate.evaluate_config(small_config(controller={'kind': 'pair'}))


def test_analysis_takes_the_pair_folder_for_its_halves(reference):
  root, _ = reference
  assert runio.run_folders([root, root / 'modular']) == [root / 'modular', root / 'nonmodular',
                                                        root / 'modular']
  with pytest.raises(RunError, match='holds a controller=pair run: name a half, .*modular or '):
    runio.read_config(root)


def test_controller_pair_composes_from_configs():
  from mjxevo import cli
  cfg = cli.compose(['controller=pair', 'experiment=hexapod'])
  assert cfg.controller.kind == 'pair' and not cfg.controller.paired
  halves = config.pair_halves(cfg)
  assert [h.controller.kind for h in halves] == list(config.PAIR)
  assert all(h.replace(controller=cfg.controller) == cfg for h in halves)


def test_eval_of_a_half_reproduces_its_saved_fitness(reference):
  """evaluate_run re-evaluates a half in the pair's batch (the other block filled with
  copies) and reads each champion at the lane it was scored at (the half's checkpoint's
  champion_lane): the saved fitness exactly."""
  root, _ = reference
  res = evaluate.evaluate_run(root / 'modular')
  assert res['controller'] == 'modular' and res['lanes'] == 4
  with np.load(checkpoint.latest(root / 'modular').path / 'state.npz') as z:
    assert res['champion_lane'] == z['champion_lane'].tolist()
  assert res['fitness'] == res['saved_fitness']


@pytest.mark.parametrize('chunks', [0, 2, 4])
def test_a_halfs_recording_lane_is_where_the_pair_scored_it(monkeypatch, chunks):
  """record.training_lane of a half: the pair's batch (modular seeds first) under the
  non-modular half's config, at the lane where make_pair_step's evaluation put that robot;
  against evaluate_population with its episodes replaced by one reporting each robot's
  batch size and lane (no simulation)."""
  import jax
  from mjxevo.analysis import record
  from mjxevo.sim import mjx_rollout
  pair = small_config(controller={'kind': 'pair'}, run={'eval_chunks': chunks},
                      evolution={'population': 4})
  halves = config.pair_halves(pair)
  host = halves[config.PAIR.index('nonmodular')]

  def report(sim, x):
    n = x.shape[0]
    return mjx_rollout.Outcome(x[:, 0], jax.numpy.full(n, n), jax.numpy.arange(n))

  monkeypatch.setattr(mjx_rollout, 'evaluate', report)
  robots = np.zeros((4, 4, 1), np.float32)  # 2 halves × 2 seeds, as make_pair_step stacks them
  out = jax.tree.map(np.asarray, train.evaluate_population(
      train.Experiment(host, None, None, None), robots))
  for h, half in enumerate(halves):
    for row in (0, 1):
      for robot in (0, 3):
        cfg, b, lane = record.training_lane(half, row, 2, robot)
        assert cfg == host and b == out.diverged[0, 0] == 16 // (chunks or 1)
        assert lane == out.final_xy[2 * h + row, robot]


def test_a_single_controller_resume_in_a_pair_folder_is_refused_untouched(reference):
  root, _ = reference
  before = {p: p.read_bytes() for p in root.rglob('*') if p.is_file()}
  single = small_config(controller={'kind': 'modular'}, run=RUN, **SIZES)
  with pytest.raises(RunError, match='cannot resume .* as a modular run: it holds a '
                                     'controller=pair run'):
    run(single, root, resume=True)
  with pytest.raises(RunError, match=r'reference already holds a run \(modular/config.json\); '
                                     r'continue it with resume=true \(mjxevo resume .*reference\)'):
    run(PAIR, root)
  assert {p: p.read_bytes() for p in root.rglob('*') if p.is_file()} == before


def test_cli_resume_of_a_pair_and_of_a_half(reference, tmp_path, capsys):
  """Without Hydra's record the pair is read back from its halves (runio.read_pair_config);
  a half alone is refused with the command that resumes it."""
  import shutil
  from mjxevo import cli
  root, _ = reference
  copy = tmp_path / 'copy'
  shutil.copytree(root, copy)
  cli.main(['resume', str(copy)])  # finished: resumes at 4 of 4, runs nothing, rewrites nothing
  for k in config.PAIR:
    assert_same_half(root / k, copy / k)
  with pytest.raises(SystemExit) as e:
    cli.main(['resume', str(copy / 'nonmodular'), 'generations=6'])
  assert e.value.code == 2
  err = capsys.readouterr().err.strip()
  assert err.endswith(f'half of a controller=pair run; resume the two halves together: '
                      f'mjxevo resume {copy.resolve()}') and '\n' not in err


def test_pair_logs_both_halves_and_writes_tensorboard_beside_each(reference, tmp_path):
  pytest.importorskip('tensorboardX')
  root, _ = reference
  lines = []
  cfg = PAIR.replace(run=dataclasses.replace(PAIR.run, tensorboard=True))
  summary = loop.run(cfg, tmp_path / 'run', log=lines.append)
  assert 'modular: genome 16 floats + nonmodular: genome 64 floats, 2 seeds × 4 robots each' \
      in lines[0]
  assert any(line.startswith('mjxevo: generation 4/4: champion modular ') and ', nonmodular '
             in line for line in lines)
  assert [line.split(':')[1] for line in lines if 'done:' in line] == [' done'] * 2
  for k in config.PAIR:
    assert any((tmp_path / 'run' / k / 'tensorboard').iterdir())
    assert rows(tmp_path / 'run' / k) == rows(root / k)  # TensorBoard changes no number
  assert summary['runs'][0]['champion_fitness'] == runio.load_champions(
      root / 'modular')['fitness'].tolist()


def test_report_names_keep_the_pair_folder(tmp_path):
  from mjxevo.analysis import plots
  a, b = tmp_path / 'runs' / '0-flat-pair', tmp_path / 'runs' / '1-bumps-pair'
  names = plots.run_names([a / 'modular', a / 'nonmodular', b / 'modular'])
  assert names == ['0-flat-pair/modular', '0-flat-pair/nonmodular', '1-bumps-pair/modular']
  assert plots.run_names([tmp_path / 'x' / 'r1', tmp_path / 'y' / 'r2']) == ['r1', 'r2']
