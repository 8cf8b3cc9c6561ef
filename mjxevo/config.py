"""Frozen configuration: the single source of truth inside the package.

Hydra (``configs/``) is used only at the command line; its output is converted here by
:func:`from_dict`, validated at once, and never reaches jitted code. Every user mistake
raises :class:`ConfigError` with one line naming the key, the value and what is allowed.

The dataclasses are the schema: each field states its default, and its allowed values once,
as a ``Literal`` type (names) or a :class:`Range` in its metadata (numbers, :func:`setting`);
:func:`validate` reads them (:func:`choices`), and the YAML files of ``configs/`` hold only
what differs from these defaults. What one field cannot say alone (a range that depends on
another key, a rule between keys) is checked by the section's own function below.

Defaults follow §4.1 of the paper (population 200, tournament 2, σ = 0.2, p = 0.5,
500 generations, 60 s episodes at 0.01 s); robot dimensions are ours (the paper gives
none) and are documented in README.md.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, Mapping, get_args, get_origin, get_type_hints

from mjxevo import fitness
from mjxevo.errors import ConfigError

# ---------------------------------------------------------------------------- schema


@dataclass(frozen=True)
class Range:
  """The numbers a setting allows: above ``gt`` (or from ``ge``), below ``lt`` (or up to
  ``le``); an end left None is unbounded."""

  gt: float | None = None
  ge: float | None = None
  lt: float | None = None
  le: float | None = None

  def __contains__(self, v) -> bool:
    return (
      (self.gt is None or v > self.gt)
      and (self.ge is None or v >= self.ge)
      and (self.lt is None or v < self.lt)
      and (self.le is None or v <= self.le)
    )

  def describe(self, integer: bool) -> str:
    """'must be > 0', 'allowed: 1..1000' (integers), 'allowed: (0, 90]'."""
    lo, hi = (
      _num(self.ge if self.gt is None else self.gt),
      _num(self.le if self.lt is None else self.lt),
    )
    if hi is None:
      return f'must be {">=" if self.gt is None else ">"} {lo}'
    if integer and self.gt is None and self.lt is None:
      return f'allowed: {lo}..{hi}'
    return f'allowed: {"[" if self.gt is None else "("}{lo}, {hi}{"]" if self.lt is None else ")"}'


def _num(x) -> str | None:
  if x is None:
    return None
  if isinstance(x, int) and x >= 10_000 and str(x).rstrip('0') == '1':
    return f'10^{len(str(x)) - 1}'
  return f'{x:g}'


POSITIVE = Range(gt=0)
NONNEGATIVE = Range(ge=0)


def setting(default, allowed: Range | None = None, note: str = ''):
  """A field with its allowed numbers; ``note`` follows what is allowed in an error."""
  return field(default=default, metadata={'range': allowed, 'note': note})


def choices(cls, name: str) -> tuple:
  """The values a ``Literal`` field of section ``cls`` allows: choices(SimConfig, 'cone')."""
  hint = get_type_hints(cls)[name]
  if get_origin(hint) is not Literal:
    raise TypeError(f'{cls.__name__}.{name} is not a Literal field')
  return get_args(hint)


def allowed(cls, name: str) -> str:
  """ "allowed: 'a', 'b'": the one-line text of :func:`choices`."""
  return 'allowed: ' + ', '.join(map(repr, choices(cls, name)))


# ---------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class RobotConfig:
  """The table robot of §3.1 (Figure 3); sizes in metres, masses in kg."""

  # 4 (quadruped) or 6 (hexapod, §4.4): rows of two legs along the body
  legs: Literal[4, 6, 8, 10, 12] = setting(4, note='(rows of two legs)')
  hip: Literal['hinge', 'universal'] = 'hinge'  # tilted, full rotation (§3.1); two-axis (§4.5)
  body_length: float = setting(1.0, POSITIVE)
  body_width: float = setting(0.6, POSITIVE)
  body_height: float = setting(0.1, POSITIVE)
  body_mass: float = setting(4.0, POSITIVE)
  leg_length: float = setting(0.45, POSITIVE)
  leg_radius: float = setting(0.04, POSITIVE)
  leg_mass: float = setting(0.25, POSITIVE)
  # hinge axis tilted sideways from vertical: the leg traces a cone
  tilt_deg: float = setting(22.5, Range(gt=0, lt=90))
  # universal hip: forward-backward limit, ± (§4.5)
  pitch_range_deg: float = setting(30.0, Range(gt=0, le=90))
  # universal hip: sideways, vertical to outward (§4.5)
  roll_range_deg: float = setting(45.0, Range(gt=0, le=90))
  servo_kv: float = setting(8.0, POSITIVE)  # velocity-servo gain, N·m·s/rad
  torque_limit: float = setting(12.0, POSITIVE)  # N·m
  # rad/s: the networks' output range is ±max_speed
  max_speed: float = setting(6.283185307179586, POSITIVE)
  # 1/s: the hand-designed angle servo, ω + kp·wrap(θ* − θ)
  hand_kp: float = setting(10.0, NONNEGATIVE)
  joint_damping: float = setting(0.05, NONNEGATIVE)
  armature: float = setting(0.01, NONNEGATIVE)
  friction: float = setting(1.0, POSITIVE)
  # 'capsule': the leg capsule touches the floor (two contacts per leg, one at each end);
  # 'sphere': a sphere of the leg's radius at its tip touches the floor and the capsule
  # only the bumps (one floor contact per leg, benchmarks/NOTES.md §1).
  foot: Literal['capsule', 'sphere'] = 'capsule'


@dataclass(frozen=True)
class TerrainConfig:
  """Flat ground, or the concentric square bumps of §4.3 (Figure 7)."""

  kind: Literal['flat', 'bumps'] = 'flat'
  bump_first: float = setting(10.0, POSITIVE)  # distance of the first bump from the centre, m
  bump_spacing: float = setting(5.0, POSITIVE)
  bump_count: int = setting(5, Range(ge=0, le=50))
  bump_height: float = setting(0.1, POSITIVE)
  bump_width: float = setting(0.2, POSITIVE)
  # Contact slots MJX keeps on the bumps (the deepest; it has no broad phase of its own):
  # contacts_per_leg × legs + 8 for the body. 2: 16 for the quadruped, which never had more
  # than 7 contacts within margin at once in 60 s episodes of hand-designed and random
  # controllers (sim/walls.py measurements, benchmarks/NOTES.md §2e); each slot is 4
  # pyramidal rows of every Newton iteration. Runs saved before the key used 6.
  contacts_per_leg: int = setting(2, Range(ge=1, le=16))


@dataclass(frozen=True)
class SimConfig:
  """Physics and episode settings (§4.1: one minute at 0.01 s)."""

  # JAX (GPU or CPU); CPU MuJoCo (mujoco.batch); MuJoCo Warp (needs warp-lang: sim/mjx_rollout.py)
  backend: Literal['mjx', 'mujoco', 'warp'] = 'mjx'
  dt: float = setting(0.01, Range(gt=0, le=0.05))
  episode_s: float = setting(60.0, POSITIVE)  # and at least dt, at most 10^6 steps
  solver: Literal['newton', 'cg'] = 'newton'
  iterations: int = setting(4, Range(ge=1, le=1000))
  # linesearch=mjx only: a cap, the search stops at its tolerance first; benchmarks/NOTES.md
  # §2b: 8 ran 4 trips that changed nothing
  ls_iterations: int = setting(4, Range(ge=1, le=1000))
  # benchmarks/NOTES.md §2c: 'exact' (sim/solver.py) steps 3× as fast on the GPU as 'mjx'
  # (MJX's own zoom search, ls_iterations trips); linsolve applies to 'exact' only.
  linesearch: Literal['exact', 'mjx'] = 'exact'
  # sim.linsolve (sim/solver.spd_solve): Gauss–Jordan elimination one column per update, or
  # by blocks of 2–4 columns (one fused GPU kernel per block); 'cholesky' is jax.scipy's;
  # 'auto' (sim/mjx_rollout.solvers) is block4 on a GPU and elimination elsewhere (NOTES §2e).
  linsolve: Literal['auto', 'elimination', 'block2', 'block3', 'block4', 'cholesky'] = 'auto'
  # Which wall segments (§4.3 bumps) are collided: 'walls' picks each geom's few by arithmetic
  # (sim/walls.py), 'mjx' MJX's sort over all of them; the same contacts, flat ground unaffected.
  broadphase: Literal['walls', 'mjx'] = 'walls'
  integrator: Literal['euler', 'implicitfast'] = 'implicitfast'
  cone: Literal['pyramidal', 'elliptic'] = 'pyramidal'
  # A name of fitness.FITNESSES: 'final' (the Chebyshev distance at the end), 'max' (its
  # maximum over the episode), one a user registered (fitness.register), or module:Class.
  fitness: str = 'final'
  # |qvel| beyond this (or NaN/inf) marks a robot diverged
  diverge_speed: float = setting(100.0, POSITIVE)
  diverge_height: float = setting(10.0, POSITIVE)  # |z| of the body beyond this marks it diverged
  unroll: int = setting(1, Range(ge=1, le=1000))  # lax.scan unroll of the step loop (speed only)
  # backend=mujoco: worker threads (0: all cores)
  threads: int = setting(0, Range(ge=0, le=4096), note='(0: all cores)')
  # The step's tree sums in a fixed order, so that a GPU repeats it bit for bit; 'auto': on a
  # GPU, off elsewhere (sim/deterministic.py). Off by default until its GPU cost is measured
  # (benchmarks/device_step21.sh, issue 21's ≤ 10 % goal).
  deterministic: Literal['auto', 'on', 'off'] = 'off'

  @property
  def steps(self) -> int:
    return int(round(self.episode_s / self.dt))


@dataclass(frozen=True)
class ControllerConfig:
  """§3.2–3.4: hand-designed trot, non-modular and modular networks."""

  # 'pair': the modular and non-modular controllers trained as one batch (batch.py)
  kind: Literal['modular', 'nonmodular', 'hand', 'pair'] = 'modular'
  # Figure 5: each output reads its own two hidden units
  hidden_per_output: int = setting(2, Range(ge=1, le=64))
  hand_period: float = setting(
    1.5, POSITIVE
  )  # s, hand-designed gait period (§3.2), calibrated: README
  hand_pattern: str = 'trot'  # a named phase pattern of the cell system (see symmetry.py)
  # How a limited joint's angle enters the network (§3.3 leaves the units open): 'range'
  # maps its range onto the hinge's chart (−π, π]; 'raw' feeds radians. Hinges: no effect.
  input_scale: Literal['range', 'raw'] = 'raw'
  # True in the configs of the runs of a batch of several (batch.py; first the pair's two
  # halves, whence the name, kept so that earlier runs keep their results hashes), never set
  # by hand: their robots were evaluated in one batch with the others', so a run alone would
  # not continue its numbers, and it resumes only with its batch.
  paired: bool = False


@dataclass(frozen=True)
class EvolutionConfig:
  """§4.1, and the strategy that evolves the genomes."""

  population: int = setting(200, Range(ge=2, le=10**6))
  generations: int = setting(500, Range(ge=1, le=10**7))
  tournament: int = 2  # 1..population
  # The GA's mutation σ; an evosax strategy's initial search std (OpenES keeps it fixed).
  sigma: float = setting(0.2, NONNEGATIVE)
  mutation_prob: float = setting(0.5, Range(ge=0, le=1))
  # weights uniform in [−init_weight, init_weight]; biases 0, slopes 1
  init_weight: float = setting(2.0, NONNEGATIVE)
  elitism: int = 1  # 0..population-1
  # The paper's GA (§4.1, strategies/paper_ga.py) or an evosax strategy on the same genomes
  # (strategies/evosax.py); configs/evolution/<name>.yaml: each with its settings.
  strategy: Literal['paper', 'openes', 'snes', 'cma_es', 'pgpe'] = setting(
    'paper', note='(evolution=NAME: one with its settings)'
  )
  # openes: Adam's learning rate of the mean; pgpe: ClipUp's; others: unused
  lr: float = setting(0.01, POSITIVE)


MAX_PROCESSES = 100_000


@dataclass(frozen=True)
class RunConfig:
  """What to run, how to report and checkpoint it; nothing here changes results but the
  seeds (and, in the last bits, generations_per_call and eval_chunks: see
  Config.resume_hash)."""

  seeds: tuple[int, ...] = (0,)
  # generations scanned inside one compiled call
  generations_per_call: int = setting(1, Range(ge=1, le=10**5))
  progress: bool = True
  tensorboard: bool = False
  # without the progress bar: a log line every this many generations
  log_every: int = setting(1, Range(ge=1, le=10**7))
  # generations between checkpoints (at call boundaries), and the last
  checkpoint_every: int = setting(10, Range(ge=1, le=10**7))
  # the newest this many checkpoints are kept
  keep_checkpoints: int = setting(3, Range(ge=1, le=1000))
  resume: bool = False  # continue the run in the run folder from its newest checkpoint
  devices: Literal['one', 'all'] = 'one'  # 'all': shard the runs over every device (distributed.py)
  # with devices=all: split whole populations ('seeds') or robots
  shard: Literal['seeds', 'population'] = 'seeds'
  # Evaluate a generation's seeds × population robots in this many equal chunks, one after
  # another on each device (k/n each on n devices): bounds device memory, and the same k
  # evaluates every robot alike on any device count dividing it, to the bit on the CPU with
  # single-threaded Eigen (train.evaluate_population; README, Scaling out). 0: one per device.
  eval_chunks: int = setting(0, Range(ge=0, le=10**6))
  # Several processes (hosts) as one run, JAX's multi-controller runtime (distributed.py).
  # 'auto': when a coordinator is given (here or MJXEVO_COORDINATOR) or under an srun step
  # of several tasks; 'on': always (JAX finds the cluster: SLURM, Open MPI, ...); 'off': never.
  distributed: Literal['auto', 'on', 'off'] = 'auto'
  coordinator: str = ''  # host:port of process 0's coordinator ('': MJXEVO_COORDINATOR)
  # 0: MJXEVO_NUM_PROCESSES, else the cluster's task count
  num_processes: int = setting(0, Range(ge=0, le=MAX_PROCESSES))
  process_id: int = -1  # -1: MJXEVO_PROCESS_ID, else the cluster's task rank


def _stock(name: str):
  """A CellSystemConfig field whose default is configs/cell_system/quadruped.yaml's."""
  return field(default_factory=lambda: getattr(stock_cell_system('quadruped'), name))


@dataclass(frozen=True)
class CellSystemConfig:
  """A coupled cell system as data (§2.2, eq. 1, Figure 2); see mjxevo.symmetry.

  The default is the quadruped of configs/cell_system/quadruped.yaml, which with the other
  files there is the only statement of a shipped system and its gait patterns (Table 1):
  :func:`stock_cell_system` reads them."""

  name: str = _stock('name')
  cells: tuple[str, ...] = _stock('cells')
  # arrow type → for each cell (in `cells` order) the cell whose state is that argument of F
  arrows: tuple[tuple[str, tuple[str, ...]], ...] = _stock('arrows')
  legs: tuple[str, ...] = _stock('legs')  # the leg each cell controls
  # named gaits: pattern → phase of each cell in fractions of a period (Table 1)
  patterns: tuple[tuple[str, tuple[float, ...]], ...] = _stock('patterns')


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
HASHED_UNLESS_DEFAULT = {
  'evolution.strategy': 'paper',
  'evolution.lr': 0.01,
  'sim.deterministic': 'off',
}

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
  """Builds and validates a Config from plain data: a composed Hydra config, a run folder's
  config.yaml, or a dict of sections and shorthands (``population``, ``seeds``, …) over the
  defaults. ``experiment`` and ``preset`` are recorded as names only: the groups' files
  (configs/experiment/, configs/preset/) are applied by ``mjxevo.compose``, not here."""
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


STRATEGIES = choices(EvolutionConfig, 'strategy')
LINSOLVES = choices(SimConfig, 'linsolve')
