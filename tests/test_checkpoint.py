"""Tests of mjxevo.checkpoint and mjxevo.runio: atomic checkpoints, metrics.jsonl positions,
and every damaged or unwritable file refused in one line with earlier results intact.

No simulation here: states are small random EvoStates; runs are in test_resume.py.
"""

import collections
import errno
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxevo import checkpoint, cli, config, runio
from mjxevo.runio import RunError, WriteError
from mjxevo.train import EvoState

SEEDS, POP, GENOME = 2, 5, 7
CFG = config.from_dict({'population': POP, 'seeds': [0, 1]})
DOC = runio.config_doc(CFG)


def make_state(seed: int = 0, genome: int = GENOME, typed_keys: bool = False) -> EvoState:
  rng = np.random.default_rng(seed)
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(SEEDS)])
  if typed_keys:
    keys = jax.random.wrap_key_data(keys)
  return EvoState(
    key=keys,
    population=jnp.asarray(rng.standard_normal((SEEDS, POP, genome)), jnp.float32),
    generation=jnp.full((SEEDS,), seed, jnp.int32),
    champion=jnp.asarray(rng.standard_normal((SEEDS, genome)), jnp.float32),
    champion_fitness=jnp.asarray(rng.random(SEEDS), jnp.float32),
    champion_lane=jnp.asarray(rng.integers(0, POP, SEEDS), jnp.int32),
  )


def save(run_dir, gen, state=None, keep=3, metrics=None):
  return checkpoint.save(
    run_dir,
    make_state(gen) if state is None else state,
    generation=gen,
    config_doc=DOC,
    keep=keep,
    metrics=metrics or {'lines': gen, 'bytes': 10 * gen, 'sha256': 'x'},
  )


def assert_same(a: EvoState, b: EvoState):
  for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
      x, y = jax.random.key_data(x), jax.random.key_data(y)
    assert x.dtype == y.dtype and x.shape == y.shape
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def one_line(e) -> str:
  msg = str(e.value if hasattr(e, 'value') else e)
  assert '\n' not in msg, msg
  return msg


# ---------------------------------------------------------------------------- checkpoints


@pytest.mark.parametrize('typed_keys', [False, True])
def test_round_trip_is_bit_exact(tmp_path, typed_keys):
  state = make_state(3, typed_keys=typed_keys)
  path = save(tmp_path, 6, state)
  assert path == tmp_path / 'checkpoints' / 'gen_00000006'
  assert sorted(p.name for p in path.iterdir()) == ['COMMITTED', 'meta.json', 'state.npz']
  ck = checkpoint.latest(tmp_path)
  assert ck.generation == 6 and ck.meta['metrics'] == {'lines': 6, 'bytes': 60, 'sha256': 'x'}
  assert ck.meta['run']['results_hash'] == CFG.results_hash()
  out = checkpoint.restore(ck, make_state(0, typed_keys=typed_keys))
  assert_same(out, state)
  assert set(ck.meta['arrays']) == {
    'key',
    'population',
    'generation',
    'champion',
    'champion_fitness',
    'champion_lane',
  }


# The run state before EvoState.champion_lane: what checkpoints written then hold.
Before = collections.namedtuple('EvoState', EvoState._fields[:5])


def test_checkpoint_from_before_champion_lanes_resumes_with_lane_0(tmp_path):
  """Resume works; its champions are taken as scored at robot 0 (checkpoint.ADDED)."""
  state = make_state(3)
  save(tmp_path, 4, state)
  assert checkpoint.predates(checkpoint.latest(tmp_path)) == []
  path = save(tmp_path, 6, Before(*state[:5]))
  ck = checkpoint.latest(tmp_path)
  assert 'champion_lane' not in ck.meta['arrays'] and checkpoint.predates(ck) == ['champion_lane']
  out = checkpoint.restore(ck, make_state(0)._replace(champion_lane=jnp.zeros(SEEDS, jnp.int32)))
  assert_same(out, state._replace(champion_lane=jnp.zeros(SEEDS, jnp.int32)))
  # Only an added leaf may be absent: a checkpoint without another is refused.
  save(tmp_path, 8, collections.namedtuple('EvoState', EvoState._fields[:2])(*state[:2]))
  with pytest.raises(RunError) as e:
    checkpoint.restore(checkpoint.latest(tmp_path), make_state(0))
  assert (
    'holds key, population; this mjxevo needs key, population, generation, champion, '
    'champion_fitness, champion_lane (another version?)'
  ) in one_line(e)
  assert path.is_dir()


def test_newest_wins_and_only_the_last_few_are_kept(tmp_path):
  for g in (2, 4, 6, 8, 10):
    save(tmp_path, g, keep=2)
  assert sorted(os.listdir(tmp_path / 'checkpoints')) == ['gen_00000008', 'gen_00000010']
  ck = checkpoint.latest(tmp_path)
  assert ck.generation == 10
  assert_same(checkpoint.restore(ck, make_state(0)), make_state(10))
  assert checkpoint.latest(tmp_path / 'nothing') is None


def test_half_written_checkpoints_are_never_taken(tmp_path):
  save(tmp_path, 4)
  root = tmp_path / 'checkpoints'
  # what a kill leaves: a complete-looking copy under a hidden name, and a half-pruned one
  for leftover in ('.tmp-gen_00000006-123', '.trash-gen_00000002-9'):
    (root / leftover).mkdir()
    for f in (root / 'gen_00000004').iterdir():
      (root / leftover / f.name).write_bytes(f.read_bytes())
  assert checkpoint.latest(tmp_path).generation == 4
  checkpoint.clean(tmp_path)
  assert os.listdir(root) == ['gen_00000004']


@pytest.mark.parametrize(
  'damage, needle',
  [
    (lambda p: (p / 'COMMITTED').unlink(), 'incomplete (no COMMITTED)'),
    (lambda p: (p / 'state.npz').unlink(), 'incomplete (no state.npz)'),
    (lambda p: (p / 'meta.json').write_text('{}'), 'does not match its COMMITTED'),
    (
      lambda p: (p / 'state.npz').write_bytes((p / 'state.npz').read_bytes()[:200]),
      'state.npz unreadable',
    ),
  ],
)
def test_damaged_checkpoint_is_refused_in_one_line(tmp_path, damage, needle):
  save(tmp_path, 2)
  path = save(tmp_path, 4)
  damage(path)
  with pytest.raises(RunError) as e:
    checkpoint.restore(checkpoint.latest(tmp_path), make_state(0))
  msg = one_line(e)
  assert needle in msg and 'gen_00000004' in msg and 'delete that folder' in msg
  assert (tmp_path / 'checkpoints' / 'gen_00000002' / 'COMMITTED').exists()  # intact


def test_flipped_array_bytes_fail_the_digest(tmp_path):
  path = save(tmp_path, 4)
  ck = checkpoint.latest(tmp_path)
  arrays = dict(np.load(path / 'state.npz'))
  arrays['population'][0, 0, 0] += 1.0
  np.savez(path / 'state.npz', **arrays)
  with pytest.raises(RunError) as e:
    checkpoint.restore(ck, make_state(0))
  assert 'population does not match its digest' in one_line(e)


def test_incompatible_checkpoint_format_and_genome_size(tmp_path):
  path = save(tmp_path, 4)
  with pytest.raises(RunError) as e:  # a genome of another size: another controller
    checkpoint.restore(checkpoint.latest(tmp_path), make_state(0, genome=GENOME + 3))
  assert 'population is float32[2, 5, 7], this config needs float32[2, 5, 10]' in one_line(e)
  meta = json.loads((path / 'meta.json').read_text())
  meta['checkpoint_format'] = 99
  data = json.dumps(meta).encode()
  (path / 'meta.json').write_bytes(data)
  import hashlib

  (path / 'COMMITTED').write_text(hashlib.sha256(data).hexdigest())
  with pytest.raises(RunError) as e:
    checkpoint.latest(tmp_path)
  assert 'incompatible mjxevo (checkpoint format 99' in one_line(e)


def fail_fsync_after(monkeypatch, n: int, err=errno.ENOSPC):
  """os.fsync raises ENOSPC from its (n+1)-th call: a disk that fills up mid-write."""
  real, calls = os.fsync, [0]

  def fsync(fd):
    calls[0] += 1
    if calls[0] > n:
      raise OSError(err, os.strerror(err))
    return real(fd)

  monkeypatch.setattr(os, 'fsync', fsync)


@pytest.mark.parametrize('ok_fsyncs', [0, 1, 2])
def test_full_disk_during_save_keeps_earlier_checkpoints(tmp_path, monkeypatch, ok_fsyncs):
  save(tmp_path, 2)
  fail_fsync_after(monkeypatch, ok_fsyncs)
  with pytest.raises(WriteError) as e:
    save(tmp_path, 4)
  msg = one_line(e)
  assert 'No space left on device' in msg and 'earlier checkpoints are intact' in msg
  monkeypatch.undo()
  assert os.listdir(tmp_path / 'checkpoints') == ['gen_00000002']  # no leftovers
  assert checkpoint.latest(tmp_path).generation == 2


# ---------------------------------------------------------------------------- metrics.jsonl


def rows(gen, n=2):
  return [{'generation': gen, 'seed': s, 'best': 0.1 * gen + s} for s in range(n)]


def test_metrics_position_and_resume_cut(tmp_path):
  log = runio.MetricsLog(tmp_path)
  log.start()
  log.append(rows(0))
  pos = log.position()
  assert pos['lines'] == 2 and pos['bytes'] == (tmp_path / 'metrics.jsonl').stat().st_size
  log.append(rows(1))
  with open(tmp_path / 'metrics.jsonl', 'ab') as f:
    f.write(b'{"generation": 2, "se')  # a line cut by a kill
  again = runio.MetricsLog(tmp_path)
  again.resume(pos, generation=1)
  assert runio.read_metrics(tmp_path) == rows(0)
  assert again.position() == pos
  again.append(rows(1))
  assert runio.read_metrics(tmp_path) == rows(0) + rows(1)


def test_metrics_shorter_or_edited_than_the_checkpoint_is_refused(tmp_path):
  log = runio.MetricsLog(tmp_path)
  log.start()
  log.append(rows(0) + rows(1))
  pos = log.position()
  path = tmp_path / 'metrics.jsonl'
  before = path.read_bytes()
  path.write_bytes(before[:-10])
  with pytest.raises(RunError) as e:
    runio.MetricsLog(tmp_path).resume(pos, generation=2)
  assert 'truncated or replaced' in one_line(e)
  path.write_bytes(before.replace(b'0.1', b'0.9'))
  with pytest.raises(RunError) as e:
    runio.MetricsLog(tmp_path).resume(pos, generation=2)
  assert 'differ from what the checkpoint' in one_line(e)
  assert path.read_bytes() == before.replace(b'0.1', b'0.9')  # nothing cut on refusal
  path.unlink()
  with pytest.raises(RunError) as e:
    runio.MetricsLog(tmp_path).resume(pos, generation=2)
  assert 'missing' in one_line(e)


def test_full_disk_during_append_leaves_no_half_line(tmp_path, monkeypatch):
  log = runio.MetricsLog(tmp_path)
  log.start()
  log.append(rows(0))
  before = (tmp_path / 'metrics.jsonl').read_bytes()
  fail_fsync_after(monkeypatch, 0)
  with pytest.raises(WriteError) as e:
    log.append(rows(1))
  monkeypatch.undo()
  assert 'metrics.jsonl: No space left on device (errno 28)' in one_line(e)
  assert (tmp_path / 'metrics.jsonl').read_bytes() == before
  assert log.position()['lines'] == 2


# ---------------------------------------------------------------------------- other files


def test_atomic_write_failure_keeps_the_old_file(tmp_path, monkeypatch):
  runio.save_champions(tmp_path, [0, 1], np.ones((2, 3)), np.array([1.0, 2.0]), 4, [0, 2])
  before = (tmp_path / 'champions.npz').read_bytes()
  fail_fsync_after(monkeypatch, 0)
  with pytest.raises(WriteError) as e:
    runio.save_champions(tmp_path, [0, 1], np.zeros((2, 3)), np.array([3.0, 4.0]), 5, [1, 1])
  monkeypatch.undo()
  assert 'champions.npz: No space left on device' in one_line(e)
  assert (tmp_path / 'champions.npz').read_bytes() == before
  assert sorted(os.listdir(tmp_path)) == ['champions.npz']  # no temporary left
  assert int(runio.load_champions(tmp_path, 3)['generation']) == 4


def test_champions_missing_truncated_foreign_or_wrong_size(tmp_path):
  with pytest.raises(RunError) as e:
    runio.load_champions(tmp_path)
  assert 'no champions.npz' in one_line(e)
  runio.save_champions(tmp_path, [0, 1], np.ones((2, 3)), np.array([1.0, 2.0]), 4, [0, 2])
  good = (tmp_path / 'champions.npz').read_bytes()
  with pytest.raises(RunError) as e:
    runio.load_champions(tmp_path, genome_size=5)
  assert 'genomes of shape (2, 3), the config needs (seeds, 5)' in one_line(e)
  (tmp_path / 'champions.npz').write_bytes(good[: len(good) // 2])
  with pytest.raises(RunError) as e:
    runio.load_champions(tmp_path)
  assert 'corrupt or truncated' in one_line(e)
  np.savez(tmp_path / 'champions.npz', weights=np.ones(3))
  with pytest.raises(RunError) as e:
    runio.load_champions(tmp_path)
  assert 'not a champions file' in one_line(e)
  runio.save_champions(tmp_path, [0, 1], np.ones((2, 3)), np.array([1.0, 2.0]), 4, [0, 5])
  with pytest.raises(RunError) as e:  # population 5: robots 0..4
    runio.load_champions(tmp_path, 3, population=5)
  assert 'lanes [0, 5] are not population indices in 0..4: corrupt' in one_line(e)


def test_champions_lanes_round_trip_and_older_files_read_as_lane_0(tmp_path):
  runio.save_champions(tmp_path, [3, 4], np.ones((2, 3)), np.array([1.0, 2.0]), 4, [7, 0])
  champs = runio.load_champions(tmp_path, 3, population=8)
  assert champs['lanes'].tolist() == [7, 0] and champs['seeds'].tolist() == [3, 4]
  with np.load(tmp_path / 'champions.npz') as z:  # as written before lanes were kept
    np.savez(tmp_path / 'champions.npz', **{k: z[k] for k in runio.CHAMPION_KEYS})
  champs = runio.load_champions(tmp_path, 3, population=8)
  assert champs['lanes'].tolist() == [0, 0] and champs['fitness'].tolist() == [1.0, 2.0]


def test_config_json_corrupt_or_from_another_version(tmp_path):
  runio.write_config(tmp_path, CFG, '<mujoco/>')
  assert runio.read_config(tmp_path) == CFG
  path = tmp_path / 'config.json'
  doc = json.loads(path.read_text())
  path.write_text(path.read_text()[:100])
  with pytest.raises(RunError) as e:
    runio.read_config(tmp_path)
  assert 'corrupt or truncated' in one_line(e)
  path.write_text(json.dumps({**doc, 'format': 7}))
  with pytest.raises(RunError) as e:
    runio.read_config(tmp_path)
  assert 'incompatible mjxevo (format 7' in one_line(e)
  doc['config']['robot']['wheels'] = 4  # a key this version does not know
  path.write_text(json.dumps(doc))
  with pytest.raises(RunError) as e:
    runio.read_config(tmp_path)
  assert 'robot.wheels: unknown key' in one_line(e)
  path.write_text(json.dumps({**doc, 'format': 1, 'config': CFG.to_dict()}))
  assert runio.read_config(tmp_path) == CFG  # format 1 can still be read…
  with pytest.raises(RunError):
    runio.read_config(tmp_path, formats=(runio.FORMAT_VERSION,))  # …not resumed


def test_unwritable_folder(tmp_path):
  (tmp_path / 'file').write_text('x')
  with pytest.raises(WriteError) as e:
    runio.ensure_dir(tmp_path / 'file' / 'run')
  assert 'cannot create run folder' in one_line(e)


def test_eval_of_a_corrupt_champions_file_is_one_line(tmp_path, capsys, monkeypatch):
  """`mjxevo eval RUN_DIR` (CPU MuJoCo backend: nothing to compile)."""
  cfg = config.from_dict({'population': 4, 'sim': {'backend': 'mujoco', 'episode_s': 0.1}})
  runio.write_config(tmp_path, cfg, '<mujoco/>')
  runio.save_champions(tmp_path, [0], np.ones((1, 3)), np.array([1.0]), 1, [0])
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  with pytest.raises(SystemExit) as e:
    cli.main(['eval', str(tmp_path)])
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0 and 'genomes of shape (1, 3)' in err, err
  (tmp_path / 'champions.npz').write_bytes(b'PK\x03\x04garbage')
  with pytest.raises(SystemExit) as e:
    cli.main(['eval', str(tmp_path)])
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0 and 'corrupt or truncated' in err, err


def test_crash_point_kills_at_the_named_hit(tmp_path):
  code = (
    'from mjxevo import runio\n'
    'for i in range(3):\n'
    '  print(i, flush=True)\n'
    '  runio.crash_point("here")\n'
  )
  env = {**os.environ, 'MJXEVO_CRASH_AT': 'here@2'}
  p = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True)
  assert p.returncode == -9 and p.stdout.split() == ['0', '1']
  env['MJXEVO_CRASH_AT'] = 'elsewhere'
  p = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True)
  assert p.returncode == 0 and p.stdout.split() == ['0', '1', '2']


@pytest.mark.parametrize(
  'section, key, today, then',
  [
    ('sim', 'linesearch', 'exact', 'mjx'),  # MJX's own solver (NOTES.md §2c)
    ('sim', 'broadphase', 'walls', 'mjx'),  # MJX's sort over every wall segment
    ('terrain', 'contacts_per_leg', 2, 6),  # 32 contact slots for the quadruped (§2e)
  ],
)
def test_config_written_before_a_key_keeps_what_it_ran(tmp_path, section, key, today, then):
  """A config.json from before a physics key existed ran as runio.SETTINGS_BEFORE_KEY says:
  read back it says so (resume and eval then step the physics it was trained on), not
  today's default."""
  runio.write_config(tmp_path, CFG, '<mujoco/>')
  path = tmp_path / 'config.json'
  doc = json.loads(path.read_text())
  assert getattr(getattr(runio.read_config(tmp_path), section), key) == today
  del doc['config'][section][key]
  path.write_text(json.dumps(doc))
  assert getattr(getattr(runio.read_config(tmp_path), section), key) == then
