"""The rules a Config must keep: :func:`validate`, which :func:`mjxevo.config.from_dict` runs
on every Config it builds (and which a Config built in code can be passed to).

First every field's type and its own allowed values, as the schema (mjxevo/config.py) states
them; then what one field cannot say alone (a range that depends on another key, a rule
between keys), checked by the section's own function below. Types are checked by the
converters of config_parse.py, so that a Config built in code is held to what YAML is.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import fields
from typing import Any, Literal, get_args, get_origin, get_type_hints

from mjxevo import fitness
from mjxevo.config import (
  _SECTIONS,
  MAX_PROCESSES,
  PAIR,
  CellSystemConfig,
  Config,
  EvolutionConfig,
  Range,
  RunConfig,
  SimConfig,
  allowed,
  short_repr,
)
from mjxevo.config_parse import _NAME, _coerce, _pairs, _phases, _seeds, _str_tuple
from mjxevo.errors import ConfigError

# ---------------------------------------------------------------------------- validation


_HOST_PORT = re.compile(r'(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})')


def check_coordinator(key: str, value: str):
  """'' or host:port (an IPv6 host in brackets), the port 1..65535."""
  m = _HOST_PORT.fullmatch(value)
  if value and not (m and 1 <= int(m.group(2)) <= 65535):
    raise ConfigError(
      f'{key}={short_repr(value)}: expected host:port, e.g. node001:12345 (port 1..65535)'
    )


def _check(ok: bool, key: str, value: Any, allowed: str):
  if not ok:
    raise ConfigError(f'{key}={short_repr(value)}: {allowed}')


def _check_types(cfg: Config):
  """A Config built in code (not by from_dict) gets the same type checks as one from YAML."""
  _check(
    isinstance(cfg.experiment, str) and bool(_NAME.fullmatch(cfg.experiment)),
    'experiment',
    cfg.experiment,
    "expected a name (letters, digits, '_', '-', '.')",
  )
  for name, cls in _SECTIONS.items():
    section = getattr(cfg, name)
    if not isinstance(section, cls):
      raise ConfigError(f'{name}={short_repr(section)}: expected a {cls.__name__}')
    default = cls()
    for f in fields(cls):
      value, ref = getattr(section, f.name), getattr(default, f.name)
      if isinstance(ref, tuple):
        _check(isinstance(value, tuple), f'{name}.{f.name}', value, 'expected a tuple')
      elif isinstance(ref, float):
        _check(
          isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
          f'{name}.{f.name}',
          value,
          'expected a finite number',
        )
      else:
        _coerce(f'{name}.{f.name}', value, ref)
        _check(
          type(value) is type(ref), f'{name}.{f.name}', value, f'expected a {type(ref).__name__}'
        )


@functools.cache
def _schema(cls) -> tuple[tuple[str, tuple | None, Range | None, bool, str], ...]:
  """(name, Literal choices or None, Range or None, integer, note) of each field of ``cls``."""
  hints = get_type_hints(cls)
  return tuple(
    (
      f.name,
      get_args(hints[f.name]) if get_origin(hints[f.name]) is Literal else None,
      f.metadata.get('range'),
      hints[f.name] is int,
      f.metadata.get('note', ''),
    )
    for f in fields(cls)
  )


def _check_fields(name: str, section):
  """Every field's own allowed values, as its annotation and metadata state them."""
  for key, options, interval, integer, note in _schema(type(section)):
    value, tail = getattr(section, key), f' {note}' if note else ''
    if options is not None:
      _check(value in options, f'{name}.{key}', value, allowed(type(section), key) + tail)
    if interval is not None:
      _check(value in interval, f'{name}.{key}', value, interval.describe(integer) + tail)


def _check_sim(s: SimConfig):
  _check(s.episode_s >= s.dt, 'sim.episode_s', s.episode_s, f'must be >= sim.dt ({s.dt})')
  _check(s.steps <= 1_000_000, 'sim.episode_s', s.episode_s, 'at most 10^6 steps')
  try:  # a registry users extend (fitness.register, module:Class): no Literal
    fitness.get(s.fitness)
  except ValueError as e:
    raise ConfigError(str(e)) from None
  if s.backend == 'mjx' and s.linesearch == 'exact':  # its cost is piecewise quadratic only so
    for key, value, needs in (('solver', s.solver, 'newton'), ('cone', s.cone, 'pyramidal')):
      _check(
        value == needs,
        f'sim.{key}',
        value,
        f"sim.linesearch=exact needs '{needs}' (or set sim.linesearch=mjx)",
      )


def _check_controller(cfg: Config):
  c, s, u = cfg.controller, cfg.sim, cfg.run
  _check(
    not c.paired or c.kind in PAIR,
    'controller.paired',
    c.paired,
    f'marks a run ({", ".join(PAIR)}) of a batch of several; it is not set by hand',
  )
  _check(
    bool(c.hand_pattern),
    'controller.hand_pattern',
    c.hand_pattern,
    'expected the name of a pattern of the cell system',
  )
  if c.kind != 'pair':
    return
  # batch.expand: both controllers as one batch (train.make_step)
  _check(
    s.backend == 'mjx',
    'sim.backend',
    s.backend,
    "controller=pair evaluates both populations in one MJX batch: needs 'mjx' (train "
    'the two controllers one after the other on CPU MuJoCo)',
  )
  _check(
    u.devices == 'one', 'run.devices', u.devices, "controller=pair runs on one device: needs 'one'"
  )
  _check(
    u.eval_chunks in (0, 1) or u.eval_chunks % 2 == 0,
    'run.eval_chunks',
    u.eval_chunks,
    'controller=pair cuts each of its two runs into half of the chunks: needs 0, 1 or '
    'an even number',
  )


def _check_evolution(e: EvolutionConfig):
  _check(
    1 <= e.tournament <= e.population,
    'evolution.tournament',
    e.tournament,
    f'allowed: 1..population ({e.population})',
  )
  _check(
    0 <= e.elitism < e.population,
    'evolution.elitism',
    e.elitism,
    f'allowed: 0..population-1 ({e.population - 1})',
  )
  _check(
    e.strategy == 'paper' or e.sigma > 0,
    'evolution.sigma',
    e.sigma,
    f'evolution.strategy={e.strategy} needs an initial search std > 0',
  )
  _check(
    e.strategy not in ('openes', 'pgpe') or e.population % 2 == 0,
    'evolution.population',
    e.population,
    f'evolution.strategy={e.strategy} draws antithetic pairs: must be even',
  )


def _check_run(u: RunConfig, population: int):
  robots = len(u.seeds) * population
  _check(
    u.eval_chunks == 0 or robots % u.eval_chunks == 0,
    'run.eval_chunks',
    u.eval_chunks,
    f'must divide the {len(u.seeds)} × {population} = {robots} robots of a generation',
  )
  _check(
    u.shard != 'population' or u.eval_chunks == 0 or population % u.eval_chunks == 0,
    'run.eval_chunks',
    u.eval_chunks,
    f'with run.shard=population must divide evolution.population ({population})',
  )
  check_coordinator('run.coordinator', u.coordinator)
  top = u.num_processes - 1 if u.num_processes else MAX_PROCESSES - 1
  _check(
    -1 <= u.process_id <= top,
    'run.process_id',
    u.process_id,
    f'allowed: -1 (from the environment) or 0..{top}'
    + (f' (run.num_processes={u.num_processes})' if u.num_processes else ''),
  )
  _seeds(list(u.seeds))


def _check_cell_system(cs: CellSystemConfig):
  """The shapes of its fields; its structure and its fit to the robot are
  symmetry.from_config's."""
  _check(bool(cs.name), 'cell_system.name', cs.name, 'expected a name')
  _str_tuple('cell_system.cells', cs.cells)
  _str_tuple('cell_system.legs', cs.legs)
  for k, v in _pairs('cell_system.arrows', cs.arrows, 'arrow type → source cells'):
    _str_tuple(f'cell_system.arrows.{k}', v)
  for k, v in _pairs('cell_system.patterns', cs.patterns, 'pattern → phases'):
    _phases(f'cell_system.patterns.{k}', v)


def validate(cfg: Config) -> Config:
  """Raises ConfigError for the first invalid value; returns cfg unchanged otherwise.

  First every field's type and its own allowed values (the schema), then the rules between
  keys, section by section. The cell system's structure and its fit to the robot are
  checked by ``symmetry.from_config`` (it needs the robot's leg names), which
  ``make_experiment`` calls before anything is compiled.
  """
  _check_types(cfg)
  for name in _SECTIONS:
    _check_fields(name, getattr(cfg, name))
  _check_sim(cfg.sim)
  _check_controller(cfg)
  _check_evolution(cfg.evolution)
  _check_run(cfg.run, cfg.evolution.population)
  _check_cell_system(cfg.cell_system)
  return cfg
