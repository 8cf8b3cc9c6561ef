"""Strategies (mjxevo/strategies/): the paper's GA as init/ask/tell, champion tracking.

The pinned digests were recorded from runs of the hard-wired GA (commit c792c99) before it
became a strategy: the refactor must reproduce today's runs bit for bit on the CPU, on each
class of host CPU that digests are recorded for (PINNED).
"""

import hashlib
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxevo import checkpoint, cli, evolution, loop, networks, study_pieces, symmetry
from mjxevo.config import CellSystemConfig
from mjxevo.robots.table import leg_names
from mjxevo.strategies import champion, paper_ga

# Short trainings whose metrics, champions and final populations are pinned.
RUNS = {
  'flat-modular': ['experiment=flat', 'controller=modular'],
  'flat-nonmodular': ['experiment=flat', 'controller=nonmodular'],
  'flat-pair': ['experiment=flat', 'controller=pair'],
  'bumps-modular': ['experiment=bumps', 'controller=modular'],
  'hexapod-modular': ['experiment=hexapod', 'controller=modular'],
  'universal-modular': ['experiment=universal', 'controller=modular'],
}
SMALL = ['seeds=[0,1]', 'population=8', 'generations=3', 'sim.episode_s=0.3', 'run.progress=false']
DEFAULT = ('flat-modular',)  # the rest are marked slow (the pair's bits: tests/test_pair.py)
# The run state's leaves before EvoState.strategy, which the digest of a checkpoint covers.
OLD_LEAVES = ('key', 'population', 'generation', 'champion', 'champion_fitness', 'champion_lane')

# Digests by the host CPU's class (study_pieces.host_cpu): XLA's CPU code is built for the host's
# vector extensions, so a run's float32 bits are the same only on CPUs of one class
# (benchmarks/NOTES.md §13). Each class's digests are of code whose results are those of
# c792c99, the commit before strategies/.
PINNED = {
  # recorded at c792c99 (`python tests/test_strategies.py`) on AVX-512 Xeons
  'GenuineIntel avx512': {
    'flat-modular': {
      '.': {
        'results_hash': '0eed3af17fe88ef0',
        'metrics': 'e447d5665a81db2c230d49643a08a50b3cc6431e9f50884834b537a4a4e74db4',
        'champions': '11e409014924ad4f49fd7713beed8de5aaa9775f078e69ef41192574c50b01b4',
        'state': '9937a8604f3da1f64a842c1e2a6fb7517f498c9fbca323c871088f5596793a5f',
      },
    },
    'flat-nonmodular': {
      '.': {
        'results_hash': '06e8ef0dd55a9096',
        'metrics': '17a4b0e02cac78cc5d1e280e858284c9e40e029901466b647ee878c9ef9c8eef',
        'champions': '93a26f52fe2d7a72d58fa613be27fb980d5228e4a5257879b83c8b6e6000de13',
        'state': 'b280113674444a1989d423e321c841304538b8436f559643a1cf042c59c3adcd',
      },
    },
    'flat-pair': {
      'modular': {
        'results_hash': '2fb0b8e51032fda7',
        'metrics': 'd073e5bd17229b349140ba0ffcb0cef11468b906f464b2fcbab3d33c072c38b5',
        'champions': '7b631f5f4af08c7c08da9fb14bd5ee814d3d796ad7e27ce3ccbc49f7c6d625fd',
        'state': '7ec101a79ba051671b58be84658af5d7afcdbee46fad3c418090264535e88fa0',
      },
      'nonmodular': {
        'results_hash': '04ecef3af1abc772',
        'metrics': '17a4b0e02cac78cc5d1e280e858284c9e40e029901466b647ee878c9ef9c8eef',
        'champions': '93a26f52fe2d7a72d58fa613be27fb980d5228e4a5257879b83c8b6e6000de13',
        'state': 'b280113674444a1989d423e321c841304538b8436f559643a1cf042c59c3adcd',
      },
    },
    'bumps-modular': {
      '.': {
        'results_hash': '0e1a43eed0d695f2',
        'metrics': '6dded2eba7241c7c9152869a5c655f29bf807a736f223ca7fa7cf7a899cf937b',
        'champions': '5971e4f6c2b1566273971372d6af25ccc55c4d73c2b592db592f2ecd2d41aedc',
        'state': 'f26cdc55f48b8a668c5677ac3e20d8d6a0931e9b13085ea861df928bd3f15a84',
      },
    },
    'hexapod-modular': {
      '.': {
        'results_hash': '2952dbefcaa4cad8',
        'metrics': 'f0b40d4b806a3fb1690fa1166c678e1556a9cf0c548e3eb526d91cabc84ff65d',
        'champions': 'f4f3188d1b3c7c81bd5d4e87eb64115d7861361524caaa94295a8c730dfc094e',
        'state': '077d84d9af137acfb21c5faef27d58f28840595c2f538536577c51b7e8e50598',
      },
    },
    'universal-modular': {
      '.': {
        'results_hash': '4985cf8abf6e5c6b',
        'metrics': '10e4d352e527fc745e09500841d4d1e4e48e79301bf0a06e34f0c986e68c523b',
        'champions': 'c1f465b4ea4440b0c93262545348f050d387377e0648b4b32b7e376be9386cf1',
        'state': 'ddeabf6ddf51124fc3099a14c6fee61cef432209b1ca6c8945f23df92d700bc5',
      },
    },
  },
  # recorded at 7dc1159 (2026-12-18) on an AMD EPYC (Zen 3, AVX2); that commit gives
  # c792c99's digests above on AVX-512 Xeons (its physics is d0e4728's, which CI passed)
  'AuthenticAMD avx2': {
    'flat-modular': {
      '.': {
        'results_hash': '0eed3af17fe88ef0',
        'metrics': '1ec8b3bdf3df6afff3c923205028f3196f2ed24e09ade462cdc5293df769daac',
        'champions': 'c2440b4344be29fd277f41a126dfd1bd555d83edb62b9bed89e36ff1b2a6bc26',
        'state': '5f80613d12610845caddb4d643e04f4a709b971d9654a0228b4ea10b3c27c585',
      }
    },
    'flat-nonmodular': {
      '.': {
        'results_hash': '06e8ef0dd55a9096',
        'metrics': 'ee2f940529b233979250b38e9d942ddec7052e78bb8d8a6998f81007767839ea',
        'champions': '5cacd1b843d1e9647dfd664f4fd5b3585ef8e1e80116c028cbcfa91c00959bb2',
        'state': 'c793a71988c60010a74036b4feb1949d1bd89812875334ce5f8a0de92c9e06b8',
      }
    },
    'flat-pair': {
      'modular': {
        'results_hash': '2fb0b8e51032fda7',
        'metrics': '1ec8b3bdf3df6afff3c923205028f3196f2ed24e09ade462cdc5293df769daac',
        'champions': 'c2440b4344be29fd277f41a126dfd1bd555d83edb62b9bed89e36ff1b2a6bc26',
        'state': '5f80613d12610845caddb4d643e04f4a709b971d9654a0228b4ea10b3c27c585',
      },
      'nonmodular': {
        'results_hash': '04ecef3af1abc772',
        'metrics': 'ee2f940529b233979250b38e9d942ddec7052e78bb8d8a6998f81007767839ea',
        'champions': '5cacd1b843d1e9647dfd664f4fd5b3585ef8e1e80116c028cbcfa91c00959bb2',
        'state': 'c793a71988c60010a74036b4feb1949d1bd89812875334ce5f8a0de92c9e06b8',
      },
    },
    'bumps-modular': {
      '.': {
        'results_hash': '0e1a43eed0d695f2',
        'metrics': '198638aed52719d080fe7c36a4aa5cfa0bd7ec7b7b1c203feb801cc601c066a5',
        'champions': '68f351ea544e5eed1b482c1979c70f98c7c221e3abf3b51eeb99bcf170fe06a9',
        'state': 'f36a04c4a810214ab22523a51de38e80171a2d144b48b279481ee24083b13224',
      }
    },
    'hexapod-modular': {
      '.': {
        'results_hash': '2952dbefcaa4cad8',
        'metrics': '2fe405ec20b0331e5f16a877ab1a69eb405da63608e30864edee2e285fb14f00',
        'champions': '3c92d2ddc031631c66094d2e70d4d41b1d7f9e9e0b9c79fc3db95c0beb4388a5',
        'state': '1dc9bd53f24ee24418fd03703a4d8ebda9c31328fd152a82144a50917df54630',
      }
    },
    'universal-modular': {
      '.': {
        'results_hash': '4985cf8abf6e5c6b',
        'metrics': 'a23a4a16f259a0deafad38460a4158fa410605c32cdd2395aed344fa52de85da',
        'champions': '52c698c7a8e56cf5db09fce53a2ec7cebdccc6505d219d865564e6d3caa11bfb',
        'state': '70379f7b75f513a8545b83772d52144e43e01324603d38578122216e135667f9',
      }
    },
  },
}


def pinned(name: str) -> dict:
  """RUNS[name]'s digests on this host's CPU class; a class with none recorded skips."""
  cpu = study_pieces.host_cpu()
  if cpu not in PINNED:
    pytest.skip(
      f'no digests recorded on a {cpu!r} CPU (have: {", ".join(PINNED)}): record them with '
      '`python tests/test_strategies.py` at a commit that gives the pinned ones on another'
    )
  return PINNED[cpu][name]


def _sha(b: bytes) -> str:
  return hashlib.sha256(b).hexdigest()


def _digest(run_dir) -> dict:
  """Digests of what a run folder holds that the evolution computed (not timings)."""
  doc = json.loads((run_dir / 'config.json').read_text())
  rows = [json.loads(line) for line in (run_dir / 'metrics.jsonl').read_text().splitlines()]
  for r in rows:
    r.pop('seconds'), r.pop('steps_per_s')
  with np.load(run_dir / 'champions.npz') as z:
    champs = {k: z[k] for k in sorted(z.files)}
  ckpts = sorted((run_dir / 'checkpoints').glob('gen_*'))
  with np.load(ckpts[-1] / 'state.npz') as z:
    state = {k: z[k] for k in sorted(z.files)}
  return {
    'results_hash': doc['results_hash'],
    'metrics': _sha(json.dumps(rows, sort_keys=True).encode()),
    'champions': _sha(b''.join(champs[k].tobytes() for k in champs)),
    'state': _sha(b''.join(state[k].tobytes() for k in OLD_LEAVES)),
  }


def digests(name: str, tmp_path) -> dict:
  cfg = cli.compose(RUNS[name] + SMALL)
  loop.run(cfg, tmp_path, log=lambda *a, **k: None)
  folders = (
    [tmp_path]
    if cfg.controller.kind != 'pair'
    else sorted(p for p in tmp_path.iterdir() if (p / 'config.json').exists())
  )
  return {p.name if p != tmp_path else '.': _digest(p) for p in folders}


@pytest.mark.parametrize(
  'name', [pytest.param(n, marks=() if n in DEFAULT else pytest.mark.slow) for n in RUNS]
)
def test_paper_ga_reproduces_the_runs_recorded_before_the_strategy_protocol(name, tmp_path):
  assert digests(name, tmp_path) == pinned(name)


def _as_written_before_strategies(ckpt_dir):
  """Rewrites a checkpoint as mjxevo wrote it before EvoState.strategy: without its leaves."""
  with np.load(ckpt_dir / 'state.npz') as z:
    arrays = {k: z[k] for k in z.files if not k.startswith('strategy.')}
  assert sorted(arrays) == sorted(OLD_LEAVES)
  np.savez(ckpt_dir / 'state.npz', **arrays)
  meta = json.loads((ckpt_dir / 'meta.json').read_text())
  meta['arrays'] = {k: v for k, v in meta['arrays'].items() if k in arrays}
  del meta['strategy_state']  # nor did it say which
  data = json.dumps(meta, indent=1).encode()
  (ckpt_dir / 'meta.json').write_bytes(data)
  (ckpt_dir / 'COMMITTED').write_bytes(_sha(data).encode())


def test_a_checkpoint_from_before_the_strategy_state_resumes_to_the_pinned_run(tmp_path):
  """Old checkpoints hold no strategy state; the GA's tell never reads it, so a resume from
  one ends exactly as the run recorded before the change."""
  quiet = dict(log=lambda *a, **k: None)
  base = RUNS['flat-modular'] + SMALL
  loop.run(cli.compose(base + ['generations=2']), tmp_path, **quiet)
  _as_written_before_strategies(checkpoint.latest(tmp_path).path)
  ck = checkpoint.latest(tmp_path)
  assert sorted(ck.meta['arrays']) == sorted(OLD_LEAVES) and checkpoint.predates(ck) == []
  loop.run(cli.compose(base + ['generations=3', 'resume=true']), tmp_path, **quiet)
  assert {'.': _digest(tmp_path)} == pinned('flat-modular')


# ---------------------------------------------------------------------------- no simulation


@pytest.fixture(scope='module')
def layout():
  system = symmetry.from_config(CellSystemConfig(), leg_names(4))
  return networks.make_layout(system, leg_names(4), 1, 2, True)


def test_paper_ga_first_ask_is_the_init_of_section_4_1(layout):
  ga = paper_ga.paper_ga(layout, init_weight=2.0)
  state = ga.init(jax.random.PRNGKey(3), 8)
  want = networks.init_genomes(jax.random.PRNGKey(3), layout, 8, 2.0)
  for k in (0, 1):  # the first generation draws nothing from ask's key
    genomes, asked = ga.ask(jax.random.PRNGKey(k), state)
    np.testing.assert_array_equal(genomes, want)
    assert asked is state  # nothing of ask's is needed again: the state passes as it is
  types = layout.param_types()
  assert np.all(np.abs(np.asarray(want)[:, types == networks.WEIGHT]) <= 2.0)
  np.testing.assert_array_equal(np.asarray(want)[:, types == networks.BIAS], 0.0)
  np.testing.assert_array_equal(np.asarray(want)[:, types == networks.SLOPE], 1.0)


def test_paper_ga_ask_after_tell_is_next_population_and_tell_forgets(layout):
  ga = paper_ga.paper_ga(layout, tournament=2, elitism=1, sigma=0.2, prob=0.5)
  genomes = jax.random.normal(jax.random.PRNGKey(0), (8, layout.genome_size))
  fit = jnp.arange(8.0)[::-1] % 5
  div = jnp.zeros(8, bool).at[2].set(True)
  k = jax.random.PRNGKey(7)
  a = ga.tell(ga.init(jax.random.PRNGKey(1), 8), genomes, fit, div)
  b = ga.tell(ga.init(jax.random.PRNGKey(2), 8), genomes, fit, ~div)  # other state, flags
  types, params = jnp.asarray(layout.param_types()), evolution.EvolutionParams(0.2, 0.5)
  want = evolution.next_population(k, genomes, fit, types, params)
  # Compiled, noise may be fused otherwise than op by op (1 ulp): compared compiled alike.
  jitted = jax.jit(lambda k, g, f: evolution.next_population(k, g, f, types, params))(
    k, genomes, fit
  )
  for state in (a, b):
    np.testing.assert_array_equal(ga.ask(k, state)[0], want)
    children, asked = jax.jit(ga.ask)(k, state)
    np.testing.assert_array_equal(children, jitted)
    jax.tree.map(np.testing.assert_array_equal, asked, state)
  np.testing.assert_array_equal(want[0], genomes[3])  # elitism 1: the fittest (4.0), unchanged


def test_champion_is_the_best_non_diverged_and_keeps_its_lane_on_ties():
  g = jnp.arange(12.0).reshape(4, 3)
  c = champion.init(g)
  assert c.fitness == -jnp.inf and c.lane == 0
  all_diverged = champion.update(c, g, jnp.zeros(4), jnp.ones(4, bool))
  assert all_diverged.fitness == -jnp.inf  # a diverged robot is never the champion
  c = champion.update(c, g, jnp.array([1.0, 5.0, 3.0, 9.0]), jnp.array([0, 0, 0, 1], bool))
  assert (float(c.fitness), int(c.lane)) == (5.0, 1)
  np.testing.assert_array_equal(c.genome, g[1])
  same = champion.update(c, g[::-1], jnp.array([5.0, 0, 0, 0]), jnp.zeros(4, bool))
  assert int(same.lane) == 1 and np.array_equal(same.genome, g[1])  # equal is not better


if __name__ == '__main__':  # records PINNED of this host's class (on a commit whose bits are true)
  import sys
  import tempfile
  from pathlib import Path

  out = {}
  for name in sys.argv[1:] or RUNS:
    with tempfile.TemporaryDirectory() as d:
      out[name] = digests(name, Path(d))
    print(name, json.dumps(out[name]), flush=True)
  print(f'PINNED[{study_pieces.host_cpu()!r}] =', json.dumps(out, indent=1))
