"""Many runs in one compiled call: what may share a batch, and a batch's place on disk.

A *batch* is a set of runs that share everything that shapes the MJX model and the episode
(robot, terrain, sim, cell system, the networks' shape) and the run loop's schedule
(generations, calls, checkpoints), and differ only in :data:`MEMBER_KEYS`: the controller
(modular §3.4 or non-modular §3.3), the evolution settings (population, σ, p, tournament,
...), the seeds and the evaluation chunks. One compiled generation (train.make_step)
evaluates every run's robots as one MJX batch, in the genome space of :func:`host` (a
modular genome tiled over the cells is the non-modular genome of the same network,
networks.as_nonmodular), then tells each run's strategy its own fitness: the runs remain
independent evolutions with the seeds and initial populations of their own.

How the robots are batched (train.batch_chunks): when every run's ``run.eval_chunks`` is 0,
all of them form one vmapped batch (what fills a GPU); otherwise each run's robots are cut
into its own ``run.eval_chunks`` chunks, exactly as its run alone cuts them, and the chunks
of all runs (of one size) are evaluated one after another. Then every robot is stepped by
the program of its run alone, and a batched run equals that run made apart bit for bit on
the CPU (tests/test_batch.py).

Each run keeps an ordinary run folder. Its config.json (and every checkpoint) records the
batch (:class:`Membership`: where the batch's root is, and each run's folder and robot
layout), so that `mjxevo eval` and the recordings re-simulate a champion in the batch it was
scored in, and a run resumes only with its batch (alone it would not continue its numbers).
``controller.paired`` is true in a batched run's config: the name is the pair's, the first
batch (it keeps the results hashes of runs made before batches, and of the pair's halves).

``controller=pair`` is an alias (:func:`expand`): the batch of the modular and the
non-modular controller, in RUN_DIR/modular and RUN_DIR/nonmodular. Folders it wrote before
batches existed (no batch record) are read as such a batch (:func:`legacy_pair`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mjxevo import config as config_lib
from mjxevo.config import Config, ConfigError

# The alias's runs, in their batch's order (modular first, as the pair always was).
PAIR = config_lib.PAIR
TRAINABLE = ('modular', 'nonmodular')

# Dotted keys whose values the runs of one batch may differ in (a prefix ending in '.'
# covers a section; evolution.generations is not free: the runs advance in lockstep).
# controller.paired is set on every run of a batch alike (mark).
MEMBER_KEYS = (
  'controller.kind',
  'controller.paired',
  'evolution.',
  'run.seeds',
  'run.eval_chunks',
  'run.shard',
)
LOCKSTEP = ('evolution.generations',)


def _member_key(key: str) -> bool:
  if key in LOCKSTEP:
    return False
  return any(key == k or (k.endswith('.') and key.startswith(k)) for k in MEMBER_KEYS)


def chunk_size(cfg: Config) -> int:
  """Robots a chunk of the run holds on one device (0: it leaves the chunking to its batch)."""
  e, u = cfg.evolution, cfg.run
  return len(u.seeds) * e.population // u.eval_chunks if u.eval_chunks else 0


def shared(cfg: Config) -> dict[str, Any]:
  """What the runs of one batch must agree on: every setting but MEMBER_KEYS, plus the size
  of the run's evaluation chunks (train.batch_chunks lays equal chunks side by side)."""
  out = {k: v for k, v in config_lib.flatten(cfg).items() if not _member_key(k)}
  out['chunk robots'] = chunk_size(cfg)
  return out


def alone_because(cfg: Config) -> str | None:
  """Why ``cfg`` cannot share a batch with other runs (one line), or None."""
  if cfg.controller.kind == 'pair':
    return 'controller=pair: a batch of its own'
  if cfg.controller.kind not in TRAINABLE:
    return f'controller={cfg.controller.kind}: nothing to evolve'
  if cfg.sim.backend != 'mjx':
    return f'sim.backend={cfg.sim.backend}: a batch is one MJX batch'
  if cfg.run.devices != 'one':
    return f'run.devices={cfg.run.devices}: a batch runs on one device'
  return None


def difference(a: Config, b: Config) -> str:
  """The first setting two runs' configs differ in that keeps them apart: 'key: a, not b'."""
  x, y = shared(a), shared(b)
  for k in sorted(x.keys() | y.keys()):
    if x.get(k) != y.get(k):
      return (
        f'{k}: {config_lib.short_repr(y.get(k), 24)}, not {config_lib.short_repr(x.get(k), 24)}'
      )
  return ''


def group(
  cfgs: Sequence[Config], alone: Sequence[str | None] | None = None
) -> tuple[list[list[int]], list[str]]:
  """The runs ``cfgs`` (in order) as batches: lists of their indices, each batch in the
  order given and the batches by their first run; and a one-line note for each run that
  falls back to a batch of its own or to another batch than the first. ``alone``: for each
  run, a reason of the caller's to keep it alone (or None)."""
  batches: list[list[int]] = []
  keys: list[str | None] = []
  notes = []
  for i, cfg in enumerate(cfgs):
    why = (alone[i] if alone is not None else None) or alone_because(cfg)
    key = None if why else json.dumps(shared(cfg), sort_keys=True)
    if key is not None and key in keys:
      batches[keys.index(key)].append(i)
      continue
    if why:
      notes.append(f'job {i} runs alone ({why})')
    elif batches:
      first = cfgs[batches[0][0]]
      notes.append(
        f'job {i} cannot share a batch with job {batches[0][0]} '
        f'({difference(first, cfg)}): batch {len(batches) + 1}'
      )
    batches.append([i])
    keys.append(key)
  return batches, notes


def check(cfgs: Sequence[Config]):
  """ConfigError (one line) unless the runs ``cfgs`` can be trained as one batch."""
  if len(cfgs) < 2:
    return
  for i, cfg in enumerate(cfgs):
    why = alone_because(cfg)
    if why:
      raise ConfigError(f'run {i} of the batch cannot share one ({why}); train it alone')
    if i and shared(cfg) != shared(cfgs[0]):
      raise ConfigError(
        f'runs 0 and {i} cannot share a batch ({difference(cfgs[0], cfg)}); '
        'they differ in more than the controller, evolution settings and seeds'
      )


def mark(cfgs: Sequence[Config]) -> list[Config]:
  """The configs of a batch's runs as their folders record them: controller.paired set
  where the batch has several runs (a run alone is an ordinary run)."""
  flag = len(cfgs) > 1
  return [c.replace(controller=dataclasses.replace(c.controller, paired=flag)) for c in cfgs]


def host(cfgs: Sequence[Config]) -> Config:
  """The config a batch is simulated under: the first run's, in the genome space every run
  converts to (its own if all share one controller, else the non-modular one)."""
  kinds = {c.controller.kind for c in cfgs}
  kind = kinds.pop() if len(kinds) == 1 else 'nonmodular'
  first = cfgs[0]
  if kind == first.controller.kind:
    return first
  return first.replace(controller=dataclasses.replace(first.controller, kind=kind))


# ---------------------------------------------------------------------------- on disk


@dataclass(frozen=True)
class Member:
  """One run of a batch as the batch's evaluation lays it out (train.batch_chunks)."""

  dir: str  # its run folder, relative to the batch's root (POSIX separators)
  controller: str
  seeds: int
  population: int
  eval_chunks: int
  shard: str

  @staticmethod
  def of(cfg: Config, folder: str) -> 'Member':
    return Member(
      folder,
      cfg.controller.kind,
      len(cfg.run.seeds),
      cfg.evolution.population,
      cfg.run.eval_chunks,
      cfg.run.shard,
    )


@dataclass(frozen=True)
class Membership:
  """A run's place in its batch, as its config.json and checkpoints record it."""

  root: str  # the batch's root folder, relative to this run's folder
  index: int  # this run among ``members``
  members: tuple[Member, ...]

  def to_doc(self) -> dict:
    return {
      'root': self.root,
      'index': self.index,
      'members': [dataclasses.asdict(m) for m in self.members],
    }

  @staticmethod
  def from_doc(doc: Any) -> 'Membership':
    """ValueError if ``doc`` is not a batch record."""
    if not isinstance(doc, dict) or not isinstance(doc.get('members'), list):
      raise ValueError('not a batch record')
    names = [f.name for f in dataclasses.fields(Member)]
    members = []
    for m in doc['members']:
      if not isinstance(m, dict) or sorted(m) != sorted(names):
        raise ValueError('a member without ' + ', '.join(names))
      members.append(Member(**{k: m[k] for k in names}))
    index = doc.get('index')
    if not isinstance(index, int) or not 0 <= index < len(members) or len(members) < 2:
      raise ValueError(f'index {index!r} of {len(members)} members')
    if not isinstance(doc.get('root'), str):
      raise ValueError('no root')
    return Membership(doc['root'], index, tuple(members))

  def root_of(self, run_dir: Path) -> Path:
    return Path(os.path.normpath(Path(run_dir).absolute() / self.root))

  def describe(self) -> str:
    return f'run {self.index + 1} of a batch of {len(self.members)}'


def memberships(cfgs: Sequence[Config], dirs: Sequence[Path], root: Path) -> list[Membership]:
  """Each run's record of the batch (runs ``cfgs`` in folders ``dirs`` under ``root``)."""
  root = Path(os.path.abspath(root))
  dirs = [Path(os.path.abspath(d)) for d in dirs]
  members = tuple(
    Member.of(c, Path(os.path.relpath(d, root)).as_posix()) for c, d in zip(cfgs, dirs)
  )
  return [
    Membership(Path(os.path.relpath(root, d)).as_posix(), i, members) for i, d in enumerate(dirs)
  ]


def layouts(cfg: Config, membership: Membership | None) -> list[Config]:
  """The configs that lay out the evaluation of the batch ``cfg``'s run was trained in (a
  run alone: ``[cfg]``): ``cfg`` with each member's controller and robot layout, so that
  eval and the recordings rebuild the batch without reading the other runs' folders."""
  if membership is None:
    return [cfg]
  out = []
  for m in membership.members:
    out.append(
      cfg.replace(
        controller=dataclasses.replace(cfg.controller, kind=m.controller),
        evolution=dataclasses.replace(cfg.evolution, population=m.population),
        run=dataclasses.replace(
          cfg.run, seeds=tuple(range(m.seeds)), eval_chunks=m.eval_chunks, shard=m.shard
        ),
      )
    )
  return out


# ---------------------------------------------------------------------------- the pair alias


def pair_chunks(eval_chunks: int) -> int:
  """controller=pair's run.eval_chunks counts the chunks of both runs (as the pair always
  has): each run gets half, and 0 or 1 is one batch of both."""
  if eval_chunks in (0, 1):
    return 0
  if eval_chunks % 2:
    raise ConfigError(
      f'run.eval_chunks={eval_chunks}: controller=pair cuts each of its two '
      'runs into half of the chunks; use 0, 1 or an even number'
    )
  return eval_chunks // 2


def expand(cfg: Config, run_dir: Path) -> tuple[list[tuple[Config, Path]], Path | None]:
  """(runs, root) that ``mjxevo train`` with ``cfg`` trains in ``run_dir``: the run there
  (root None), or controller=pair's batch, RUN_DIR/modular and RUN_DIR/nonmodular."""
  run_dir = Path(run_dir)
  if cfg.controller.kind != 'pair':
    return [(cfg, run_dir)], None
  run = dataclasses.replace(cfg.run, eval_chunks=pair_chunks(cfg.run.eval_chunks))
  runs = [
    cfg.replace(controller=dataclasses.replace(cfg.controller, kind=k), run=run) for k in PAIR
  ]
  return [(c, run_dir / c.controller.kind) for c in runs], run_dir


def legacy_pair(raw: dict) -> tuple[dict, Membership]:
  """A controller=pair half's config as written before batches (``controller.paired`` set,
  no batch record, ``run.eval_chunks`` counting both halves' chunks): the config of that run
  as a batch's run, and its record of the batch (the pair's folder, its two halves).

  ValueError where the pair's chunks straddled its halves (an odd count, or
  ``run.shard=population``), a layout a batch does not make."""
  ctrl, run, evo = raw.get('controller') or {}, raw.get('run') or {}, raw.get('evolution') or {}
  kind, k = ctrl.get('kind'), run.get('eval_chunks', 0)
  if kind not in PAIR:
    raise ValueError(f'controller.kind={kind!r} is not a half of a pair')
  shard = run.get('shard', 'seeds')
  if k not in (0, 1) and (k % 2 or shard != 'seeds'):
    raise ValueError(
      f'its pair was evaluated in run.eval_chunks={k} chunks across both '
      f'halves (run.shard={shard}), a layout a batch does not make'
    )
  run = {**run, 'eval_chunks': pair_chunks(k)}
  seeds = run.get('seeds', [0])
  members = tuple(
    Member(
      h,
      h,
      len(seeds) if isinstance(seeds, list) else 1,
      evo.get('population', config_lib.EvolutionConfig.population),
      run['eval_chunks'],
      shard,
    )
    for h in PAIR
  )
  return {**raw, 'run': run}, Membership('..', PAIR.index(kind), members)
