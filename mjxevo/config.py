"""Frozen configuration: the single source of truth inside the package.

Hydra (``configs/``) is used only at the command line; its output is converted here by
:func:`from_dict`, validated at once, and never reaches jitted code. Every user mistake
raises :class:`ConfigError` with one line naming the key, the value and what is allowed.

The dataclasses are the schema: each field states its default, and its allowed values once,
as a ``Literal`` type (names) or a :class:`Range` in its metadata (numbers, :func:`setting`);
:func:`validate` reads them (:func:`choices`), and the YAML files of ``configs/`` hold only
what differs from these defaults. What one field cannot say alone (a range that depends on
another key, a rule between keys) is checked by the section's own function in
config_check.py.

Where each topic lives: the schema, the sections, Config, its hashes and what a resumed run
may change, here; plain data → Config (and the shipped files of configs/cell_system/) in
config_parse.py; the rules a Config must keep in config_check.py. :func:`from_dict` runs
the one, then the other; those modules import this one, so it imports them on first use.

Defaults follow §4.1 of the paper (population 200, tournament 2, σ = 0.2, p = 0.5,
500 generations, 60 s episodes at 0.01 s); robot dimensions are ours (the paper gives
none) and are documented in README.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, get_args, get_origin, get_type_hints

from mjxevo.errors import ConfigError as ConfigError  # config.ConfigError, as before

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


def short_repr(value: Any, limit: int = 60) -> str:
  """repr of a user's value, on one line and short enough to read in an error."""
  text = repr(value)
  return text if len(text) <= limit else text[: limit - 3] + '...'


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
  # 'auto' (sim/mjx_step.solvers) is block4 on a GPU and elimination elsewhere (NOTES §2e).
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


def _plain(x):
  if isinstance(x, (list, tuple)):
    return [_plain(v) for v in x]
  if isinstance(x, dict):
    return {k: _plain(v) for k, v in x.items()}
  return x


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

STRATEGIES = choices(EvolutionConfig, 'strategy')
LINSOLVES = choices(SimConfig, 'linsolve')

# ---------------------------------------------------------------------------- in other modules

# Conversion (config_parse.py) and validation (config_check.py) import this module; these
# names, which callers know as config.X, import them on first use.


def from_dict(raw: Mapping[str, Any] | None) -> Config:
  """Builds and validates a Config from plain data: a composed Hydra config, a run folder's
  config.yaml, or a dict of sections and shorthands (``population``, ``seeds``, …) over the
  defaults. ``experiment`` and ``preset`` are recorded as names only: the groups' files
  (configs/experiment/, configs/preset/) are applied by ``mjxevo.compose``, not here."""
  from mjxevo import config_check, config_parse

  return config_check.validate(config_parse.parse(raw))


def validate(cfg: Config) -> Config:
  """Raises ConfigError for the first invalid value; returns cfg unchanged otherwise
  (:func:`mjxevo.config_check.validate`)."""
  from mjxevo import config_check

  return config_check.validate(cfg)


def check_coordinator(key: str, value: str):
  """'' or host:port (:func:`mjxevo.config_check.check_coordinator`)."""
  from mjxevo import config_check

  return config_check.check_coordinator(key, value)


def configs_dir() -> Path:
  """The configs/ directory (:func:`mjxevo.config_parse.configs_dir`)."""
  from mjxevo import config_parse

  return config_parse.configs_dir()


def stock_cell_system(name: str) -> CellSystemConfig:
  """configs/cell_system/<name>.yaml as a CellSystemConfig, read once
  (:func:`mjxevo.config_parse.stock_cell_system`)."""
  from mjxevo import config_parse

  return config_parse.stock_cell_system(name)
