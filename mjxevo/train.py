"""The compiled generation and the run loop (§4.1).

One generation — evaluate every genome on MJX, update the champion, tell the strategy the
fitness and ask it for the next genomes (strategies/: the paper's GA selects and mutates) —
is one jitted function of the evolution state. Independent runs (seeds) are vmapped into
the same call, so ten populations of 200 are 2,000 robots in lockstep; and the runs of a
batch (batch.py: other controllers, evolution settings or seeds on the same robot and
physics) are evaluated in the same MJX batch. ``run.generations_per_call`` generations are
scanned inside one call so the host is visited rarely.

With ``sim.backend=mujoco`` the evaluation runs on the host (CPU MuJoCo, mujoco.batch, every
seed's population in one threaded batch) and only selection and mutation are jitted; the
step it compiles takes and returns the same EvoState and metrics, so the run loop does not
know which backend it drives.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxevo import controllers, distributed, networks
from mjxevo.config import Config, ConfigError
from mjxevo.robots import table
from mjxevo.sim import mjx_rollout, mujoco_cpu
from mjxevo.sim.episode import EpisodeSpec
from mjxevo.strategies import champion as champion_lib
from mjxevo.strategies import paper_ga
from mjxevo.strategies.base import Strategy


class EvoState(NamedTuple):
  """Everything the next generation needs; one per seed (leading axis when vmapped).

  The run's bookkeeping (key, generation, champion: strategies/champion.py) around the
  strategy's state. ``population`` is what the strategy last asked for: the genomes the
  next generation evaluates. ``strategy`` is the state that ``ask`` returned with them, the
  one the next generation tells (strategies/base.py); checkpoints written before it existed
  restore it from a fresh state (checkpoint.UNREAD), which the paper's GA never reads.
  """

  key: jax.Array
  population: jax.Array  # (P, G)
  generation: jax.Array  # int32: generations completed
  champion: jax.Array  # (G,) best genome evaluated so far (champion.Champion.genome)
  champion_fitness: jax.Array  # float32
  champion_lane: jax.Array  # int32: the lane it scored at (champion.Champion.lane)
  strategy: Any = ()


class GenMetrics(NamedTuple):
  best: jax.Array  # best fitness of this generation's population
  mean: jax.Array
  std: jax.Array
  diverged: jax.Array  # robots that diverged this generation
  champion_fitness: jax.Array  # best so far


@dataclass(frozen=True)
class Experiment:
  """The static pieces of a run, built once from a Config."""

  cfg: Config
  spec: table.RobotSpec
  controller: controllers.Controller
  sim: mjx_rollout.Simulator | mujoco_cpu.CpuSimulator
  strategy: Strategy | None = None  # None: a controller with nothing to evolve (hand)

  @property
  def on_host(self) -> bool:
    """sim.backend=mujoco: episodes run on CPU MuJoCo outside JAX."""
    return isinstance(self.sim, mujoco_cpu.CpuSimulator)


def make_experiment(cfg: Config) -> Experiment:
  s = cfg.sim
  spec = table.build(cfg.robot, cfg.terrain, **{k: getattr(s, k) for k in table.SIM_OPTIONS})
  controller = controllers.make_controller(cfg, spec)
  episode = EpisodeSpec.from_config(cfg)
  if s.backend == 'mujoco':
    sim = mujoco_cpu.make_simulator(episode, spec, controller)
  else:  # several processes: on this one's own device (make_simulator says why)
    device = jax.local_devices()[0] if jax.process_count() > 1 else None
    sim = mjx_rollout.make_simulator(episode, spec, controller, device=device)
  return Experiment(cfg, spec, controller, sim, make_strategy(cfg, controller.layout))


def make_strategy(cfg: Config, layout: networks.Layout | None) -> Strategy | None:
  """``evolution.strategy``'s strategy on genomes of ``layout`` (None: nothing to evolve)."""
  if layout is None:
    return None
  if cfg.evolution.strategy == 'paper':
    return paper_ga.from_config(cfg.evolution, layout)
  from mjxevo.strategies import evosax  # imports evosax (flax, optax) only when asked for

  return evosax.from_config(cfg.evolution, layout)


def init_state(exp: Experiment, seed: int) -> EvoState:
  """Seed ``seed``'s run: PRNGKey(seed) split into the strategy's init key and the run key."""
  key = jax.random.PRNGKey(seed)
  k_init, key = jax.random.split(key)
  s = exp.strategy.init(k_init, exp.cfg.evolution.population)
  # The first ask's key is folded from init's, so the run key is split as before there was a
  # strategy (the paper's GA draws nothing in its first ask: its init is the generation).
  pop, s = exp.strategy.ask(jax.random.fold_in(k_init, 1), s)
  return EvoState(key, pop, jnp.int32(0), *champion_lib.init(pop), s)


def init_states(exp: Experiment) -> EvoState:
  """The run's seeds' init_state, stacked (leading axis: run.seeds). One compile for every
  seed: run op by op, init and ask would compile each of their ops (bitwise the same)."""
  init = jax.jit(functools.partial(init_state, exp))
  states = [init(s) for s in exp.cfg.run.seeds]
  return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


def make_advance(exp: Experiment):
  """One seed's generation after its population's evaluation: the champion updated
  (strategies/champion.py), then the strategy told the fitness and asked for the next
  genomes (the paper's GA: selection and mutation, §4.1). One key split per generation."""
  strategy = exp.strategy

  def advance(state: EvoState, fit: jax.Array, diverged: jax.Array):
    key, k_ask = jax.random.split(state.key)
    champ = champion_lib.update(
      champion_lib.Champion(state.champion, state.champion_fitness, state.champion_lane),
      state.population,
      fit,
      diverged,
    )
    told = strategy.tell(state.strategy, state.population, fit, diverged)
    pop, asked = strategy.ask(k_ask, told)
    metrics = GenMetrics(
      fit[jnp.argmax(fit)],
      jnp.mean(fit),
      jnp.std(fit),
      jnp.sum(diverged).astype(jnp.int32),
      champ.fitness,
    )
    return EvoState(key, pop, state.generation + 1, *champ, asked), metrics

  return advance


def _devices(state: EvoState) -> int:
  """Devices the run state is sharded over (1: unsharded)."""
  sharding = getattr(state.population, 'sharding', None)
  return len(sharding.device_set) if sharding is not None else 1


def check_chunks(cfg: Config, devices: int):
  """Every device must get an equal share of run.eval_chunks (config.validate checks the rest)."""
  k = cfg.run.eval_chunks
  if k % devices:
    raise ConfigError(
      f'run.eval_chunks={k}: a run over {devices} devices needs a multiple of '
      f'{devices} (each device evaluates an equal share of the chunks)'
    )


def to_chunks(cfg: Config, x, devices: int = 1):
  """(s, p, ...) robots → (c, devices · b, ...) chunks of ``run.eval_chunks`` = k
  (evaluate_population): c = k / devices chunks per device, row j holding every device's
  chunk j, each a batch of b = s · p / k robots."""
  s, p = x.shape[:2]
  t = x.shape[2:]
  k = cfg.run.eval_chunks or devices
  c = k // devices
  if cfg.run.shard == 'population':  # chunk g: robots g·p/k … of every seed, seed-major
    x = jnp.swapaxes(x.reshape(s, k, p // k, *t), 0, 1)
  return jnp.swapaxes(x.reshape(devices, c, -1, *t), 0, 1).reshape(c, -1, *t)


def from_chunks(cfg: Config, x, s: int, p: int, devices: int = 1):
  """The inverse of :func:`to_chunks`: (c, devices · b, ...) → (s, p, ...)."""
  k = cfg.run.eval_chunks or devices
  c = k // devices
  t = x.shape[2:]
  x = jnp.swapaxes(x.reshape(c, devices, -1, *t), 0, 1)
  if cfg.run.shard == 'population':
    x = jnp.swapaxes(x.reshape(k, s, p // k, *t), 0, 1)
  return x.reshape(s, p, *t)


def batch_chunks(cfgs: Sequence[Config], pops: Sequence, devices: int = 1):
  """The robots of a batch's runs (configs ``cfgs``, (s, p, ...) arrays ``pops``) as the
  (C, B, ...) chunks one compiled generation evaluates (batch.py).

  One run: its own chunks (:func:`to_chunks`, on ``devices``). Several (on one device):
  when every ``run.eval_chunks`` is 0, one chunk of all their robots, run after run, each
  seed-major; otherwise each run's own chunks, run after run, all of one size (batch.check),
  so that every robot is stepped in the chunk, and at the lane, its run alone gives it.
  """
  if len(cfgs) == 1:
    return to_chunks(cfgs[0], pops[0], devices)
  if all(c.run.eval_chunks == 0 for c in cfgs):
    return jnp.concatenate([p.reshape(1, -1, *p.shape[2:]) for p in pops], axis=1)
  return jnp.concatenate([to_chunks(c, p) for c, p in zip(cfgs, pops)], axis=0)


def batch_unchunks(
  cfgs: Sequence[Config], shapes: Sequence[tuple[int, int]], x, devices: int = 1
) -> list:
  """The inverse of :func:`batch_chunks`: (C, B, ...) → each run's (s, p, ...)."""
  if len(cfgs) == 1:
    return [from_chunks(cfgs[0], x, *shapes[0], devices)]
  if all(c.run.eval_chunks == 0 for c in cfgs):
    cuts = np.cumsum([s * p for s, p in shapes])[:-1].tolist()
    return [y.reshape(s, p, *x.shape[2:]) for y, (s, p) in zip(jnp.split(x[0], cuts), shapes)]
  cuts = np.cumsum([c.run.eval_chunks for c in cfgs])[:-1].tolist()
  return [from_chunks(c, y, s, p) for c, y, (s, p) in zip(cfgs, jnp.split(x, cuts), shapes)]


def batch_lanes(cfgs: Sequence[Config], run: int, robots: Sequence[int]) -> tuple[int, list[int]]:
  """(b, [lane of robot (s, robots[s]) of run ``run`` in its chunk, for each of its seeds s])
  of a batch on one device (a run alone: ``cfgs`` = [its config]); ``robots`` holds a
  population index per seed (EvoState.champion_lane).

  Every generation evaluates the same chunk layout, so a champion re-simulated at its
  robot's lane of a b-robot batch is stepped by the program, and rounds as the lane, that
  gave it its saved fitness (mjx_rollout.record). Found by cutting robot indices into
  chunks with :func:`batch_chunks` itself, so that it cannot drift from the layout of
  training.
  """
  cfg = cfgs[run]
  p, seeds = cfg.evolution.population, len(robots)
  bad = [int(r) for r in robots if not 0 <= int(r) < p]
  if bad:
    raise ValueError(f'robot {bad[0]}: a population index must be in 0..{p - 1}')
  if seeds != len(cfg.run.seeds):
    raise ValueError(f'{seeds} robots for the {len(cfg.run.seeds)} seeds of run {run}')
  ids, offset = [], 0  # every robot of the batch numbered, run after run, seed-major
  for c in cfgs:
    n = len(c.run.seeds) * c.evolution.population
    ids.append(np.arange(offset, offset + n).reshape(len(c.run.seeds), -1))
    offset += n
  chunks = np.asarray(batch_chunks(cfgs, ids))
  b = chunks.shape[1]
  where = {int(r): j % b for j, r in enumerate(chunks.reshape(-1))}
  return b, [where[int(ids[run][s, int(r)])] for s, r in enumerate(robots)]


def evaluate_batch(exp: Experiment, genomes: jax.Array) -> mjx_rollout.Outcome:
  """Outcome (fitness §3.5, diverged, final position) of each of (n, G) ``genomes``: their
  episodes stepped on MJX as one vmapped batch; pure and jittable (``mjxevo.evaluate_batch``).

  The training step cuts its robots into ``run.eval_chunks`` batches (evaluate_population);
  this is one batch, whose lanes round as lanes of an n-robot batch do.
  """
  if exp.on_host:
    raise ConfigError(
      'sim.backend=mujoco steps episodes on the host; evaluate_batch runs '
      'them on MJX (sim.backend=mjx)'
    )
  return mjx_rollout.evaluate(exp.sim, genomes)


def to_host(layout: networks.Layout, host: Experiment, genomes: jax.Array) -> jax.Array:
  """A run's (..., G) genomes (``layout``) in the genome space of its batch's ``host``."""
  return genomes if host.controller.layout.modular else networks.as_nonmodular(layout, genomes)


def evaluate_runs(
  host: Experiment, cfgs: Sequence[Config], pops: Sequence[jax.Array], devices: int = 1
) -> list[mjx_rollout.Outcome]:
  """Outcome (s, p) of every robot of a batch's runs: configs ``cfgs``, (s, p, G) genomes
  ``pops`` in the genome space of ``host``, whose simulator steps them all.

  The robots are evaluated as flat batches rather than under a vmap over seeds: a second
  batch axis made every step of XLA's CPU program 30% slower (benchmarks/NOTES.md). They are
  cut into chunks by :func:`batch_chunks`; each chunk is one vmapped batch, and chunks run
  one after another (``lax.map``). A run alone cuts its seeds × population robots into
  ``run.eval_chunks`` = k chunks along ``run.shard``: chunk g is the g-th 1/k of the flat
  batch (``seeds``) or the g-th 1/k of every seed's population (``population``). Over n
  devices, device d evaluates chunks d·k/n … (d+1)·k/n − 1 — exactly its shard of the run
  state, so no genome leaves its device.

  Why chunks: a device holds one chunk's episode state at a time, which bounds memory for
  big populations; and XLA's CPU code for the episode depends on the batch size, so a robot
  rounds alike only in batches of one size. With the same k every robot is evaluated in
  the same per-chunk program whatever the device count, and a single-device run equals a
  run over any n dividing k to the bit (with single-threaded Eigen on the CPU;
  tests/test_distributed.py). k = 0 means one chunk per device.
  """
  chunks = batch_chunks(cfgs, pops, devices)
  # Reshapes and transposes only, so that under sharding a device's chunks stay on it (the
  # partitioner keeps them local; a gather by index would not be).
  out = (
    jax.lax.map(lambda x: mjx_rollout.evaluate(host.sim, x), chunks)
    if chunks.shape[0] > 1
    else jax.tree.map(lambda x: x[None], mjx_rollout.evaluate(host.sim, chunks[0]))
  )
  shapes = [p.shape[:2] for p in pops]
  parts = [batch_unchunks(cfgs, shapes, x, devices) for x in out]
  return [type(out)(*fields) for fields in zip(*parts)]


def evaluate_population(
  exp: Experiment, population: jax.Array, devices: int = 1
) -> mjx_rollout.Outcome:
  """Outcome (seeds, population) of every robot of a run's (S, P, G) population, on the
  ``devices`` its state is sharded over (:func:`evaluate_runs` of a run alone)."""
  return evaluate_runs(exp, [exp.cfg], [population], devices)[0]


def _scanned(generation, generations: int):
  """jit(scan of ``generation`` state → (state, metrics)), metrics as (seeds, generations);
  the old state is donated."""

  def many(state):
    state, metrics = jax.lax.scan(lambda st, _: generation(st), state, None, length=generations)
    return state, jax.tree.map(lambda m: jnp.swapaxes(m, 0, 1), metrics)

  return jax.jit(many, donate_argnums=0)


def layout_of(state: EvoState):
  """The shardings of the run state's leaves where it is placed on a mesh (run.devices=all),
  else None (one device)."""
  sharding = getattr(state.population, 'sharding', None)
  if not isinstance(sharding, jax.sharding.NamedSharding):
    return None
  return jax.tree.map(lambda x: x.sharding, state)


def _advance_on(exp: Experiment, layout):
  """vmap(advance) over seeds, for a state laid out as ``layout`` (layout_of; None: one
  device).

  The new state is held to ``layout``: XLA may lay an output out otherwise than the input it
  next becomes (OpenES's std, alike for every seed, came back replicated), and a compiled
  call takes only the layout it was compiled for. With run.shard=population a population's
  robots span the devices; the strategy is told them whole, replicated on every device
  (seeds × population genomes and floats), so that its reductions over robots run in a
  single device's order: a mean or std over a split population is summed per device and
  then across them (1e-7 apart, measured), and CMA-ES's eigen decomposition of a nearly
  degenerate covariance turns such a difference into other eigenvectors. So a sharded run
  equals the single-device run to the bit (tests/test_evosax.py, tests/test_distributed.py).
  Only the strategy's step is replicated: make_step pins the evaluation's genomes to their
  own layout, without which XLA let the replication reach back into the evaluation (every
  device stepped every robot, and rounded otherwise than a device stepping its share).
  """
  advance = jax.vmap(make_advance(exp))
  if layout is None:
    return advance
  mesh = layout.population.mesh
  whole = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
  by_population = exp.cfg.run.shard == 'population'

  def on_mesh(state: EvoState, fit: jax.Array, diverged: jax.Array):
    if by_population:
      state, fit, diverged = jax.lax.with_sharding_constraint((state, fit, diverged), whole)
    new, metrics = advance(state, fit, diverged)
    return jax.lax.with_sharding_constraint(new, layout), metrics

  return on_mesh


def make_step(
  exps: Sequence[Experiment], host: Experiment, generations: int, devices: int = 1, layout=None
):
  """jit(scan over ``generations`` of (evaluate every run's robots, vmap(advance) over each
  run's seeds)) of a batch's runs ``exps`` (a run alone: one), their states a tuple.

  Evaluation is ``evaluate_runs`` through ``host``'s simulator (batch.host: the first run's
  config in the genome space every run converts to; a run alone is its own host) on the
  ``devices`` the state is sharded over (``layout``: a run alone's leaves' shardings,
  layout_of; _advance_on says how the strategy's part is laid out). Each run then tells its
  own strategy its own robots' fitness with its own genome layout, so the runs and their
  seeds remain independent evolutions (§4.1): one batch of all the runs' robots, which on a
  GPU not full at one run's robots costs less than a call each (benchmarks/RESULTS.md). The
  old state is donated.
  """
  if layout is not None and len(exps) > 1:
    raise ValueError('a sharded run state is one run alone (batch.alone_because)')
  advances = [_advance_on(e, layout) for e in exps]
  cfgs = [e.cfg for e in exps]

  def generation(states):
    pops = [st.population for st in states]
    if layout is not None:  # evaluated where it lies, whatever layout advance asks for
      pops = [jax.lax.with_sharding_constraint(pops[0], layout.population)]
    pops = [to_host(e.controller.layout, host, p) for e, p in zip(exps, pops)]
    outs = evaluate_runs(host, cfgs, pops, devices)
    new, metrics = [], []
    for advance, st, out in zip(advances, states, outs):
      st, m = advance(st, out.fitness, out.diverged)
      new.append(st)
      metrics.append(m)
    return tuple(new), tuple(metrics)

  return _scanned(generation, generations)


class _HostStep:
  """backend=mujoco: ``generations`` × (host evaluation of all seeds, jitted advance).

  Called like the compiled MJX step: EvoState (seeds leading) → (EvoState, GenMetrics of
  (seeds, generations) arrays).
  """

  def __init__(self, exp: Experiment, state: EvoState, generations: int):
    self.exp, self.generations = exp, generations
    self.advance = (
      jax.jit(_advance_on(exp, layout_of(state)), donate_argnums=0)
      .lower(
        state,
        jnp.zeros(state.population.shape[:2], jnp.float32),
        jnp.zeros(state.population.shape[:2], bool),
      )
      .compile()
    )

  def __call__(self, state: EvoState):
    ms = []
    for _ in range(self.generations):
      pop = np.asarray(state.population)
      s, p = pop.shape[:2]
      out = mujoco_cpu.evaluate(self.exp.sim, pop.reshape(s * p, -1))
      state, m = self.advance(
        state, jnp.asarray(out.fitness.reshape(s, p)), jnp.asarray(out.diverged.reshape(s, p))
      )
      ms.append(m)
    return state, jax.tree.map(lambda *xs: jnp.stack(xs, axis=1), *ms)


class CallResult(NamedTuple):
  state: Any  # EvoState; a batch's step: a tuple of them, one per run
  metrics: Any  # name → (seeds, generations) numpy arrays; a batch's step: a tuple of dicts
  seconds: float


def compile_step(exps, states, generations: int, host: Experiment | None = None):
  """AOT-compiles the step for these states' shapes; returns (compiled, seconds).

  ``exps`` a batch's Experiments (a tuple; a run alone: of one) with the tuple of their
  states, and ``host`` its batch.host (default the first run's): the step maps the tuple of
  states to (states, a tuple of GenMetrics). One Experiment with its state: the step maps
  that state to (state, GenMetrics).
  """
  if isinstance(exps, Experiment):
    compiled, secs = compile_step((exps,), (states,), generations)

    def one(state):
      (st,), (m,) = compiled((state,))
      return st, m

    return one, secs
  t = time.perf_counter()
  host = exps[0] if host is None else host
  if host.on_host:  # one run (batch.alone_because)
    step = _HostStep(exps[0], states[0], generations)

    def compiled(sts):
      st, m = step(sts[0])
      return (st,), (m,)
  else:
    devices = _devices(states[0])
    check_chunks(exps[0].cfg, devices)
    layout = layout_of(states[0]) if len(states) == 1 else None
    compiled = make_step(exps, host, generations, devices, layout).lower(tuple(states)).compile()
  return compiled, time.perf_counter() - t


def run_call(compiled, state) -> CallResult:
  t = time.perf_counter()
  state, m = compiled(state)
  # Blocks until the call is done; over several processes, a collective (distributed.py).
  m = jax.tree.map(np.asarray, distributed.gather(m))
  m = tuple(x._asdict() for x in m) if type(m) is tuple else m._asdict()
  return CallResult(state, m, time.perf_counter() - t)


def check_trainable(cfg: Config):
  if cfg.controller.kind == 'hand':
    raise ConfigError(
      'controller=hand: the hand-designed controller has nothing to evolve; '
      'evaluate it with `mjxevo eval controller=hand`'
    )
