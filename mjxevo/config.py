"""Frozen configuration: the single source of truth inside the package.

Hydra (``configs/``) is used only at the command line; its output is converted here by
:func:`from_dict`, validated at once, and never reaches jitted code. Every user mistake
raises :class:`ConfigError` with one line naming the key, the value and what is allowed.

Defaults follow §4.1 of the paper (population 200, tournament 2, σ = 0.2, p = 0.5,
500 generations, 60 s episodes at 0.01 s); robot dimensions are ours (the paper gives
none) and are documented in README.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from mjxevo import fitness


class ConfigError(ValueError):
  """A user's configuration mistake; its message is one line meant for the user."""


# ---------------------------------------------------------------------------- sections


# sim.linsolve (sim/solver.spd_solve): Gauss–Jordan elimination one column per update, or
# by blocks of 2–4 columns (one fused GPU kernel per block); 'cholesky' is jax.scipy's;
# 'auto' (sim/mjx_rollout.solvers) is block4 on a GPU and elimination elsewhere.
LINSOLVES = ('auto', 'elimination', 'block2', 'block3', 'block4', 'cholesky')


@dataclass(frozen=True)
class RobotConfig:
  """The table robot of §3.1 (Figure 3); sizes in metres, masses in kg."""

  legs: int = 4  # 4 (quadruped) or 6 (hexapod, §4.4): rows of two legs along the body
  hip: str = 'hinge'  # 'hinge' (tilted, full rotation, §3.1) or 'universal' (§4.5)
  body_length: float = 1.0
  body_width: float = 0.6
  body_height: float = 0.1
  body_mass: float = 4.0
  leg_length: float = 0.45
  leg_radius: float = 0.04
  leg_mass: float = 0.25
  tilt_deg: float = 22.5  # hinge axis tilted sideways from vertical: the leg traces a cone
  pitch_range_deg: float = 30.0  # universal hip: forward-backward limit, ± (§4.5)
  roll_range_deg: float = 45.0  # universal hip: sideways, vertical to outward (§4.5)
  servo_kv: float = 8.0  # velocity-servo gain, N·m·s/rad
  torque_limit: float = 12.0  # N·m
  max_speed: float = 6.283185307179586  # rad/s: the networks' output range is ±max_speed
  hand_kp: float = 10.0  # 1/s: the hand-designed angle servo, ω + kp·wrap(θ* − θ)
  joint_damping: float = 0.05
  armature: float = 0.01
  friction: float = 1.0
  # 'capsule': the leg capsule touches the floor (two contacts per leg, one at each end);
  # 'sphere': a sphere of the leg's radius at its tip touches the floor and the capsule
  # only the bumps (one floor contact per leg, benchmarks/NOTES.md §1).
  foot: str = 'capsule'


@dataclass(frozen=True)
class TerrainConfig:
  """Flat ground, or the concentric square bumps of §4.3 (Figure 7)."""

  kind: str = 'flat'  # 'flat' | 'bumps'
  bump_first: float = 10.0  # distance of the first bump from the centre, m
  bump_spacing: float = 5.0
  bump_count: int = 5
  bump_height: float = 0.1
  bump_width: float = 0.2
  # Contact slots MJX keeps on the bumps (the deepest; it has no broad phase of its own):
  # contacts_per_leg × legs + 8 for the body. 2: 16 for the quadruped, which never had more
  # than 7 contacts within margin at once in 60 s episodes of hand-designed and random
  # controllers (sim/walls.py measurements, benchmarks/NOTES.md §2e); each slot is 4
  # pyramidal rows of every Newton iteration. Runs saved before the key used 6.
  contacts_per_leg: int = 2


@dataclass(frozen=True)
class SimConfig:
  """Physics and episode settings (§4.1: one minute at 0.01 s)."""

  backend: str = 'mjx'  # 'mjx' (JAX: GPU or CPU) | 'mujoco' (CPU MuJoCo, mujoco.batch)
  dt: float = 0.01
  episode_s: float = 60.0
  solver: str = 'newton'  # 'newton' | 'cg'
  iterations: int = 4
  ls_iterations: int = 4  # benchmarks/NOTES.md §2b: 8 ran 4 trips that changed nothing
  # benchmarks/NOTES.md §2c: 'exact' (sim/solver.py) steps 3× as fast on the GPU as 'mjx'
  # (MJX's own zoom search, ls_iterations trips); linsolve applies to 'exact' only.
  linesearch: str = 'exact'  # 'exact' | 'mjx'
  linsolve: str = 'auto'  # LINSOLVES; 'auto': block4 on a GPU, elimination on a CPU (NOTES §2e)
  # Which wall segments (§4.3 bumps) are collided: 'walls' picks each geom's few by arithmetic
  # (sim/walls.py), 'mjx' MJX's sort over all of them; the same contacts, flat ground unaffected.
  broadphase: str = 'walls'  # 'walls' | 'mjx'
  integrator: str = 'implicitfast'  # 'euler' | 'implicitfast'
  cone: str = 'pyramidal'
  # A name of fitness.FITNESSES: 'final' (the Chebyshev distance at the end), 'max' (its
  # maximum over the episode), or one a user registered (fitness.register).
  fitness: str = 'final'
  diverge_speed: float = 100.0  # |qvel| beyond this (or NaN/inf) marks a robot diverged
  diverge_height: float = 10.0  # |z| of the body beyond this marks it diverged
  unroll: int = 1  # lax.scan unroll of the step loop (speed only)
  threads: int = 0  # backend=mujoco: worker threads (0: all cores)

  @property
  def steps(self) -> int:
    return int(round(self.episode_s / self.dt))


@dataclass(frozen=True)
class ControllerConfig:
  """§3.2–3.4: hand-designed trot, non-modular and modular networks."""

  kind: str = 'modular'  # 'modular' | 'nonmodular' | 'hand' | 'pair' (PAIR as a batch: batch.py)
  hidden_per_output: int = 2  # Figure 5: each output reads its own two hidden units
  hand_period: float = 1.5  # s, hand-designed gait period (§3.2), calibrated: README
  hand_pattern: str = 'trot'  # a named phase pattern of the cell system (see symmetry.py)
  # How a limited joint's angle enters the network (§3.3 leaves the units open): 'range'
  # maps its range onto the hinge's chart (−π, π]; 'raw' feeds radians. Hinges: no effect.
  input_scale: str = 'raw'
  # True in the configs of the runs of a batch of several (batch.py; first the pair's two
  # halves, whence the name, kept so that earlier runs keep their results hashes), never set
  # by hand: their robots were evaluated in one batch with the others', so a run alone would
  # not continue its numbers, and it resumes only with its batch.
  paired: bool = False


# evolution.strategy: the paper's GA (§4.1, strategies/paper_ga.py) or an evosax strategy
# on the same genomes (strategies/evosax.py).
STRATEGIES = ('paper', 'openes', 'snes', 'cma_es', 'pgpe')


@dataclass(frozen=True)
class EvolutionConfig:
  """§4.1, and the strategy that evolves the genomes."""

  population: int = 200
  generations: int = 500
  tournament: int = 2
  # The GA's mutation σ; an evosax strategy's initial search std (OpenES keeps it fixed).
  sigma: float = 0.2
  mutation_prob: float = 0.5
  init_weight: float = 2.0  # weights uniform in [−init_weight, init_weight]; biases 0, slopes 1
  elitism: int = 1
  strategy: str = 'paper'  # STRATEGIES; configs/evolution/<name>.yaml
  lr: float = 0.01  # openes: Adam's learning rate of the mean; pgpe: ClipUp's; others: unused


@dataclass(frozen=True)
class RunConfig:
  """What to run, how to report and checkpoint it; nothing here changes results but the
  seeds (and, in the last bits, generations_per_call and eval_chunks: see
  Config.resume_hash)."""

  seeds: tuple[int, ...] = (0,)
  generations_per_call: int = 1  # generations scanned inside one compiled call
  progress: bool = True
  tensorboard: bool = False
  log_every: int = 1  # without the progress bar: a log line every this many generations
  checkpoint_every: int = 10  # generations between checkpoints (at call boundaries), and the last
  keep_checkpoints: int = 3  # the newest this many checkpoints are kept
  resume: bool = False  # continue the run in the run folder from its newest checkpoint
  devices: str = 'one'  # 'one' | 'all': shard the runs over every device (distributed.py)
  shard: str = 'seeds'  # with devices=all: split whole populations ('seeds') or robots
  # Evaluate a generation's seeds × population robots in this many equal chunks, one after
  # another on each device (k/n each on n devices): bounds device memory, and the same k
  # evaluates every robot alike on any device count dividing it, to the bit on the CPU with
  # single-threaded Eigen (train.evaluate_population; README, Scaling out). 0: one per device.
  eval_chunks: int = 0
  # Several processes (hosts) as one run, JAX's multi-controller runtime (distributed.py).
  # 'auto': when a coordinator is given (here or MJXEVO_COORDINATOR) or under an srun step
  # of several tasks; 'on': always (JAX finds the cluster: SLURM, Open MPI, ...); 'off': never.
  distributed: str = 'auto'
  coordinator: str = ''  # host:port of process 0's coordinator ('': MJXEVO_COORDINATOR)
  num_processes: int = 0  # 0: MJXEVO_NUM_PROCESSES, else the cluster's task count
  process_id: int = -1  # -1: MJXEVO_PROCESS_ID, else the cluster's task rank


@dataclass(frozen=True)
class CellSystemConfig:
  """A coupled cell system as data (§2.2, eq. 1, Figure 2); see mjxevo.symmetry."""

  name: str = 'quadruped'
  cells: tuple[str, ...] = ('LF', 'RF', 'LR', 'RR')
  # arrow type → for each cell (in `cells` order) the cell whose state is that argument of F
  arrows: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('lateral', ('RF', 'LF', 'RR', 'LR')),
    ('longitudinal', ('LR', 'RR', 'LF', 'RF')),
    ('diagonal', ('RR', 'LR', 'RF', 'LF')),
  )
  legs: tuple[str, ...] = ('LF', 'RF', 'LR', 'RR')  # the leg each cell controls
  # named gaits: pattern → phase of each cell in fractions of a period (Table 1)
  patterns: tuple[tuple[str, tuple[float, ...]], ...] = (
    ('pronk', (0.0, 0.0, 0.0, 0.0)),
    ('pace', (0.0, 0.5, 0.0, 0.5)),
    ('bound', (0.0, 0.0, 0.5, 0.5)),
    ('trot', (0.0, 0.5, 0.5, 0.0)),
  )


@dataclass(frozen=True)
class Config:
  experiment: str = 'flat'
  robot: RobotConfig = field(default_factory=RobotConfig)
  terrain: TerrainConfig = field(default_factory=TerrainConfig)
  sim: SimConfig = field(default_factory=SimConfig)
  controller: ControllerConfig = field(default_factory=ControllerConfig)
  evolution: EvolutionConfig = field(default_factory=EvolutionConfig)
  run: RunConfig = field(default_factory=RunConfig)
  cell_system: CellSystemConfig = field(default_factory=CellSystemConfig)

  def replace(self, **kw) -> 'Config':
    return dataclasses.replace(self, **kw)

  def to_dict(self) -> dict[str, Any]:
    return _plain(dataclasses.asdict(self))

  def results_hash(self) -> str:
    """Hash of everything that changes results (all but `run`, except the seeds)."""
    d = self.to_dict()
    d['run'] = {'seeds': d['run']['seeds']}
    for key, default in HASHED_UNLESS_DEFAULT.items():
      section, name = key.split('.')
      if d[section][name] == default:
        del d[section][name]
    return _hash(d)

  def resume_hash(self) -> str:
    """Hash of everything a resumed run must share with the run it continues.

    That is :meth:`results_hash` less ``evolution.generations`` (a finished run may be
    extended) plus ``run.generations_per_call``, which changes the compiled program: the
    arithmetic is the same, but XLA may fuse and order a scan of 2 generations unlike a scan
    of 1, so the last bits of the metrics could differ.
    """
    return _hash(
      {
        k: v
        for k, v in flatten(self).items()
        if k not in RESUME_FREE
        and not (k in HASHED_UNLESS_DEFAULT and v == HASHED_UNLESS_DEFAULT[k])
      }
    )


# controller=pair: Figure 6 compares these two on the same robot; the alias trains them as
# one batch (batch.expand), so they run as one job.
PAIR = ('modular', 'nonmodular')


# Keys added after runs had been recorded, with their defaults: at the default a key is left
# out of both hashes, so a run of the paper's GA keeps the hashes it had before evosax
# strategies existed (tests/test_strategies.py pins them); any other value enters them, so a
# run folder of one strategy never resumes, nor re-evaluates, as another's.
HASHED_UNLESS_DEFAULT = {'evolution.strategy': 'paper', 'evolution.lr': 0.01}

# Keys a resumed run may change: they alter what is reported, or how long the run goes on,
# never the numbers of a generation (see Config.resume_hash).
#
# Where the processes of a distributed run are (run.distributed, coordinator, num_processes,
# process_id) is free too: a run checkpointed on one cluster may resume on another. Like
# the device count under run.devices=all, the process count sets the mesh, which can move
# the last float32 bits (tests/test_distributed.py), not what is computed.
RESUME_FREE = frozenset(
  {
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
)


def _hash(d) -> str:
  return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def flatten(cfg: Config) -> dict[str, Any]:
  """{'robot.legs': 4, …, 'run.seeds': [0]}: every setting under its dotted key."""
  out = {'experiment': cfg.experiment}
  for name, section in cfg.to_dict().items():
    if isinstance(section, dict):
      out.update({f'{name}.{k}': v for k, v in section.items()})
  return out


def resume_conflicts(saved: Config, new: Config) -> list[str]:
  """Dotted keys, sorted, whose change would make ``new`` not continue ``saved``."""
  a, b = flatten(saved), flatten(new)
  return sorted(k for k in a.keys() | b.keys() if k not in RESUME_FREE and a.get(k) != b.get(k))


_SECTIONS = {
  'robot': RobotConfig,
  'terrain': TerrainConfig,
  'sim': SimConfig,
  'controller': ControllerConfig,
  'evolution': EvolutionConfig,
  'run': RunConfig,
  'cell_system': CellSystemConfig,
}

# Top-level shorthands of the command line: `seeds=[0,1] generations=100 population=64`,
# `resume=true`. When set (not null) they replace the section's value.
_SHORTHANDS = {
  'seeds': ('run', 'seeds'),
  'generations': ('evolution', 'generations'),
  'population': ('evolution', 'population'),
  'resume': ('run', 'resume'),
}

# ---------------------------------------------------------------------------- conversion


def _plain(x):
  if isinstance(x, (list, tuple)):
    return [_plain(v) for v in x]
  if isinstance(x, dict):
    return {k: _plain(v) for k, v in x.items()}
  return x


def short_repr(value: Any, limit: int = 60) -> str:
  """repr of a user's value, on one line and short enough to read in an error."""
  text = repr(value)
  return text if len(text) <= limit else text[: limit - 3] + '...'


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


def from_dict(raw: Mapping[str, Any] | None) -> Config:
  """Builds and validates a Config from plain (YAML/Hydra) data."""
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
  cfg = Config(experiment=experiment, **kw)
  validate(cfg)
  return cfg


_NAME = re.compile(r'[A-Za-z0-9_.-]{1,64}')

# ---------------------------------------------------------------------------- validation


MAX_PROCESSES = 100_000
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


def _positive(section, obj, names):
  for n in names:
    v = getattr(obj, n)
    _check(v > 0, f'{section}.{n}', v, 'must be > 0')


def _in_range(key, value, lo, hi):
  _check(lo <= value <= hi, key, value, f'allowed: {lo}..{hi}')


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


def validate(cfg: Config) -> Config:
  """Raises ConfigError for the first invalid value; returns cfg unchanged otherwise.

  The cell system's structure and its fit to the robot are checked by
  ``symmetry.from_config`` (it needs the robot's leg names), which ``make_experiment``
  calls before anything is compiled.
  """
  _check_types(cfg)
  r, t, s, c, e, u = cfg.robot, cfg.terrain, cfg.sim, cfg.controller, cfg.evolution, cfg.run
  _check(
    r.legs >= 4 and r.legs % 2 == 0 and r.legs <= 12,
    'robot.legs',
    r.legs,
    'allowed: an even number from 4 to 12 (rows of two legs)',
  )
  _check(r.hip in ('hinge', 'universal'), 'robot.hip', r.hip, "allowed: 'hinge', 'universal'")
  _check(r.foot in ('capsule', 'sphere'), 'robot.foot', r.foot, "allowed: 'capsule', 'sphere'")
  _positive(
    'robot',
    r,
    [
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
    ],
  )
  _check(0 < r.tilt_deg < 90, 'robot.tilt_deg', r.tilt_deg, 'allowed: 0 < tilt_deg < 90')
  _check(
    0 < r.pitch_range_deg <= 90, 'robot.pitch_range_deg', r.pitch_range_deg, 'allowed: (0, 90]'
  )
  _check(0 < r.roll_range_deg <= 90, 'robot.roll_range_deg', r.roll_range_deg, 'allowed: (0, 90]')
  for n in ('hand_kp', 'joint_damping', 'armature'):
    _check(getattr(r, n) >= 0, f'robot.{n}', getattr(r, n), 'must be >= 0')
  _check(t.kind in ('flat', 'bumps'), 'terrain.kind', t.kind, "allowed: 'flat', 'bumps'")
  _positive('terrain', t, ['bump_first', 'bump_spacing', 'bump_height', 'bump_width'])
  _in_range('terrain.bump_count', t.bump_count, 0, 50)
  _in_range('terrain.contacts_per_leg', t.contacts_per_leg, 1, 16)
  _check(0 < s.dt <= 0.05, 'sim.dt', s.dt, 'allowed: 0 < dt <= 0.05')
  _check(s.episode_s >= s.dt, 'sim.episode_s', s.episode_s, f'must be >= sim.dt ({s.dt})')
  _check(s.steps <= 1_000_000, 'sim.episode_s', s.episode_s, 'at most 10^6 steps')
  _check(s.solver in ('newton', 'cg'), 'sim.solver', s.solver, "allowed: 'newton', 'cg'")
  _in_range('sim.iterations', s.iterations, 1, 1000)
  _in_range('sim.ls_iterations', s.ls_iterations, 1, 1000)
  _check(
    s.linesearch in ('exact', 'mjx'), 'sim.linesearch', s.linesearch, "allowed: 'exact', 'mjx'"
  )
  _check(
    s.linsolve in LINSOLVES,
    'sim.linsolve',
    s.linsolve,
    'allowed: ' + ', '.join(map(repr, LINSOLVES)),
  )
  _check(
    s.broadphase in ('walls', 'mjx'), 'sim.broadphase', s.broadphase, "allowed: 'walls', 'mjx'"
  )
  _check(
    s.integrator in ('euler', 'implicitfast'),
    'sim.integrator',
    s.integrator,
    "allowed: 'euler', 'implicitfast'",
  )
  _check(
    s.cone in ('pyramidal', 'elliptic'), 'sim.cone', s.cone, "allowed: 'pyramidal', 'elliptic'"
  )
  _check(
    s.fitness in fitness.FITNESSES,
    'sim.fitness',
    s.fitness,
    'allowed: ' + ', '.join(map(repr, fitness.FITNESSES)),
  )
  if s.backend == 'mjx' and s.linesearch == 'exact':  # its cost is piecewise quadratic only so
    _check(
      s.solver == 'newton',
      'sim.solver',
      s.solver,
      "sim.linesearch=exact needs 'newton' (or set sim.linesearch=mjx)",
    )
    _check(
      s.cone == 'pyramidal',
      'sim.cone',
      s.cone,
      "sim.linesearch=exact needs 'pyramidal' (or set sim.linesearch=mjx)",
    )
  _check(s.backend in ('mjx', 'mujoco'), 'sim.backend', s.backend, "allowed: 'mjx', 'mujoco'")
  _in_range('sim.unroll', s.unroll, 1, 1000)
  _check(0 <= s.threads <= 4096, 'sim.threads', s.threads, 'allowed: 0..4096 (0: all cores)')
  _positive('sim', s, ['diverge_speed', 'diverge_height'])
  _check(
    c.kind in ('modular', 'nonmodular', 'hand', 'pair'),
    'controller.kind',
    c.kind,
    "allowed: 'modular', 'nonmodular', 'hand', 'pair'",
  )
  _check(
    not c.paired or c.kind in PAIR,
    'controller.paired',
    c.paired,
    f'marks a run ({", ".join(PAIR)}) of a batch of several; it is not set by hand',
  )
  if c.kind == 'pair':  # batch.expand: both controllers as one batch (train.make_step)
    _check(
      s.backend == 'mjx',
      'sim.backend',
      s.backend,
      "controller=pair evaluates both populations in one MJX batch: needs 'mjx' (train "
      'the two controllers one after the other on CPU MuJoCo)',
    )
    _check(
      u.devices == 'one',
      'run.devices',
      u.devices,
      "controller=pair runs on one device: needs 'one'",
    )
    _check(
      u.eval_chunks in (0, 1) or u.eval_chunks % 2 == 0,
      'run.eval_chunks',
      u.eval_chunks,
      'controller=pair cuts each of its two runs into half of the chunks: needs 0, 1 or '
      'an even number',
    )
  _in_range('controller.hidden_per_output', c.hidden_per_output, 1, 64)
  _check(
    c.input_scale in ('range', 'raw'),
    'controller.input_scale',
    c.input_scale,
    "allowed: 'range', 'raw'",
  )
  _check(c.hand_period > 0, 'controller.hand_period', c.hand_period, 'must be > 0')
  _check(
    bool(c.hand_pattern),
    'controller.hand_pattern',
    c.hand_pattern,
    'expected the name of a pattern of the cell system',
  )
  _check(2 <= e.population <= 1_000_000, 'evolution.population', e.population, 'allowed: 2..10^6')
  _check(
    1 <= e.generations <= 10_000_000, 'evolution.generations', e.generations, 'allowed: 1..10^7'
  )
  _check(
    1 <= e.tournament <= e.population,
    'evolution.tournament',
    e.tournament,
    f'allowed: 1..population ({e.population})',
  )
  _check(e.sigma >= 0, 'evolution.sigma', e.sigma, 'must be >= 0')
  _check(0 <= e.mutation_prob <= 1, 'evolution.mutation_prob', e.mutation_prob, 'allowed: [0, 1]')
  _check(e.init_weight >= 0, 'evolution.init_weight', e.init_weight, 'must be >= 0')
  _check(
    0 <= e.elitism < e.population,
    'evolution.elitism',
    e.elitism,
    f'allowed: 0..population-1 ({e.population - 1})',
  )
  _check(
    e.strategy in STRATEGIES,
    'evolution.strategy',
    e.strategy,
    f'allowed: {", ".join(map(repr, STRATEGIES))} (evolution=NAME: one with its settings)',
  )
  _check(e.lr > 0, 'evolution.lr', e.lr, 'must be > 0')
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
  _in_range('run.generations_per_call', u.generations_per_call, 1, 100_000)
  _in_range('run.log_every', u.log_every, 1, 10_000_000)
  _in_range('run.checkpoint_every', u.checkpoint_every, 1, 10_000_000)
  _in_range('run.keep_checkpoints', u.keep_checkpoints, 1, 1000)
  _check(u.devices in ('one', 'all'), 'run.devices', u.devices, "allowed: 'one', 'all'")
  _check(u.shard in ('seeds', 'population'), 'run.shard', u.shard, "allowed: 'seeds', 'population'")
  _in_range('run.eval_chunks', u.eval_chunks, 0, 1_000_000)
  robots = len(u.seeds) * e.population
  _check(
    u.eval_chunks == 0 or robots % u.eval_chunks == 0,
    'run.eval_chunks',
    u.eval_chunks,
    f'must divide the {len(u.seeds)} × {e.population} = {robots} robots of a generation',
  )
  _check(
    u.shard != 'population' or u.eval_chunks == 0 or e.population % u.eval_chunks == 0,
    'run.eval_chunks',
    u.eval_chunks,
    f'with run.shard=population must divide evolution.population ({e.population})',
  )
  _check(
    u.distributed in ('auto', 'on', 'off'),
    'run.distributed',
    u.distributed,
    "allowed: 'auto', 'on', 'off'",
  )
  check_coordinator('run.coordinator', u.coordinator)
  _in_range('run.num_processes', u.num_processes, 0, MAX_PROCESSES)
  top = u.num_processes - 1 if u.num_processes else MAX_PROCESSES - 1
  _check(
    -1 <= u.process_id <= top,
    'run.process_id',
    u.process_id,
    f'allowed: -1 (from the environment) or 0..{top}'
    + (f' (run.num_processes={u.num_processes})' if u.num_processes else ''),
  )
  _seeds(list(u.seeds))
  cs = cfg.cell_system
  _check(bool(cs.name), 'cell_system.name', cs.name, 'expected a name')
  _str_tuple('cell_system.cells', cs.cells)
  _str_tuple('cell_system.legs', cs.legs)
  for k, v in _pairs('cell_system.arrows', cs.arrows, 'arrow type → source cells'):
    _str_tuple(f'cell_system.arrows.{k}', v)
  for k, v in _pairs('cell_system.patterns', cs.patterns, 'pattern → phases'):
    _phases(f'cell_system.patterns.{k}', v)
  return cfg
