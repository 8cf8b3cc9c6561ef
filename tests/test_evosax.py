"""evosax strategies (mjxevo/strategies/evosax.py): the protocol, training, resume, sharding.

The runs step their episodes on CPU MuJoCo (sim.backend=mujoco): nothing to compile but the
strategy's generation, so every strategy trains, checkpoints and resumes in seconds; the
strategy's code is the same jitted function on either backend.
"""

import dataclasses
import hashlib
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from same_run import assert_same_run
from test_resume import MJXEVO, env, kill_after_first_checkpoint, tree

from mjxevo import checkpoint, cli, config, loop, networks, runio, symmetry, train
from mjxevo.config import CellSystemConfig, ConfigError
from mjxevo.robots.table import leg_names
from mjxevo.strategies import evosax as es_lib

NAMES = es_lib.NAMES
QUIET = dict(log=lambda *a, **k: None)
SMALL = [
  'population=8',
  'generations=4',
  'seeds=[0,1]',
  'sim.episode_s=0.5',
  'sim.backend=mujoco',
  'sim.threads=1',
  'run.generations_per_call=2',
  'run.checkpoint_every=2',
  'run.keep_checkpoints=2',
  'run.progress=false',
]


def compose(name, *extra):
  return cli.compose_config([f'evolution={name}', *SMALL, *extra])


def state_of(run_dir):
  ck = checkpoint.latest(run_dir)
  with np.load(ck.path / 'state.npz') as z:
    return ck.generation, {k: z[k] for k in z.files}


# ---------------------------------------------------------------------------- the protocol


@pytest.fixture(scope='module')
def layout():
  system = symmetry.from_config(CellSystemConfig(), leg_names(4))
  return networks.make_layout(system, leg_names(4), 1, 2, True)


TARGET = jnp.linspace(-1.0, 1.0, 16)


def sphere(genomes):
  """A fitness to maximise, ≥ 0 like the paper's: largest at TARGET."""
  return 1.0 / (1.0 + jnp.sum((genomes - TARGET) ** 2, axis=-1))


@pytest.mark.parametrize('name', NAMES)
def test_strategy_is_evosax_own_ask_tell_loop_told_minus_fitness(layout, name):
  """Our init/ask/tell gives, state for state, what evosax's ask → tell loop gives when told
  −fitness (each of its steps once); its tell draws nothing. Only CMA-ES's ask changes the
  state it is given (checkpoint.ASK_CHANGES_STATE: its checkpoints saved after tell, by an
  older mjxevo, are refused; the others' resume as they were)."""
  strat = es_lib.evosax_strategy(name, layout, 8, sigma=0.3, lr=0.05)
  es, params = es_lib._algorithm(name, 16, 8, 0.3, 0.05)
  key = jax.random.PRNGKey(5)
  ours = strat.init(key, 8)
  k_mean, k_es = jax.random.split(key)
  mean = networks.init_genomes(k_mean, layout, 1, 2.0)[0]
  theirs = es.init(k_es, mean, params)
  types = layout.param_types()
  np.testing.assert_array_equal(ours.mean, mean)  # §4.1: weights in ±2, biases 0, slopes 1
  assert np.all(np.abs(mean[types == networks.WEIGHT]) <= 2.0) and np.any(mean != 0)
  np.testing.assert_array_equal(mean[types == networks.BIAS], 0.0)
  np.testing.assert_array_equal(mean[types == networks.SLOPE], 1.0)
  for g in range(2):
    k = jax.random.PRNGKey(100 + g)
    before = ours
    genomes, ours = strat.ask(k, ours)
    pop, theirs = es.ask(k, theirs, params)
    np.testing.assert_array_equal(genomes, pop)
    assert genomes.shape == (8, 16) and genomes.dtype == jnp.float32
    jax.tree.map(np.testing.assert_array_equal, ours, theirs)
    same = jax.tree.leaves(jax.tree.map(lambda x, y: np.array_equal(x, y, True), before, ours))
    if g:  # (the first: CMA-ES's C = B = I and D = 1 are already their own decomposition)
      assert all(same) == (name not in checkpoint.ASK_CHANGES_STATE)
    fit = sphere(genomes)
    ours = strat.tell(ours, genomes, fit, jnp.zeros(8, bool))
    told = [es.tell(jax.random.PRNGKey(j), pop, -fit, theirs, params)[0] for j in (1, 2)]
    jax.tree.map(np.testing.assert_array_equal, told[0], told[1])  # tell draws nothing
    theirs = told[0]
    jax.tree.map(np.testing.assert_array_equal, ours, theirs)
  assert int(ours.generation_counter) == 2
  # evosax's archive holds the lowest told value: minus the best fitness
  assert float(ours.best_fitness) == -float(jnp.max(sphere(ours.best_solution[None])))


@pytest.mark.parametrize('name', NAMES)
def test_strategy_maximises_the_fitness_jitted_in_a_scan(layout, name):
  """40 generations of 16 in one jitted scan: the mean approaches the fitness's peak (the
  sign is right: a minimiser told +fitness would walk away from it)."""
  strat = es_lib.evosax_strategy(name, layout, 16, sigma=0.3, lr=0.05)

  def generation(state, key):
    genomes, state = strat.ask(key, state)
    fit = sphere(genomes)
    return strat.tell(state, genomes, fit, jnp.zeros(16, bool)), jnp.max(fit)

  start = strat.init(jax.random.PRNGKey(1), 16)
  end, best = jax.jit(
    lambda s: jax.lax.scan(generation, s, jax.random.split(jax.random.PRNGKey(2), 40))
  )(start)
  before = float(jnp.linalg.norm(start.mean - TARGET))
  after = float(jnp.linalg.norm(end.mean - TARGET))
  assert after < 0.6 * before, (before, after)
  assert float(sphere(end.mean[None])[0]) > float(sphere(start.mean[None])[0])
  assert np.isfinite(np.asarray(best)).all()
  # the state's leaves keep their types through the scan: a checkpoint restores alike
  for a, b in zip(jax.tree.leaves(start), jax.tree.leaves(end)):
    assert a.dtype == b.dtype and a.shape == b.shape and not b.weak_type


def test_a_diverged_robot_is_told_the_worst_value(layout):
  """Diverged robots score 0 (§3.5): told 0, never NaN, they rank below every robot that
  walked, so CMA-ES's mean moves towards the walkers."""
  strat = es_lib.evosax_strategy('cma_es', layout, 8, sigma=0.3)
  state = strat.init(jax.random.PRNGKey(0), 8)
  genomes, state = strat.ask(jax.random.PRNGKey(1), state)
  fit = jnp.array([0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0])
  diverged = fit == 0
  told = strat.tell(state, genomes, fit, diverged)
  assert float(told.best_fitness) == -4.0
  walkers = jnp.mean(genomes[4:], axis=0) - state.mean
  assert float(jnp.dot(told.mean - state.mean, walkers)) > 0


# ---------------------------------------------------------------------------- runs


@pytest.fixture(scope='module')
def references(shared, tmp_path_factory):
  """One uninterrupted tiny run per strategy: 2 seeds × 8 robots × 4 generations."""
  root = tmp_path_factory.mktemp('evosax')
  out = {}
  for name in NAMES:
    loop.run(compose(name), root / name, **QUIET)
    out[name] = root / name
  return out


@pytest.mark.parametrize('name', NAMES)
def test_each_strategy_trains_and_its_state_evolves(references, name):
  run_dir = references[name]
  cfg = runio.read_config(run_dir)
  assert cfg.evolution.strategy == name and cfg.evolution.population == 8
  rows = runio.read_metrics(run_dir)
  assert [(r['generation'], r['seed']) for r in rows] == [(g, s) for g in range(4) for s in (0, 1)]
  assert all(np.isfinite(r['best']) and r['best'] > 0 and r['std'] > 0 for r in rows)
  for s in (0, 1):  # the champion is the best seen so far
    best = np.maximum.accumulate([r['best'] for r in rows if r['seed'] == s])
    np.testing.assert_array_equal([r['champion'] for r in rows if r['seed'] == s], best)
  gen, st = state_of(run_dir)
  assert gen == 4
  np.testing.assert_array_equal(st['strategy.generation_counter'], [4, 4])
  # evosax minimised −fitness: its archive holds minus the champions (none diverged)
  assert sum(r['diverged'] for r in rows) == 0
  np.testing.assert_array_equal(-st['strategy.best_fitness'], st['champion_fitness'])
  exp = train.make_experiment(cfg)
  first = train.init_states(exp).strategy
  moved = np.abs(st['strategy.mean'] - np.asarray(first.mean)).max(axis=1)
  assert np.all(moved > 1e-3) and np.isfinite(st['strategy.mean']).all()
  std = st['strategy.std']
  if name == 'openes':  # fixed std, Adam has stepped four times
    np.testing.assert_array_equal(std, np.float32(0.2))
    np.testing.assert_array_equal(st['strategy.opt_state[0].count'], [4, 4])
  else:  # the search distribution's width adapts, and stays positive
    assert np.all(std > 0) and not np.allclose(std, 0.2)
  if name == 'cma_es':
    c = st['strategy.C']
    np.testing.assert_allclose(c, np.swapaxes(c, 1, 2), atol=1e-6)
    assert np.linalg.eigvalsh(c).min() > 0 and not np.allclose(c[0], np.eye(16))
  # the next population was drawn around the new mean
  spread = np.abs(st['population'] - st['strategy.mean'][:, None]).mean(axis=(1, 2))
  assert np.all(spread > 0) and np.all(spread < 1.0)


def test_strategies_hash_apart_and_the_paper_keeps_its_hash():
  """A run folder of one strategy never resumes as another: the strategy is hashed; the
  paper's GA hashes as before the key existed (its pinned hash: tests/test_strategies.py)."""
  cfgs = {n: cli.compose_config([f'evolution={n}']) for n in ('paper', *NAMES)}
  assert len({c.results_hash() for c in cfgs.values()}) == 5
  assert len({c.resume_hash() for c in cfgs.values()}) == 5
  paper = cfgs['paper']
  assert paper.evolution == config.EvolutionConfig() and paper.evolution.strategy == 'paper'
  d = paper.to_dict()
  for key in config.HASHED_UNLESS_DEFAULT:  # at their defaults, out of the hash
    section, name = key.split('.')
    del d[section][name]
  d['run'] = {'seeds': d['run']['seeds']}
  assert paper.results_hash() == config._hash(d)
  lr = cfgs['openes'].replace(evolution=dataclasses.replace(cfgs['openes'].evolution, lr=0.02))
  assert lr.results_hash() != cfgs['openes'].results_hash()
  assert config.resume_conflicts(cfgs['openes'], cfgs['cma_es']) == ['evolution.strategy']


@pytest.mark.parametrize('name', NAMES)
def test_resume_equals_the_uninterrupted_run(references, tmp_path, name):
  """Stopped at generation 2 (a checkpoint), resumed to 4: every metric, champion and leaf
  of the final state (evosax's mean, std, covariance, optimiser state) as uninterrupted."""
  run_dir = tmp_path / 'run'
  loop.run(compose(name, 'generations=2'), run_dir, **QUIET)
  assert state_of(run_dir)[0] == 2
  summary = loop.run(compose(name, 'resume=true'), run_dir, **QUIET)
  assert summary['resumed_from'] == 2
  assert_same_run(references[name], run_dir)
  assert any(k.startswith('strategy.') for k in state_of(run_dir)[1])


def as_saved_after_tell(ckpt_dir):
  """Rewrites a checkpoint's meta.json as mjxevo saved it before ``ask`` returned the state
  (strategies/base.py): without ``strategy_state``, so read as the state after tell. Its
  arrays are what that mjxevo saved where ask leaves the state as it is (checked on the
  checkpoints of both versions, benchmarks/NOTES.md §7)."""
  meta = json.loads((ckpt_dir / 'meta.json').read_text())
  assert meta.pop('strategy_state') == 'asked'
  data = json.dumps(meta, indent=1).encode()
  (ckpt_dir / 'meta.json').write_bytes(data)
  (ckpt_dir / 'COMMITTED').write_bytes(hashlib.sha256(data).hexdigest().encode())


@pytest.mark.parametrize('name', ['openes', 'cma_es'])
def test_a_checkpoint_saved_after_tell_resumes_alike_or_is_refused(references, tmp_path, name):
  """A checkpoint that holds the strategy's state after tell (an older mjxevo's): OpenES's
  ask leaves the state as it is, so it resumes to the uninterrupted run; CMA-ES's does
  not (it loads C and decomposes it), so the resume is refused in one line, the run folder
  left as it was."""
  run_dir = tmp_path / 'run'
  loop.run(compose(name, 'generations=2'), run_dir, **QUIET)
  as_saved_after_tell(checkpoint.latest(run_dir).path)
  if name in checkpoint.ASK_CHANGES_STATE:
    before = tree(run_dir)
    with pytest.raises(runio.RunError) as e:
      loop.run(compose(name, 'resume=true'), run_dir, **QUIET)
    msg = str(e.value)
    assert '\n' not in msg and f'its {name} state is the one after tell' in msg, msg
    assert tree(run_dir) == before
  else:
    assert loop.run(compose(name, 'resume=true'), run_dir, **QUIET)['resumed_from'] == 2
    assert_same_run(references[name], run_dir)


def test_a_run_of_one_strategy_does_not_resume_as_another(references, tmp_path):
  run_dir = tmp_path / 'run'
  shutil.copytree(references['openes'], run_dir)
  for other in ('cma_es', 'paper'):
    with pytest.raises(runio.RunError) as e:
      loop.run(compose(other, 'resume=true'), run_dir, **QUIET)
    msg = str(e.value)
    assert '\n' not in msg and 'config differs in evolution.strategy' in msg, msg


CPU_ARGS = ['population=6', 'generations=6', *SMALL[2:]]  # SMALL but for the sizes


@pytest.mark.parametrize('name', [pytest.param('openes', marks=pytest.mark.slow), 'cma_es'])
def test_cli_train_sigkill_resume_equals_uninterrupted(shared, tmp_path, name):
  """`mjxevo train evolution=NAME` SIGKILLed after its first checkpoint, then `mjxevo resume`:
  the same run as one left alone (that one trained in this process, on the same config)."""
  args = [f'evolution={name}', *CPU_ARGS]
  loop.run(cli.compose_config(args), tmp_path / 'reference', **QUIET)
  run_dir = tmp_path / 'run'
  assert kill_after_first_checkpoint(run_dir, args=args) == -signal.SIGKILL
  assert len(runio.read_metrics(run_dir)) < 12
  p = subprocess.run(
    [*MJXEVO, 'resume', str(run_dir)],
    env=env(),
    capture_output=True,
    text=True,
    timeout=300,
    cwd=Path(__file__).parent.parent,
  )
  assert p.returncode == 0, p.stderr
  assert 'resuming at generation' in p.stdout
  assert_same_run(tmp_path / 'reference', run_dir)


def test_bad_strategy_names_and_settings_are_one_line(capsys, monkeypatch, tmp_path):
  for overrides, key in (
    (['evolution=nes'], 'evolution'),
    (['evolution.strategy=nes'], 'evolution.strategy'),
    (['evolution=openes', 'population=7'], 'evolution.population'),
    (['evolution=cma_es', 'evolution.sigma=0'], 'evolution.sigma'),
    (['evolution=pgpe', 'evolution.lr=-1'], 'evolution.lr'),
  ):
    with pytest.raises(ConfigError) as e:
      cli.compose_config(overrides)
    msg = str(e.value)
    assert '\n' not in msg and key in msg and len(msg) < 300, msg
  with pytest.raises(ConfigError, match="allowed: 'paper', 'openes', 'snes', 'cma_es', 'pgpe'"):
    cli.compose_config(['evolution.strategy=nes'])
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  with pytest.raises(SystemExit) as e:
    cli.main(['train', f'hydra.run.dir={tmp_path}/run', 'evolution.strategy=xnes'])
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0 and 'evolution.strategy' in err, err
  assert not (tmp_path / 'run' / 'config.json').exists()


def test_report_of_an_evosax_run_names_its_strategy(references, tmp_path):
  from mjxevo.analysis import report

  index = report.build(
    [references['cma_es']], tmp_path / 'report', hand=None, videos='none', progress=False
  )
  md = (index.parent / 'index.md').read_text()
  assert '| strategy |' in md.splitlines()[4] and '| cma_es |' in md
  assert 'cma_es' in index.read_text()
  table = json.loads((index.parent / 'gaits.json').read_text())
  champs = runio.load_champions(references['cma_es'])
  assert [r['seed'] for r in table] == [0, 1]
  # the report re-simulates each champion: its saved fitness again (CPU MuJoCo is exact)
  np.testing.assert_allclose([r['fitness'] for r in table], champs['fitness'], rtol=1e-6)


# ---------------------------------------------------------------------------- sharding

SHARDED = r"""
import json, sys
import numpy as np
from mjxevo import checkpoint, cli, loop
out = {}
for name, tag, seeds, devices, shard in (
    ('cma_es', 'one', '[0,1]', 'one', 'seeds'), ('cma_es', 'seeds', '[0,1]', 'all', 'seeds'),
    ('cma_es', 'population', '[0,1]', 'all', 'population'),
    ('openes', 'seeds', '[0,1]', 'all', 'seeds'), ('openes', 'seed0', '[0]', 'one', 'seeds'),
    ('openes', 'seed1', '[1]', 'one', 'seeds')):
  cfg = cli.compose_config([f'evolution={name}', 'population=8', 'generations=3',
                            f'seeds={seeds}', 'sim.episode_s=0.5', 'sim.backend=mujoco',
                            'sim.threads=1', 'run.progress=false', f'run.devices={devices}',
                            f'run.shard={shard}'])
  run_dir = f'{sys.argv[1]}/{name}-{tag}'
  loop.run(cfg, run_dir, log=lambda *a: None)
  ck = checkpoint.latest(run_dir)
  with np.load(ck.path / 'state.npz') as z:
    out[f'{name}-{tag}'] = {k: z[k].tolist() for k in z.files}
print(json.dumps(out))
"""


def test_sharded_runs_equal_the_single_device_run(tmp_path):
  """run.devices=all over 2 (virtual CPU) devices, seeds or robots split: the strategy's
  generation is partitioned by XLA, and with single-threaded Eigen every leaf of the state
  after 3 generations (mean, std, covariance, optimiser state, populations, champions)
  equals a single device's to the bit. CMA-ES: the same 2-seed run. OpenES: each seed run
  alone, the shape a device steps (one seed); a 2-seed single-device run differs from it in
  the last bit of a few genome entries (measured: 2 of 256 after 3 generations, 1.9e-9),
  XLA's CPU code for the (2, 8, 16) shape rounding otherwise than for (1, 8, 16). OpenES's
  std, alike for every seed, is also where XLA replicated an output that went in sharded
  (train._advance_on holds the layout)."""
  from test_distributed import ONE_THREAD

  e = {**env(), 'XLA_FLAGS': f'--xla_force_host_platform_device_count=2 {ONE_THREAD}'}
  r = subprocess.run(
    [sys.executable, '-c', SHARDED, str(tmp_path)],
    env=e,
    text=True,
    capture_output=True,
    timeout=600,
    cwd=Path(__file__).parent.parent,
  )
  assert r.returncode == 0, r.stderr[-3000:]
  out = {
    k: {n: np.asarray(v) for n, v in d.items()}
    for k, d in json.loads(r.stdout.strip().splitlines()[-1]).items()
  }
  one = out['cma_es-one']
  assert 'strategy.C' in one and one['strategy.generation_counter'].tolist() == [3, 3]
  for where in ('seeds', 'population'):
    assert sorted(out[f'cma_es-{where}']) == sorted(one)
    for k in one:
      np.testing.assert_array_equal(out[f'cma_es-{where}'][k], one[k], err_msg=f'{where} {k}')
  sharded = out['openes-seeds']
  assert 'strategy.opt_state[0].mu' in sharded
  for s in (0, 1):
    alone = out[f'openes-seed{s}']
    for k in sharded:
      np.testing.assert_array_equal(sharded[k][s], alone[k][0], err_msg=f'seed {s} {k}')


MJX_SHARDED = r"""
import json, sys
sys.path.insert(0, {tests!r})
import numpy as np
from conftest import small_config
from mjxevo import distributed, train
out = {{}}
for mode in ('single:2', 'seeds', 'population'):
  where, _, chunks = mode.partition(':')
  cfg = small_config(evolution={{'population': 8, 'generations': 2, 'strategy': 'cma_es'}},
                     sim={{'episode_s': 0.5}},
                     run={{'eval_chunks': int(chunks or 0),
                          'shard': 'seeds' if where == 'single' else where}})
  exp = train.make_experiment(cfg)
  st = train.init_states(exp)
  if where != 'single':
    st = distributed.place(st, distributed.make_mesh('all'), where)
  c, _ = train.compile_step(exp, st, 2)
  r = train.run_call(c, st)
  out[mode] = {{k: np.asarray(v).tolist() for k, v in r.metrics.items()}}
  for k in ('population', 'champion'):
    out[mode][k] = np.asarray(getattr(r.state, k)).tolist()
  for k in ('mean', 'std', 'C'):
    out[mode][k] = np.asarray(getattr(r.state.strategy, k)).tolist()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_mjx_sharded_cma_es_run_equals_the_chunked_single_device_run():
  """On MJX (2 virtual CPU devices, single-threaded Eigen): CMA-ES over seeds or robots split
  equals a single device evaluating the same 2 chunks, to the bit, after 2 generations in
  one call; each device evaluates only its own robots (a replicated evaluation would round
  otherwise: train._advance_on)."""
  from test_distributed import ONE_THREAD

  e = {**env(), 'XLA_FLAGS': f'--xla_force_host_platform_device_count=2 {ONE_THREAD}'}
  code = MJX_SHARDED.format(tests=str(Path(__file__).parent))
  r = subprocess.run(
    [sys.executable, '-c', code],
    env=e,
    text=True,
    capture_output=True,
    timeout=900,
    cwd=Path(__file__).parent.parent,
  )
  assert r.returncode == 0, r.stderr[-3000:]
  out = json.loads(r.stdout.strip().splitlines()[-1])
  one = out['single:2']
  assert np.all(np.asarray(one['best']) > 0)
  for where in ('seeds', 'population'):
    for k in one:
      np.testing.assert_array_equal(
        np.asarray(out[where][k]), np.asarray(one[k]), err_msg=f'{where} {k}'
      )
