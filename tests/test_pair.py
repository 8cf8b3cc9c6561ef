"""controller=pair: Figure 6's two evolved controllers as one batch (batch.expand).

Both populations are evaluated in one batch (the modular genomes tiled into the
non-modular genome space, networks.as_nonmodular), each evolves on its own, and each half
is an ordinary run folder. The pair is checked against the two controllers run apart (to
the bit where the batch is cut as theirs is), its halves' crash and resume, and pair
folders written before batches (no batch record) against the same folders written now.
"""

import dataclasses

import numpy as np
import pytest
from conftest import small_config
from same_run import assert_same_run, metrics

from mjxevo import batch, checkpoint, config, evaluate, loop, runio, train
from mjxevo.runio import RunError

SIZES = dict(evolution={'generations': 4, 'population': 4}, sim={'episode_s': 1.0})
RUN = {'generations_per_call': 2, 'checkpoint_every': 2, 'keep_checkpoints': 1}
# Two evaluation chunks: the modular seeds' robots, then the non-modular ones', each batch
# shaped as a run of one controller evaluates its own (train.evaluate_population).
PAIR = small_config(controller={'kind': 'pair'}, run={**RUN, 'eval_chunks': 2}, **SIZES)


def quiet(*_):
  pass


def run(cfg, run_dir, **run_kw):
  return loop.run(cfg.replace(run=dataclasses.replace(cfg.run, **run_kw)), run_dir, log=quiet)


@pytest.fixture(scope='module')
def reference(shared, tmp_path_factory):
  root = tmp_path_factory.mktemp('pair') / 'reference'
  return root, run(PAIR, root)


def test_pair_writes_one_ordinary_run_folder_per_controller(reference):
  root, summary = reference
  assert [s['run_dir'] for s in summary['runs']] == [str(root / k) for k in config.PAIR]
  sizes = {'modular': 16, 'nonmodular': 64}  # the quadruped's module, and four of them
  runs, _ = batch.expand(PAIR, root)
  for (want, _), half, s in zip(runs, config.PAIR, summary['runs']):
    d = root / half
    cfg, member = runio.read_run(d)
    assert cfg == batch.mark([want, want])[0] and cfg.run.eval_chunks == 1  # half the pair's
    assert cfg.controller.kind == half and cfg.controller.paired
    assert member.index == config.PAIR.index(half) and member.root == '..'
    assert [
      (m.dir, m.controller, m.seeds, m.population, m.eval_chunks) for m in member.members
    ] == [(k, k, 2, 4, 1) for k in config.PAIR]
    got = runio.read_metrics(d)
    assert [(r['generation'], r['seed']) for r in got] == [(g, s) for g in range(4) for s in (0, 1)]
    assert all(np.isfinite(r['best']) and r['best'] > 0 and r['diverged'] == 0 for r in got)
    champs = runio.load_champions(d, sizes[half])
    assert champs['genomes'].shape == (2, sizes[half])
    np.testing.assert_array_equal(champs['fitness'], s['champion_fitness'])
    assert checkpoint.generations(d) == [2, 4]  # keep_checkpoints=1: a pair keeps 2 (loop.py)
  # one call steps both halves: the same wall-clock fields in both logs
  a, b = (runio.read_metrics(root / k) for k in config.PAIR)
  assert [r['seconds'] for r in a] == [r['seconds'] for r in b]
  assert runio.batches_at(root) == [[root / k for k in config.PAIR]]  # `mjxevo resume ROOT`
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
  assert_same_run(root / half, tmp_path / half)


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


@pytest.mark.parametrize('crash', ['checkpoint.saved@1', 'checkpoint.saved@3', 'metrics.append@3'])
def test_killed_between_the_halves_then_resumed_equals_uninterrupted(
  reference, tmp_path, monkeypatch, crash
):
  """@1: the modular half checkpointed at generation 2, the other not yet, so both start
  over; @3: modular at 4, non-modular at 2, so modular goes back to 2; metrics.append@3: the
  second call's modular rows half written."""
  root, _ = reference
  killed(monkeypatch, crash, tmp_path / 'run')
  saved = [checkpoint.generations(tmp_path / 'run' / k) for k in config.PAIR]
  assert saved[0] != saved[1] or crash.startswith('metrics')
  summary = run(PAIR, tmp_path / 'run', resume=True)
  assert [s['resumed_from'] for s in summary['runs']] == [min(g[-1] if g else 0 for g in saved)] * 2
  for k in config.PAIR:
    assert_same_run(root / k, tmp_path / 'run' / k)


def test_a_refused_pair_resume_leaves_both_halves_as_they_were(reference, tmp_path, monkeypatch):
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
  with pytest.raises(
    RunError,
    match=r'modular is run 1 of a batch of 2 trained together; '
    r'resume the batch: mjxevo resume .*reference$',
  ):
    run(half, root / 'modular', resume=True)
  alone = half.replace(controller=dataclasses.replace(half.controller, paired=False))
  with pytest.raises(RunError, match=r'modular is run 1 of a batch of 2 trained together'):
    loop.run_batch(
      [(alone.replace(run=dataclasses.replace(alone.run, resume=True)), root / 'modular')],
      log=quiet,
    )


def test_folders_of_the_other_kind_are_refused_untouched(reference, tmp_path):
  root, _ = reference
  before = sorted(p for p in root.rglob('*'))
  single = small_config(controller={'kind': 'modular'}, run=RUN, **SIZES)
  with pytest.raises(RunError, match=r'already holds a run \(modular/config.json\)'):
    run(single, root)
  assert sorted(p for p in root.rglob('*')) == before
  (tmp_path / 'one').mkdir()
  (tmp_path / 'one' / 'config.json').write_text('{}')
  with pytest.raises(
    RunError,
    match='holds a run of its own \\(config.json\\); a batch of runs needs a folder of its own',
  ):
    run(PAIR, tmp_path / 'one')


@pytest.mark.parametrize(
  'section, kw, match',
  [
    (
      'sim',
      {'backend': 'mujoco'},
      "controller=pair evaluates both populations in one MJX batch: needs 'mjx'",
    ),
    ('run', {'devices': 'all'}, "controller=pair runs on one device: needs 'one'"),
  ],
)
def test_pair_settings_it_cannot_run_are_refused_in_one_line(section, kw, match):
  raw = {'controller': {'kind': 'pair'}, section: kw}
  with pytest.raises(config.ConfigError, match=match) as e:
    config.from_dict(raw)
  assert '\n' not in str(e.value)


def test_paired_is_not_set_by_hand_and_a_pair_is_not_evaluated(tmp_path):
  with pytest.raises(config.ConfigError, match='controller.paired'):
    config.from_dict({'controller': {'kind': 'hand', 'paired': True}})
  by_hand = small_config(controller={'kind': 'modular', 'paired': True})
  with pytest.raises(config.ConfigError, match='marks the runs of a batch'):
    run(by_hand, tmp_path / 'run')
  assert not (tmp_path / 'run').exists()
  with pytest.raises(config.ConfigError, match='evaluate or benchmark one of them'):
    evaluate.evaluate_config(small_config(controller={'kind': 'pair'}))


def test_analysis_takes_the_pair_folder_for_its_halves(reference):
  root, _ = reference
  assert runio.run_folders([root, root / 'modular']) == [
    root / 'modular',
    root / 'nonmodular',
    root / 'modular',
  ]
  with pytest.raises(
    RunError, match='holds a batch of 2 runs trained together: name one, .*modular or .*nonmodular$'
  ):
    runio.read_config(root)


def test_controller_pair_composes_from_configs():
  from mjxevo import cli

  cfg = cli.compose(['controller=pair', 'experiment=hexapod'])
  assert cfg.controller.kind == 'pair' and not cfg.controller.paired
  runs, root = batch.expand(cfg, 'r')
  assert [h.controller.kind for h, _ in runs] == list(config.PAIR) and root.name == 'r'
  assert [d.as_posix() for _, d in runs] == ['r/modular', 'r/nonmodular']
  assert all(h.replace(controller=cfg.controller) == cfg for h, _ in runs)
  with pytest.raises(config.ConfigError, match='run.eval_chunks=3: controller=pair cuts each'):
    cli.compose_config(['controller=pair', 'run.eval_chunks=3', 'population=6'])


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
def test_a_halfs_recording_lane_is_where_the_pair_always_scored_it(monkeypatch, chunks):
  """record.training_lane of a half of controller=pair with run.eval_chunks=K: the lane at
  which the pair's evaluation before batches put that robot (both halves' seeds stacked,
  modular first, cut into K chunks under the non-modular half's config), so that pair
  folders of then record the episodes they scored; against evaluate_population with its
  episodes replaced by one reporting each robot's batch size and lane (no simulation)."""
  import jax

  from mjxevo.analysis import record
  from mjxevo.sim import mjx_rollout

  pair = small_config(
    controller={'kind': 'pair'}, run={'eval_chunks': chunks}, evolution={'population': 4}
  )
  runs, root = batch.expand(pair, 'pair')
  cfgs = batch.mark([c for c, _ in runs])
  members = batch.memberships(cfgs, [d for _, d in runs], root)
  then = pair.replace(controller=dataclasses.replace(pair.controller, kind='nonmodular'))

  def report(sim, x):
    n = x.shape[0]
    return mjx_rollout.Outcome(x[:, 0], jax.numpy.full(n, n), jax.numpy.arange(n))

  monkeypatch.setattr(mjx_rollout, 'evaluate', report)
  robots = np.zeros((4, 4, 1), np.float32)  # 2 halves × 2 seeds, as the pair stacked them
  out = jax.tree.map(
    np.asarray, train.evaluate_population(train.Experiment(then, None, None, None), robots)
  )
  for h, (half, member) in enumerate(zip(cfgs, members)):
    for row in (0, 1):
      for robot in (0, 3):
        cfg, b, lane = record.training_lane(half, member, row, robot)
        assert cfg.controller.kind == 'nonmodular' and b == out.diverged[0, 0] == 16 // (
          chunks or 1
        )
        assert lane == out.final_xy[2 * h + row, robot]


def test_a_single_controller_resume_in_a_pair_folder_is_refused_untouched(reference):
  root, _ = reference
  before = {p: p.read_bytes() for p in root.rglob('*') if p.is_file()}
  single = small_config(controller={'kind': 'modular'}, run=RUN, **SIZES)
  with pytest.raises(
    RunError,
    match='cannot resume .* as a modular run: it holds a '
    r'batch of runs \(modular/config.json\); resume them '
    'together: mjxevo resume .*reference$',
  ):
    run(single, root, resume=True)
  with pytest.raises(
    RunError,
    match=r'reference/modular already holds a run \(config.json\); '
    r'continue it with resume=true \(mjxevo resume .*reference\)',
  ):
    run(PAIR, root)
  assert {p: p.read_bytes() for p in root.rglob('*') if p.is_file()} == before


def test_cli_resume_of_a_pair_and_of_a_half(reference, tmp_path, capsys):
  """Without Hydra's record the pair is read back from its halves (runio.batches_at); a
  half alone is refused with the command that resumes it."""
  import shutil

  from mjxevo import cli

  root, _ = reference
  copy = tmp_path / 'copy'
  shutil.copytree(root, copy)
  cli.main(['resume', str(copy)])  # finished: resumes at 4 of 4, runs nothing, rewrites nothing
  for k in config.PAIR:
    assert_same_run(root / k, copy / k)
  with pytest.raises(SystemExit) as e:
    cli.main(['resume', str(copy / 'nonmodular'), 'generations=6'])
  assert e.value.code == 2
  err = capsys.readouterr().err.strip()
  assert (
    err.endswith(
      f'nonmodular is run 2 of a batch of 2 trained together; resume the '
      f'batch: mjxevo resume {copy.absolute()}'
    )
    and '\n' not in err
  )


def test_pair_logs_both_halves_and_writes_tensorboard_beside_each(reference, tmp_path):
  pytest.importorskip('tensorboardX')
  root, _ = reference
  lines = []
  cfg = PAIR.replace(run=dataclasses.replace(PAIR.run, tensorboard=True))
  summary = loop.run(cfg, tmp_path / 'run', log=lines.append)
  assert (
    'flat / a batch of 2 runs (modular: genome 16 floats, nonmodular: genome 64 '
    'floats), 16 robots in all, 100 steps'
  ) in lines[0]
  assert any(
    line.startswith('mjxevo: generation 4/4: champion modular ') and ', nonmodular ' in line
    for line in lines
  )
  assert [line.split(':')[1] for line in lines if 'done:' in line] == [' done'] * 2
  for k in config.PAIR:
    assert any((tmp_path / 'run' / k / 'tensorboard').iterdir())
    assert metrics(tmp_path / 'run' / k) == metrics(root / k)  # TensorBoard changes no number
  assert (
    summary['runs'][0]['champion_fitness']
    == runio.load_champions(root / 'modular')['fitness'].tolist()
  )


def test_report_names_keep_the_pair_folder(tmp_path):
  from mjxevo.analysis import plots

  a, b = tmp_path / 'runs' / '0-flat-pair', tmp_path / 'runs' / '1-bumps-pair'
  names = plots.run_names([a / 'modular', a / 'nonmodular', b / 'modular'])
  assert names == ['0-flat-pair/modular', '0-flat-pair/nonmodular', '1-bumps-pair/modular']
  assert plots.run_names([tmp_path / 'x' / 'r1', tmp_path / 'y' / 'r2']) == ['r1', 'r2']


# ---------------------------------------------------------------------------- before batches


def as_before_batches(run_dir, eval_chunks):
  """Rewrites a half's config.json and checkpoints as mjxevo wrote them before batches: no
  batch record, and run.eval_chunks counting both halves' chunks (the pair's own)."""
  import hashlib
  import json

  def then(doc):
    doc = {k: v for k, v in doc.items() if k != 'batch'}
    doc['config']['run']['eval_chunks'] = eval_chunks
    return doc

  path = run_dir / 'config.json'
  path.write_text(json.dumps(then(json.loads(path.read_text())), indent=2))
  for ck in (run_dir / 'checkpoints').glob('gen_*'):
    meta = json.loads((ck / 'meta.json').read_text())
    meta['run'] = then(meta['run'])
    data = json.dumps(meta, indent=1).encode()
    (ck / 'meta.json').write_bytes(data)
    (ck / 'COMMITTED').write_bytes(hashlib.sha256(data).hexdigest().encode())


def test_a_pair_folder_from_before_batches_reads_and_resumes_as_its_batch(reference, tmp_path):
  """What eval, the recordings and the reports read of an old half (runio.read_run: its
  config, its place in the pair's batch) is what they read of the same half written now,
  and the old pair resumes (here extended to generation 6) exactly as the new one does."""
  import shutil

  root, _ = reference
  old, new = tmp_path / 'old', tmp_path / 'new'
  shutil.copytree(root, old)
  shutil.copytree(root, new)
  for k in config.PAIR:
    as_before_batches(old / k, PAIR.run.eval_chunks)
    assert 'batch' not in runio.read_json(old / k / 'config.json')
    assert runio.read_run(old / k) == runio.read_run(root / k)
  assert runio.batches_at(old) == [[old / k for k in config.PAIR]]
  longer = PAIR.replace(evolution=dataclasses.replace(PAIR.evolution, generations=6))
  for d in (old, new):
    run(longer, d, resume=True)
  for k in config.PAIR:
    assert_same_run(new / k, old / k)
    assert runio.read_run(old / k) == runio.read_run(new / k)  # now with its batch record


def test_a_pair_folder_a_batch_cannot_lay_out_is_refused_in_one_line(reference, tmp_path, capsys):
  """Before batches, controller=pair with run.eval_chunks=3 cut its batch across both halves
  (no batch does): such a half is refused by eval, resume and report alike."""
  import shutil

  from mjxevo import cli

  root, _ = reference
  old = tmp_path / 'old'
  shutil.copytree(root, old)
  for k in config.PAIR:
    as_before_batches(old / k, 3)
  with pytest.raises(
    RunError,
    match=r'config.json: a controller=pair half this mjxevo cannot '
    r'read \(its pair was evaluated in run.eval_chunks=3 chunks '
    r'across both halves',
  ):
    runio.read_config(old / 'modular')
  for argv in (
    ['eval', str(old / 'modular')],
    ['resume', str(old)],
    ['report', str(old), '--out', str(tmp_path / 'report')],
  ):
    with pytest.raises(SystemExit) as e:
      cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and '\n' not in err and 'cannot read' in err, (argv, err)
