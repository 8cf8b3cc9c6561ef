"""Tests of mjxevo.config: every key validated with a one-line error naming it, and the
rules of a safe resume (which keys may change)."""

import dataclasses
import hashlib
import json
import math
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjxevo import cli, config
from mjxevo.config import ConfigError

DEFAULT = config.Config()
LEAVES = {k: v for k, v in config.flatten(DEFAULT).items() if k != 'experiment'}
POP = DEFAULT.evolution.population
EXPERIMENTS = ('bumps', 'flat', 'hexapod', 'universal')
CONTROLLERS = ('hand', 'modular', 'nonmodular', 'pair')
STRATEGY_FILES = ('cma_es', 'openes', 'paper', 'pgpe', 'snes')

# ---------------------------------------------------------------------------- bad values
# Written from the documented ranges, not from validate()'s code, so the two check each other.


def nonpositive():
  return st.one_of(
    st.just(0.0), st.just(0), st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)
  )


def negative():
  return st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False)


def ints_outside(lo, hi):
  return st.one_of(st.integers(max_value=lo - 1), st.integers(min_value=hi + 1))


def other_text(*allowed):
  return st.text(max_size=12).filter(lambda s: s not in allowed)


def floats_outside(lo, hi, lo_ok=False, hi_ok=False):
  """Finite floats outside the interval (lo, hi), with its ends bad unless *_ok."""
  below = st.floats(max_value=lo, exclude_max=lo_ok, allow_nan=False, allow_infinity=False)
  above = st.floats(min_value=hi, exclude_min=hi_ok, allow_nan=False, allow_infinity=False)
  return st.one_of(below, above)


NAMES = st.text(min_size=1, max_size=4)
BAD_RANGE = {
  'robot.legs': st.one_of(ints_outside(4, 12), st.sampled_from([5, 7, 9, 11])),
  'robot.hip': other_text('hinge', 'universal'),
  **{
    f'robot.{k}': nonpositive()
    for k in (
      'body_length',
      'body_width',
      'body_height',
      'body_mass',
      'leg_length',
      'leg_radius',
      'leg_mass',
      'servo_kv',
      'torque_limit',
      'max_speed',
      'friction',
    )
  },
  'robot.tilt_deg': floats_outside(0, 90),
  'robot.pitch_range_deg': floats_outside(0, 90, hi_ok=True),
  'robot.roll_range_deg': floats_outside(0, 90, hi_ok=True),
  'robot.hand_kp': negative(),
  'robot.joint_damping': negative(),
  'robot.armature': negative(),
  'robot.foot': other_text('capsule', 'sphere'),
  'terrain.kind': other_text('flat', 'bumps'),
  **{
    f'terrain.{k}': nonpositive()
    for k in ('bump_first', 'bump_spacing', 'bump_height', 'bump_width')
  },
  'terrain.bump_count': ints_outside(0, 50),
  'terrain.contacts_per_leg': ints_outside(1, 16),
  'sim.backend': other_text('mjx', 'mujoco', 'warp'),
  'sim.dt': floats_outside(0, 0.05, hi_ok=True),
  'sim.episode_s': st.one_of(nonpositive(), st.floats(10_001, 1e12)),  # > 10^6 steps
  'sim.solver': other_text('newton', 'cg'),
  'sim.iterations': ints_outside(1, 1000),
  'sim.ls_iterations': ints_outside(1, 1000),
  'sim.integrator': other_text('euler', 'implicitfast'),
  'sim.cone': other_text('pyramidal', 'elliptic'),
  'sim.linesearch': other_text('exact', 'mjx'),
  'sim.linsolve': other_text('elimination', 'cholesky'),
  'sim.broadphase': other_text('walls', 'mjx'),
  'sim.fitness': other_text('final', 'max'),
  'sim.diverge_speed': nonpositive(),
  'sim.diverge_height': nonpositive(),
  'sim.unroll': ints_outside(1, 1000),
  'sim.threads': ints_outside(0, 4096),
  'sim.deterministic': other_text('auto', 'on', 'off'),
  'controller.kind': other_text('modular', 'nonmodular', 'hand', 'pair'),
  # True is a valid value with the default kind (a pair's half); only other types are bad
  'controller.paired': st.nothing(),
  'controller.hidden_per_output': ints_outside(1, 64),
  'controller.hand_period': nonpositive(),
  'controller.hand_pattern': st.just(''),
  'controller.input_scale': st.sampled_from(['', 'unit', 'Range', 'radians']),
  'evolution.population': ints_outside(2, 10**6),
  'evolution.generations': ints_outside(1, 10**7),
  'evolution.tournament': ints_outside(1, POP),
  'evolution.sigma': negative(),
  'evolution.mutation_prob': floats_outside(0, 1, lo_ok=True, hi_ok=True),
  'evolution.init_weight': negative(),
  'evolution.elitism': ints_outside(0, POP - 1),
  'evolution.strategy': other_text(*config.STRATEGIES),
  'evolution.lr': nonpositive(),
  'run.seeds': st.one_of(
    st.just([]),
    st.lists(st.integers(max_value=-1), min_size=1, max_size=3),
    st.lists(st.integers(min_value=2**31), min_size=1, max_size=3),
    st.integers(0, 9).map(lambda s: [s, s]),
  ),
  'run.generations_per_call': ints_outside(1, 10**5),
  'run.progress': st.sampled_from([0, 1, 'yes', 'true']),
  'run.tensorboard': st.sampled_from([0, 1, 'no']),
  'run.log_every': ints_outside(1, 10**7),
  'run.checkpoint_every': ints_outside(1, 10**7),
  'run.keep_checkpoints': ints_outside(1, 1000),
  'run.resume': st.sampled_from([0, 1, 'yes', None]),
  'run.devices': other_text('one', 'all'),
  'run.shard': other_text('seeds', 'population'),
  # must divide the 1 seed × 200 robots of the default config
  'run.eval_chunks': st.one_of(ints_outside(0, 10**6), st.sampled_from([3, 7, 400, 999_999])),
  'run.distributed': other_text('auto', 'on', 'off'),
  'run.coordinator': st.one_of(
    st.sampled_from(
      [
        'localhost',
        'node:',
        ':1234',
        'node:0',
        'node:65536',
        'node:http',
        'a b:12',
        'http://node:12',
        'node:12:34',
      ]
    ),
    st.text(min_size=1, max_size=12).filter(lambda s: ':' not in s),
  ),
  'run.num_processes': ints_outside(0, config.MAX_PROCESSES),
  'run.process_id': ints_outside(-1, config.MAX_PROCESSES - 1),
  'cell_system.name': st.just(''),
  'cell_system.cells': st.one_of(st.just(['LF', '']), st.lists(st.integers(), min_size=1)),
  'cell_system.legs': st.one_of(st.just(['']), st.lists(st.floats(), min_size=1)),
  'cell_system.arrows': st.one_of(
    st.dictionaries(NAMES, st.integers(), min_size=1),
    st.lists(st.integers(), min_size=1),
    st.just([['lateral']]),
    st.just({'': ['LF']}),
  ),
  'cell_system.patterns': st.one_of(
    st.dictionaries(NAMES, st.lists(st.text(), min_size=1), min_size=1),
    st.dictionaries(NAMES, st.just([0.0, math.nan]), min_size=1),
    st.just({'trot': [0.0, True]}),
    st.just([1, 2]),
  ),
}


def wrong_type(default):
  """Values of another type than the key's: never acceptable, whatever the range."""
  junk = st.one_of(
    st.lists(st.integers(), max_size=2), st.dictionaries(NAMES, st.integers(), max_size=2)
  )
  if isinstance(default, bool):
    return st.one_of(st.integers(), st.floats(), st.text(), junk)
  if isinstance(default, int):
    return st.one_of(
      st.text(),
      st.booleans(),
      junk,
      st.floats().filter(lambda x: not (math.isfinite(x) and x.is_integer())),
    )
  if isinstance(default, float):
    return st.one_of(
      st.text(), st.booleans(), junk, st.sampled_from([math.nan, math.inf, -math.inf, 10**400])
    )
  if isinstance(default, str):
    return st.one_of(st.integers(), st.floats(), st.booleans(), junk)
  return st.one_of(st.floats(), st.booleans(), st.text(min_size=1))  # lists of names etc.


def nested(key: str, value) -> dict:
  section, name = key.split('.')
  return {section: {name: value}}


def assert_one_line_naming(err: ConfigError, key: str):
  msg = str(err)
  assert '\n' not in msg and msg.strip() == msg and len(msg) < 400, msg
  assert key in msg, (key, msg)


def test_every_key_has_bad_values():
  """A key added to the config without range checks here fails this test first."""
  assert set(BAD_RANGE) == set(LEAVES)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_bad_value_is_refused_with_one_line_naming_the_key(data):
  key = data.draw(st.sampled_from(sorted(LEAVES)))
  value = data.draw(st.one_of(BAD_RANGE[key], wrong_type(LEAVES[key])))
  with pytest.raises(ConfigError) as e:
    config.from_dict(nested(key, value))
  assert_one_line_naming(e.value, key)


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_random_unknown_key_is_refused(data):
  where = data.draw(st.sampled_from([None, *config._SECTIONS]))
  taken = set(config._SECTIONS) | set(config._SHORTHANDS) | {'experiment', 'preset', 'hydra'}
  if where is not None:
    taken = {f.name for f in dataclasses.fields(config._SECTIONS[where])}
  name = data.draw(
    st.text('abcdefghijklmnopqrstuvwxyz_0123456789', min_size=1, max_size=10).filter(
      lambda s: s not in taken
    )
  )
  raw = {name: 1} if where is None else {where: {name: 1}}
  with pytest.raises(ConfigError) as e:
    config.from_dict(raw)
  full = name if where is None else f'{where}.{name}'
  assert_one_line_naming(e.value, full)
  assert 'unknown key' in str(e.value)


@settings(max_examples=100, deadline=None)
@given(st.one_of(st.integers(), st.text(), st.lists(st.integers()), st.floats()))
def test_a_section_that_is_not_a_mapping_is_refused(value):
  for section in ('robot', 'sim', 'run'):
    with pytest.raises(ConfigError) as e:
      config.from_dict({section: value})
    assert_one_line_naming(e.value, section)


def test_directly_built_config_gets_the_same_checks():
  bad = DEFAULT.replace(evolution=dataclasses.replace(DEFAULT.evolution, population='8'))
  with pytest.raises(ConfigError, match='evolution.population'):
    config.validate(bad)
  bad = DEFAULT.replace(sim=dataclasses.replace(DEFAULT.sim, dt=math.nan))
  with pytest.raises(ConfigError, match='sim.dt'):
    config.validate(bad)


def test_long_values_are_shortened_in_messages():
  with pytest.raises(ConfigError) as e:
    config.from_dict({'robot': {'hip': 'x' * 500}})
  assert len(str(e.value)) < 150 and '...' in str(e.value)


# ---------------------------------------------------------------------------- good values


def test_round_trip_and_shorthands():
  cfg = config.from_dict(
    {
      'seeds': [3, 1],
      'generations': 7,
      'population': 6,
      'resume': True,
      'run': {'checkpoint_every': 4, 'keep_checkpoints': 2},
    }
  )
  assert cfg.run.seeds == (3, 1) and cfg.evolution.generations == 7
  assert cfg.evolution.population == 6 and cfg.run.resume is True
  assert (cfg.run.checkpoint_every, cfg.run.keep_checkpoints) == (4, 2)
  assert config.from_dict(cfg.to_dict()) == cfg
  assert config.from_dict(None) == DEFAULT
  # an integral float is an integer (YAML/CLI `population=8.0`), and an int is a float
  assert config.from_dict({'population': 8.0}).evolution.population == 8
  assert config.from_dict({'sim': {'episode_s': 1}}).sim.episode_s == 1.0


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 500), st.integers(1, 50), st.integers(1, 20), st.booleans())
def test_valid_values_pass(population, generations, per_call, resume):
  cfg = config.from_dict(
    {
      'population': population,
      'generations': generations,
      'resume': resume,
      'run': {'generations_per_call': per_call},
    }
  )
  assert cfg.evolution.population == population and cfg.run.resume is resume


def test_from_dict_records_the_experiment_and_compose_applies_it():
  """from_dict reads plain data (a run folder's config.yaml keeps its experiment's values):
  ``experiment`` is the name recorded; the group's file is applied by compose."""
  named = config.from_dict({'experiment': 'bumps'})
  assert named.experiment == 'bumps' and named.terrain == DEFAULT.terrain
  composed = cli.compose(['experiment=bumps'])
  assert composed.experiment == 'bumps' and composed.terrain.kind == 'bumps'
  assert config.from_dict(composed.to_dict()) == composed


def test_config_yaml_composes_to_the_dataclass_defaults():
  """configs/ (Hydra) and the frozen defaults agree field for field."""
  assert cli.compose([]) == DEFAULT
  assert cli.compose(['resume=true']).run.resume is True


# The results hashes of these compositions, recorded when every YAML file restated every
# default (before the schema, issue 20): the files now hold only what differs, and compose
# to the same configs.
COMPOSED = [
  *(
    f'experiment={e} preset=paper controller={c} evolution=paper'
    for e in EXPERIMENTS
    for c in CONTROLLERS
  ),
  *(
    f'experiment=flat preset={p} controller=modular evolution={v}'
    for p in ('paper', 'quick')
    for v in STRATEGY_FILES
  ),
]
COMPOSED_DIGEST = 'b537d0ce9438bcde'


def test_every_shipped_combination_composes_to_the_configs_recorded_before_the_schema():
  from hydra import compose, initialize_config_dir

  hashes = {}
  with initialize_config_dir(config_dir=cli.configs_dir(), version_base=None):
    for combo in dict.fromkeys(COMPOSED):
      hashes[combo] = cli.to_config(compose('config', overrides=combo.split())).results_hash()
  digest = hashlib.sha256(json.dumps(hashes, sort_keys=True).encode()).hexdigest()[:16]
  assert digest == COMPOSED_DIGEST, hashes


def test_shipped_files_hold_only_what_differs_from_the_defaults():
  """A key at its default in a group file restates the schema; only the cell systems' files
  are whole systems (the quadruped's is CellSystemConfig's default)."""
  defaults = {
    k: v for k, v in DEFAULT.to_dict().items() if isinstance(v, dict) and k != 'cell_system'
  }
  root = Path(cli.configs_dir())
  for path in sorted(root.glob('*/*.yaml')):
    doc = yaml.safe_load(path.read_text()) or {}
    if path.parent.name in defaults:
      sections = {path.parent.name: doc}
    elif path.parent.name in ('experiment', 'preset'):
      sections = {k: v for k, v in doc.items() if k in defaults}
    else:
      continue
    for section, values in sections.items():
      same = sorted(k for k, v in values.items() if config._plain(v) == defaults[section][k])
      assert not same, (path.relative_to(root), section, same)


def test_the_gait_analysis_names_the_cell_systems_patterns():
  """configs/cell_system/ is the one statement of the shipped gait patterns; the analysis
  adds only their front-rear mirror images (tests/test_gait.py)."""
  from mjxevo.analysis import gait_patterns

  for table, system in (
    (gait_patterns.QUADRUPED_PATTERNS, 'quadruped'),
    (gait_patterns.HEXAPOD_PATTERNS, 'hexapod'),
  ):
    shipped = dict(config.stock_cell_system(system).patterns)
    assert {k: v for k, v in table.items() if k in shipped} == shipped
    assert all(k.endswith('-reverse') for k in set(table) - set(shipped))
  assert config.CellSystemConfig() == config.stock_cell_system('quadruped')


def test_cli_bad_override_is_one_line_exit_2(capsys, monkeypatch, tmp_path):
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  for args, key in (
    (['population=0'], 'evolution.population'),
    (['run.checkpoint_every=0'], 'run.checkpoint_every'),
    (['resume=maybe'], 'resume'),
    (['sim.solver=simplex'], 'sim.solver'),
  ):
    with pytest.raises(SystemExit) as e:
      cli.main(['train', f'hydra.run.dir={tmp_path}/run', *args])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2
    assert err.count('\n') == 0 and err.startswith('mjxevo: error:') and key in err, err
    assert 'Traceback' not in err


def test_cli_cell_system_that_does_not_fit_the_robot(capsys, monkeypatch, tmp_path):
  """Checked by symmetry.from_config in make_experiment, before the simulator is built."""
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  with pytest.raises(SystemExit) as e:
    cli.main(
      [
        'train',
        f'hydra.run.dir={tmp_path}/run',
        'cell_system.legs=[LF,RF,LR,XX]',
        'run.progress=false',
      ]
    )
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0 and 'does not fit the robot' in err, err


def test_cli_unwritable_output_folder(capsys, monkeypatch, tmp_path):
  """As root, permissions do not stop a write; a path through a file does."""
  monkeypatch.setattr(sys, 'argv', ['mjxevo'])
  (tmp_path / 'file').write_text('x')
  with pytest.raises(SystemExit) as e:
    cli.main(['train', f'hydra.run.dir={tmp_path}/file/run'])
  err = capsys.readouterr().err.strip()
  assert e.value.code == 2 and err.count('\n') == 0 and 'cannot create run folder' in err, err


# ---------------------------------------------------------------------------- resume rules


def _perturbed(value):
  if isinstance(value, bool):
    return not value
  if isinstance(value, (int, float)):
    return value * 2 + 1
  if isinstance(value, str):
    return value + 'x'
  return (*value, value[0])


def test_resume_conflicts_name_exactly_the_changed_key():
  for key, value in LEAVES.items():
    section, name = key.split('.')
    changed = DEFAULT.replace(
      **{section: dataclasses.replace(getattr(DEFAULT, section), **{name: _perturbed(value)})}
    )
    conflicts = config.resume_conflicts(DEFAULT, changed)
    if key in config.RESUME_FREE:
      assert conflicts == [] and changed.resume_hash() == DEFAULT.resume_hash(), key
    else:
      assert conflicts == [key] and changed.resume_hash() != DEFAULT.resume_hash(), key


def test_resume_free_keys_are_the_documented_ones():
  assert config.RESUME_FREE == {
    'run.progress',
    'run.tensorboard',
    'run.log_every',
    'run.checkpoint_every',
    'run.keep_checkpoints',
    'run.resume',
    'evolution.generations',
    'run.distributed',
    'run.coordinator',
    'run.num_processes',
    'run.process_id',
  }
  # results_hash (used by analysis) keeps its meaning: of run, only the seeds count
  cfg = DEFAULT.replace(
    run=dataclasses.replace(DEFAULT.run, checkpoint_every=3, resume=True, generations_per_call=4)
  )
  assert cfg.results_hash() == DEFAULT.results_hash()
  # where the processes of a distributed run are changes neither hash
  cfg = DEFAULT.replace(
    run=dataclasses.replace(
      DEFAULT.run, distributed='on', coordinator='node001:1234', num_processes=4, process_id=3
    )
  )
  assert cfg.results_hash() == DEFAULT.results_hash()
  assert cfg.resume_hash() == DEFAULT.resume_hash()
