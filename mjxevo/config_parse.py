"""Plain data → Config: the conversion behind :func:`mjxevo.config.from_dict`.

A composed Hydra config, a run folder's config.yaml or a dict of sections and shorthands
becomes a :class:`~mjxevo.config.Config` (:func:`parse`); each value is converted to its
field's type or rejected with a one-line :class:`ConfigError`. ``from_dict`` validates the
result at once (config_check.py). The shipped cell systems (configs/cell_system/) are read
here too, by the same converters: they are CellSystemConfig's defaults.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from mjxevo.config import (
  _SECTIONS,
  _SHORTHANDS,
  CellSystemConfig,
  Config,
  RunConfig,
  short_repr,
)
from mjxevo.errors import ConfigError

# ---------------------------------------------------------------------------- conversion


def _keys(names) -> str:
  return ', '.join(sorted(str(n) for n in names))


def _coerce(key: str, value: Any, default: Any) -> Any:
  """Converts `value` to the type of `default`, or raises a one-line ConfigError."""
  if isinstance(default, bool):
    if isinstance(value, bool):
      return value
    raise ConfigError(f'{key}={short_repr(value)}: expected true or false')
  if isinstance(default, int):
    if isinstance(value, bool) or not isinstance(value, int):
      if isinstance(value, float) and value.is_integer():
        return int(value)
      raise ConfigError(f'{key}={short_repr(value)}: expected an integer')
    return value
  if isinstance(default, float):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      raise ConfigError(f'{key}={short_repr(value)}: expected a number')
    try:
      value = float(value)
    except OverflowError:  # an int beyond float range
      raise ConfigError(f'{key}={short_repr(value)}: expected a finite number') from None
    if not math.isfinite(value):
      raise ConfigError(f'{key}={short_repr(value)}: expected a finite number')
    return value
  if isinstance(default, str):
    if not isinstance(value, str):
      raise ConfigError(f'{key}={short_repr(value)}: expected a string')
    return value
  return value  # tuples: checked by the section's own parser


def _section(cls, key: str, raw: Any):
  if raw is None:
    return cls()
  if isinstance(raw, cls):
    return raw
  if not isinstance(raw, Mapping):
    raise ConfigError(f'{key}={short_repr(raw)}: expected a mapping of settings')
  names = {f.name for f in fields(cls)}
  unknown = sorted(str(k) for k in set(raw) - names)
  if unknown:
    raise ConfigError(f'{key}.{unknown[0]}: unknown key; allowed: {_keys(names)}')
  default = cls()
  kw = {}
  for f in fields(cls):
    if f.name not in raw:
      continue
    full = f'{key}.{f.name}'
    kw[f.name] = _coerce(full, raw[f.name], getattr(default, f.name))
  if cls is RunConfig and 'seeds' in kw:
    kw['seeds'] = _seeds(raw['seeds'])
  if cls is CellSystemConfig:
    kw = _cell_system_fields(kw, raw)
  return cls(**kw)


def _seeds(raw) -> tuple[int, ...]:
  if isinstance(raw, int) and not isinstance(raw, bool):
    raw = [raw]
  if not isinstance(raw, (list, tuple)) or not raw:
    raise ConfigError(
      f'run.seeds={short_repr(raw)}: expected a non-empty list of integers, e.g. [0,1,2]'
    )
  out = []
  for s in raw:
    if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**31:
      raise ConfigError(
        f'run.seeds={short_repr(list(raw))}: each seed must be an integer in [0, 2^31)'
      )
    out.append(s)
  if len(set(out)) != len(out):
    raise ConfigError(f'run.seeds={short_repr(list(raw))}: seeds must be distinct')
  if len(out) > 100_000:
    raise ConfigError(f'run.seeds: {len(out)} seeds; at most 100000')
  return tuple(out)


def _str_tuple(key, raw) -> tuple[str, ...]:
  if not isinstance(raw, (list, tuple)) or not all(isinstance(v, str) and v for v in raw):
    raise ConfigError(f'{key}={short_repr(raw)}: expected a list of names')
  return tuple(raw)


def _pairs(key, raw, what: str) -> list[tuple[str, Any]]:
  """A mapping name → value, given as a mapping or as a list of [name, value] pairs."""
  if isinstance(raw, Mapping):
    raw = list(raw.items())
  if not isinstance(raw, (list, tuple)) or not all(
    isinstance(p, (list, tuple)) and len(p) == 2 for p in raw
  ):
    raise ConfigError(f'{key}={short_repr(raw)}: expected a mapping {what}')
  for name, _ in raw:  # a name is printed in keys and errors: one printable word
    if not isinstance(name, str) or not name or not name.isprintable() or name != name.strip():
      raise ConfigError(f'{key}: {short_repr(name)} is not a name; expected a mapping {what}')
  return list(raw)


def _phases(key, v) -> tuple[float, ...]:
  if not isinstance(v, (list, tuple)) or not all(
    isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
  ):
    raise ConfigError(f'{key}={short_repr(v)}: expected a list of phases (fractions of a period)')
  try:
    out = tuple(float(x) for x in v)
  except OverflowError:
    out = (math.inf,)
  if not all(math.isfinite(x) for x in out):
    raise ConfigError(f'{key}={short_repr(v)}: phases must be finite numbers')
  return out


def _cell_system_fields(kw, raw):
  if 'cells' in raw:
    kw['cells'] = _str_tuple('cell_system.cells', raw['cells'])
    # A user's own system (a new file in configs/cell_system/) inherits nothing of the
    # quadruped's: cells name their legs unless `legs` says otherwise, there are no
    # patterns unless given, and missing arrows are reported by symmetry.from_config.
    kw.setdefault('legs', kw['cells'])
    kw.setdefault('patterns', ())
    kw.setdefault('arrows', ())
  if 'legs' in raw:
    kw['legs'] = _str_tuple('cell_system.legs', raw['legs'])
  if 'arrows' in raw:
    arrows = _pairs('cell_system.arrows', raw['arrows'], 'arrow type → source cells')
    kw['arrows'] = tuple((k, _str_tuple(f'cell_system.arrows.{k}', v)) for k, v in arrows)
  if 'patterns' in raw:
    pats = _pairs('cell_system.patterns', raw['patterns'], 'pattern → phases')
    kw['patterns'] = tuple((k, _phases(f'cell_system.patterns.{k}', v)) for k, v in pats)
  return kw


def parse(raw: Mapping[str, Any] | None) -> Config:
  """The Config of plain data (see :func:`mjxevo.config.from_dict`), its values converted
  but not yet validated: ``from_dict`` passes it to ``config_check.validate`` at once."""
  if raw is not None and not isinstance(raw, Mapping):
    raise ConfigError(f'config={short_repr(raw)}: expected a mapping of settings')
  raw = dict(raw or {})
  raw.pop('hydra', None)
  allowed = {'experiment', 'preset', *_SHORTHANDS, *_SECTIONS}
  unknown = sorted(str(k) for k in set(raw) - allowed)
  if unknown:
    raise ConfigError(f'{unknown[0]}: unknown key; allowed: {_keys(allowed)}')
  preset = raw.pop('preset', None)
  if preset is not None and not isinstance(preset, str):
    raise ConfigError(f'preset={short_repr(preset)}: expected a preset name')
  for short, (section, key) in _SHORTHANDS.items():
    value = raw.pop(short, None)
    if value is not None:
      sec = raw.get(section)
      if sec is not None and not isinstance(sec, Mapping):
        raise ConfigError(f'{section}={short_repr(sec)}: expected a mapping of settings')
      raw[section] = {**(sec or {}), key: value}
  experiment = raw.pop('experiment', 'flat')
  if not isinstance(experiment, str) or not _NAME.fullmatch(experiment):
    raise ConfigError(
      f"experiment={short_repr(experiment)}: expected a name (letters, digits, '_', '-', '.')"
    )
  kw = {k: _section(cls, k, raw.get(k)) for k, cls in _SECTIONS.items()}
  return Config(experiment=experiment, **kw)


_NAME = re.compile(r'[A-Za-z0-9_.-]{1,64}')

# ---------------------------------------------------------------------------- stock files


def configs_dir() -> Path:
  """The repository's configs/ in a checkout (editable install), else the packaged copy."""
  here = Path(__file__).resolve().parent
  repo = here.parent / 'configs'
  return repo if (repo / 'config.yaml').is_file() else here / 'configs'


@functools.cache
def stock_cell_system(name: str) -> CellSystemConfig:
  """configs/cell_system/<name>.yaml, the shipped system ``name``: the one statement of its
  cells, arrows, legs and gait patterns, read by CellSystemConfig's defaults and the gait
  analysis (analysis/gait.py)."""
  import yaml

  raw = yaml.safe_load((configs_dir() / 'cell_system' / f'{name}.yaml').read_text())
  kw = _cell_system_fields({'name': _coerce('cell_system.name', raw['name'], '')}, raw)
  missing = {f.name for f in fields(CellSystemConfig)} - set(kw)
  if missing:  # our file, not the user's: its fields would default to this very file
    raise ValueError(f'configs/cell_system/{name}.yaml lacks {", ".join(sorted(missing))}')
  return CellSystemConfig(**kw)
