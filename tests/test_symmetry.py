"""Coupled cell systems as data (§2.2, eq. 1, Figure 2, Table 1; §4.4): groups, phase
tables and the one-line errors of malformed systems. Plain numpy: no MJX here."""

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjxevo import cli, config, symmetry, usage
from mjxevo.config import ConfigError
from mjxevo.robots.table import leg_names

CONFIGS = Path(cli.configs_dir())
E4 = (0, 1, 2, 3)
RHO = (1, 0, 3, 2)  # (1 2)(3 4): left ↔ right
TAU = (2, 3, 0, 1)  # (1 3)(2 4): front ↔ rear
SWAP6 = (1, 0, 3, 2, 5, 4)  # hexapod: left ↔ right columns
CYCLE6 = (2, 3, 4, 5, 0, 1)  # hexapod: every row to the next one behind, rear to front
REFLECT6 = (4, 5, 2, 3, 0, 1)  # hexapod: front ↔ rear (not a symmetry: next ↔ previous)


def raw_system(name):
  return yaml.safe_load((CONFIGS / 'cell_system' / f'{name}.yaml').read_text())


def system_config(raw) -> config.CellSystemConfig:
  return config.from_dict({'cell_system': raw}).cell_system


def load(name, legs=None):
  return symmetry.from_config(system_config(raw_system(name)), legs)


@pytest.fixture(scope='module')
def quad():
  return load('quadruped', leg_names(4))


@pytest.fixture(scope='module')
def hexa():
  return load('hexapod', leg_names(6))


def brute_force_group(system):
  return sorted(g for g in itertools.permutations(range(system.n_cells)) if system.is_symmetry(g))


# ---------------------------------------------------------------------------- groups


def test_quadruped_group_is_e_rho_tau_taurho(quad):
  tau_rho = symmetry.compose(TAU, RHO)
  assert tau_rho == (3, 2, 1, 0)  # (1 4)(2 3)
  assert set(quad.symmetry_group()) == {E4, RHO, TAU, tau_rho}
  assert quad.symmetry_group()[0] == E4
  assert [symmetry.cycle_notation(g) for g in (RHO, TAU, tau_rho)] == [
    '(1 2)(3 4)',
    '(1 3)(2 4)',
    '(1 4)(2 3)',
  ]
  # §2.2: ρ and τ are involutions that commute: the Klein four-group.
  assert symmetry.order(RHO) == symmetry.order(TAU) == 2
  assert symmetry.compose(RHO, TAU) == tau_rho


def test_quadruped_generators_are_the_lateral_and_longitudinal_maps(quad):
  assert quad.generators() == (('lateral', RHO), ('longitudinal', TAU))
  assert quad.arrow_map('diagonal') == symmetry.compose(TAU, RHO)


def test_hexapod_group_is_z2_times_z3(hexa):
  group = hexa.symmetry_group()
  assert len(group) == 6
  cycle_back = symmetry.inverse(CYCLE6)
  assert cycle_back == (4, 5, 0, 1, 2, 3)
  assert {SWAP6, CYCLE6, cycle_back} <= set(group)
  assert REFLECT6 not in group
  assert set(group) == symmetry.closure([SWAP6, CYCLE6], 6)
  assert sorted(symmetry.order(g) for g in group) == [1, 2, 3, 3, 6, 6]  # Z6 ≅ Z2 × Z3
  assert all(symmetry.compose(a, b) == symmetry.compose(b, a) for a in group for b in group)
  assert hexa.generators() == (('lateral', SWAP6), ('next', CYCLE6))


def test_each_hexapod_module_reads_all_six_legs(hexa):
  perm = hexa.input_permutation()
  assert perm.shape == (6, 6)
  assert all(sorted(row) == list(range(6)) for row in perm.tolist())
  assert perm[0].tolist() == [0, 1, 2, 3, 4, 5]  # the first module reads legs in plain order


@pytest.mark.parametrize('seed', range(20))
def test_group_search_matches_brute_force_on_random_systems(seed):
  rng = np.random.default_rng(seed)
  n, k = int(rng.integers(2, 7)), int(rng.integers(1, 4))
  cells = [f'c{i}' for i in range(n)]
  # Random maps (not permutations) for half of the types, so in-degrees vary too.
  arrows = {
    f't{j}': [cells[int(v)] for v in (rng.permutation(n) if j % 2 else rng.integers(0, n, n))]
    for j in range(k)
  }
  s = symmetry.from_config(
    config.CellSystemConfig(
      'random', tuple(cells), tuple((t, tuple(v)) for t, v in arrows.items()), tuple(cells), ()
    )
  )
  assert sorted(s.symmetry_group()) == brute_force_group(s)


def test_group_search_matches_brute_force_on_shipped_systems(quad, hexa):
  assert sorted(quad.symmetry_group()) == brute_force_group(quad)
  assert sorted(hexa.symmetry_group()) == brute_force_group(hexa)


# ---------------------------------------------------------------------------- Table 1


def test_table1_is_reproduced(quad):
  assert symmetry.table1(quad) == {
    (0.0, 0.0): 'pronk',
    (0.5, 0.0): 'pace',
    (0.0, 0.5): 'bound',
    (0.5, 0.5): 'trot',
  }


def test_bound_follows_from_the_papers_derivation():
  # §2.2: ρ with θ = 0 gives x2 = x1, x4 = x3; τ with θ = T/2 then x3(t) = x1(t + T/2).
  only_rho = symmetry.implied_phases(4, [(RHO, 0.0)])
  assert only_rho[:2].tolist() == [0.0, 0.0] and np.isnan(only_rho[2:]).all()
  assert symmetry.implied_phases(4, [(RHO, 0.0), (TAU, 0.5)]).tolist() == [0, 0, 0.5, 0.5]


def test_contradictory_shifts_have_no_pattern():
  # τρ is determined by ρ and τ: with both at T/2 it must carry 0, not T/2.
  assert (
    symmetry.implied_phases(4, [(RHO, 0.5), (TAU, 0.5), (symmetry.compose(TAU, RHO), 0.5)]) is None
  )
  # An involution cannot carry a third of a period: x = ρ²x would be x(t + 2T/3).
  assert symmetry.implied_phases(4, [(RHO, 1 / 3)]) is None


def test_hexapod_phase_table_gives_pronk_pace_and_the_four_waves(hexa):
  rows = symmetry.phase_table(hexa)
  got = {r.shifts: r.pattern for r in rows}
  assert got == {
    (0.0, 0.0): 'pronk',
    (0.0, 1 / 3): 'wave',
    (0.0, 2 / 3): 'wave-reverse',
    (0.5, 0.0): 'pace',
    (0.5, 1 / 3): 'wave-antiphase',
    (0.5, 2 / 3): 'wave-antiphase-reverse',
  }
  wave = next(r for r in rows if r.pattern == 'wave')
  np.testing.assert_allclose(wave.phases, [0, 0, 1 / 3, 1 / 3, 2 / 3, 2 / 3])
  # The hand-designed tripod (§4.4) is no pattern of this group: 3 · T/2 ≢ 0.
  assert 'tripod' not in got.values() and 'tripod' in dict(hexa.patterns)


def test_phase_table_agrees_with_the_gait_analysis_names(quad, hexa):
  from mjxevo.analysis import gait_patterns

  for system, table in (
    (quad, gait_patterns.QUADRUPED_PATTERNS),
    (hexa, gait_patterns.HEXAPOD_PATTERNS),
  ):
    for row in symmetry.phase_table(system):
      np.testing.assert_allclose(
        symmetry.circular_distance(row.phases, table[row.pattern]), 0, atol=1e-9
      )


def test_match_pattern_ignores_a_common_shift(quad):
  assert symmetry.match_pattern(quad, [0.25, 0.75, 0.75, 0.25]) == 'trot'
  assert symmetry.match_pattern(quad, [0.1, 0.1, 0.6, 0.6]) == 'bound'
  assert symmetry.match_pattern(quad, [0.0, 0.25, 0.5, 0.5]) is None


def test_phase_table_refuses_a_non_symmetry(quad):
  with pytest.raises(ValueError, match='not a symmetry'):
    symmetry.phase_table(quad, [('bad', (1, 2, 3, 0))])


def test_format_table_writes_shifts_as_fractions_of_t(quad):
  text = symmetry.format_table(quad)
  assert text.splitlines()[3].startswith('θ[lateral]=T/2, θ[longitudinal]=T/2: trot')


def test_describe_names_the_group_and_its_generators(hexa):
  lines = symmetry.describe(hexa).splitlines()
  assert lines[1] == (
    'symmetry group, order 6: e, (1 2)(3 4)(5 6), (1 3 5)(2 4 6), '
    '(1 4 5 2 3 6), (1 5 3)(2 6 4), (1 6 3 2 5 4)'
  )
  assert lines[2] == 'generators: lateral = (LF RF)(LM RM)(LR RR), next = (LF LM LR)(RF RM RR)'
  assert len(lines) == 3 + 6


# ---------------------------------------------------------------------------- user systems


def test_a_user_system_in_a_config_file_is_selected_by_name(tmp_path):
  # The quadruped with its cells listed in another order: the same system, relabelled.
  (tmp_path / 'cell_system').mkdir()
  (tmp_path / 'cell_system' / 'mine.yaml').write_text(
    'name: mine\ncells: [RR, LR, RF, LF]\n'
    'arrows:\n  lateral: [LR, RR, LF, RF]\n  longitudinal: [RF, LF, RR, LR]\n'
    '  diagonal: [LF, RF, LR, RR]\n'
    'legs: [RR, LR, RF, LF]\npatterns:\n  trot: [0.0, 0.5, 0.5, 0.0]\n'
    '  pace: [0.0, 0.5, 0.0, 0.5]\n  bound: [0.0, 0.0, 0.5, 0.5]\n'
    '  pronk: [0, 0, 0, 0]\n'
  )
  cfg = cli.compose([f'hydra.searchpath=[file://{tmp_path}]', 'cell_system=mine'])
  s = symmetry.from_config(cfg.cell_system, leg_names(4))
  assert s.name == 'mine' and s.cells == ('RR', 'LR', 'RF', 'LF')
  assert s.leg_order(leg_names(4)).tolist() == [3, 2, 1, 0]
  assert len(s.symmetry_group()) == 4
  assert sorted(symmetry.table1(s).values()) == ['bound', 'pace', 'pronk', 'trot']


# ---------------------------------------------------------------------------- malformed


def broken(**change):
  raw = raw_system('quadruped')
  raw.update(change)
  return raw


MALFORMED = {
  'arrow to a missing cell': (
    broken(
      arrows={
        'lateral': ['RF', 'LF', 'RR', 'LX'],
        'longitudinal': ['LR', 'RR', 'LF', 'RF'],
        'diagonal': ['RR', 'LR', 'RF', 'LF'],
      }
    ),
    "arrow 'lateral' into cell 'RR' comes from 'LX', which is not a cell",
  ),
  'missing arrow into a cell': (
    broken(
      arrows={
        'lateral': ['RF', 'LF', 'RR'],
        'longitudinal': ['LR', 'RR', 'LF', 'RF'],
        'diagonal': ['RR', 'LR', 'RF', 'LF'],
      }
    ),
    "arrow type 'lateral' gives 3 sources for 4 cells",
  ),
  'no arrow types': (broken(arrows={}), 'has no arrow types'),
  'leg without a cell': (
    broken(
      cells=['LF', 'RF', 'LR'],
      legs=['LF', 'RF', 'LR'],
      arrows={'lateral': ['RF', 'LF', 'LR']},
      patterns={},
    ),
    'does not fit the robot (no cell for leg RR)',
  ),
  'cell without a leg': (broken(legs=['LF', 'RF', 'LR']), 'assigns 3 legs'),
  'system for another robot': (
    raw_system('hexapod'),
    'does not fit the robot (the robot has no leg LM, RM)',
  ),
  'two cells on one leg': (broken(legs=['LF', 'RF', 'LR', 'LF']), "two cells control leg 'LF'"),
  'repeated cell': (broken(cells=['LF', 'RF', 'LR', 'LF']), "cell names repeat: 'LF'"),
  'one cell': (
    broken(cells=['LF'], legs=['LF'], arrows={'self': ['LF']}, patterns={}),
    'needs at least two cells',
  ),
  'pattern of the wrong length': (
    broken(patterns={'trot': [0, 0.5, 0.5]}),
    "pattern 'trot' has 3 phases for 4 cells",
  ),
}


@pytest.mark.parametrize('case', list(MALFORMED))
def test_malformed_system_gives_one_line(case):
  raw, expected = MALFORMED[case]
  with pytest.raises(ConfigError) as e:
    # Robot legs of a quadruped, except for the hexapod's system, checked against 4 legs.
    symmetry.from_config(system_config(raw), leg_names(4))
  msg = str(e.value)
  assert expected in msg
  assert '\n' not in msg and msg.startswith('cell_system ')


def test_repeated_arrow_type_gives_one_line():
  cfg = system_config(raw_system('quadruped'))
  cfg = config.CellSystemConfig(
    cfg.name, cfg.cells, cfg.arrows + cfg.arrows[:1], cfg.legs, cfg.patterns
  )
  with pytest.raises(
    ConfigError,
    match=r"^cell_system 'quadruped': arrow type 'lateral' is "
    r'given twice$',
  ):
    symmetry.from_config(cfg)


def test_unknown_hand_pattern_lists_the_allowed_ones(hexa):
  with pytest.raises(
    ConfigError,
    match=r"^controller.hand_pattern='trot': not a pattern of cell "
    r"system 'hexapod'; allowed: pronk, pace, bound, tripod",
  ):
    hexa.pattern('trot')


def test_a_mismatched_system_stops_the_cli_with_one_line(capsys):
  with pytest.raises(SystemExit) as e:
    cli.main(['eval', 'experiment=flat', 'robot=hexapod', 'controller=hand'])
  assert e.value.code == usage.EXIT_USER
  err = capsys.readouterr().err.strip()
  assert err.startswith(
    "mjxevo: error: cell_system 'quadruped' does not fit the robot (no cell for leg LM, RM)"
  )
  assert '\n' not in err


def test_a_user_system_inherits_nothing_from_the_quadruped():
  from mjxevo import config as config_lib

  ring = {
    'name': 'ring',
    'cells': ['LF', 'RF', 'RR', 'LR'],
    'arrows': {'next': ['RF', 'RR', 'LR', 'LF'], 'previous': ['LR', 'LF', 'RF', 'RR']},
  }
  cfg = config_lib.from_dict({'cell_system': ring})
  assert cfg.cell_system.legs == ('LF', 'RF', 'RR', 'LR') and cfg.cell_system.patterns == ()
  system = symmetry.from_config(cfg.cell_system, ('LF', 'RF', 'LR', 'RR'))
  assert len(system.symmetry_group()) == 4  # the rotations of a directed 4-cycle
  no_arrows = config_lib.from_dict({'cell_system': {'name': 'bare', 'cells': ['LF', 'RF']}})
  with pytest.raises(config_lib.ConfigError, match='no arrow types'):
    symmetry.from_config(no_arrows.cell_system)
