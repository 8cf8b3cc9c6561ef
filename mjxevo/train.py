"""The compiled generation and the run loop (§4.1).

One generation — evaluate every genome on MJX, update the champion, tell the strategy the
fitness and ask it for the next genomes (strategies/: the paper's GA selects and mutates) —
is one jitted function of the evolution state. Independent runs (seeds) are vmapped into
the same call, so ten populations of 200 are 2,000 robots in lockstep;
``run.generations_per_call`` generations are scanned inside one call so the host is
visited rarely.

With ``sim.backend=mujoco`` the evaluation runs on the host (CPU MuJoCo, mujoco.batch, every
seed's population in one threaded batch) and only selection and mutation are jitted; the
step it compiles takes and returns the same EvoState and metrics, so the run loop does not
know which backend it drives.
"""
from __future__ import annotations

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
from mjxevo.strategies import champion as champion_lib, paper_ga
from mjxevo.strategies.base import Strategy


class EvoState(NamedTuple):
  """Everything the next generation needs; one per seed (leading axis when vmapped).

  The run's bookkeeping (key, generation, champion: strategies/champion.py) around the
  strategy's state. ``population`` is what the strategy last asked for: the genomes the
  next generation evaluates. ``strategy`` is the strategy's state after its last ``tell``
  (a fresh run: after ``init``); checkpoints written before it existed restore it from a
  fresh state (checkpoint.ADDED), which the paper's GA never reads.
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
  spec = table.build(cfg.robot, cfg.terrain, dt=s.dt, solver=s.solver, iterations=s.iterations,
                     ls_iterations=s.ls_iterations, integrator=s.integrator, cone=s.cone)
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
  pop = exp.strategy.ask(jax.random.fold_in(k_init, 1), s)
  return EvoState(key, pop, jnp.int32(0), *champion_lib.init(pop), s)


def init_states(exp: Experiment) -> EvoState:
  states = [init_state(exp, s) for s in exp.cfg.run.seeds]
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
        state.population, fit, diverged)
    told = strategy.tell(state.strategy, state.population, fit, diverged)
    pop = strategy.ask(k_ask, told)
    metrics = GenMetrics(fit[jnp.argmax(fit)], jnp.mean(fit), jnp.std(fit),
                         jnp.sum(diverged).astype(jnp.int32), champ.fitness)
    return EvoState(key, pop, state.generation + 1, *champ, told), metrics

  return advance


def _devices(state: EvoState) -> int:
  """Devices the run state is sharded over (1: unsharded)."""
  sharding = getattr(state.population, 'sharding', None)
  return len(sharding.device_set) if sharding is not None else 1


def check_chunks(cfg: Config, devices: int):
  """Every device must get an equal share of run.eval_chunks (config.validate checks the rest)."""
  k = cfg.run.eval_chunks
  if k % devices:
    raise ConfigError(f'run.eval_chunks={k}: a run over {devices} devices needs a multiple of '
                      f'{devices} (each device evaluates an equal share of the chunks)')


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


def champion_lanes(cfg: Config, robots: Sequence[int]) -> tuple[int, list[int]]:
  """(b, [lane of robot (s, robots[s]) in its chunk, for each seed s]) of a run on one
  device; ``robots`` holds a population index per seed (EvoState.champion_lane).

  Every generation evaluates the same chunk layout, so a champion re-simulated at its
  robot's lane of a b-robot batch is stepped by the program, and rounds as the lane, that
  gave it its saved fitness (mjx_rollout.record). Found by cutting robot indices into
  chunks with :func:`to_chunks` itself, so that it cannot drift from the layout of training.
  """
  p, seeds = cfg.evolution.population, len(robots)
  bad = [int(r) for r in robots if not 0 <= int(r) < p]
  if bad:
    raise ValueError(f'robot {bad[0]}: a population index must be in 0..{p - 1}')
  chunks = np.asarray(to_chunks(cfg, np.arange(seeds * p).reshape(seeds, p)))
  b = chunks.shape[1]
  where = {int(r): j % b for j, r in enumerate(chunks.reshape(-1))}
  return b, [where[s * p + int(r)] for s, r in enumerate(robots)]


def evaluate_batch(exp: Experiment, genomes: jax.Array) -> mjx_rollout.Outcome:
  """Outcome (fitness §3.5, diverged, final position) of each of (n, G) ``genomes``: their
  episodes stepped on MJX as one vmapped batch; pure and jittable (``mjxevo.evaluate_batch``).

  The training step cuts its robots into ``run.eval_chunks`` batches (evaluate_population);
  this is one batch, whose lanes round as lanes of an n-robot batch do.
  """
  if exp.on_host:
    raise ConfigError('sim.backend=mujoco steps episodes on the host; evaluate_batch runs '
                      'them on MJX (sim.backend=mjx)')
  return mjx_rollout.evaluate(exp.sim, genomes)


def evaluate_population(exp: Experiment, population: jax.Array,
                        devices: int = 1) -> mjx_rollout.Outcome:
  """Outcome (seeds, population) of every robot of an (S, P, G) population.

  The robots of every seed are evaluated as flat batches rather than under a vmap over
  seeds: a second batch axis made every step of XLA's CPU program 30% slower
  (benchmarks/NOTES.md). ``run.eval_chunks`` = k cuts the seeds × population robots into k
  chunks along ``run.shard``: chunk g is the g-th 1/k of the flat batch (``seeds``) or the
  g-th 1/k of every seed's population (``population``). Each chunk is one vmapped batch;
  over n devices, device d evaluates chunks d·k/n … (d+1)·k/n − 1 — exactly its shard of
  the run state, so no genome leaves its device — one after another (``lax.map``).

  Why chunks: a device holds one chunk's episode state at a time, which bounds memory for
  big populations; and XLA's CPU code for the episode depends on the batch size, so a robot
  rounds alike only in batches of one size. With the same k every robot is evaluated in
  the same per-chunk program whatever the device count, and a single-device run equals a
  run over any n dividing k to the bit (with single-threaded Eigen on the CPU;
  tests/test_distributed.py). k = 0 means one chunk per device.
  """
  s, p, _ = population.shape
  k = exp.cfg.run.eval_chunks or devices
  c = k // devices  # chunks per device
  by_population = exp.cfg.run.shard == 'population'

  def from_chunks(x):  # the inverse, for (c, devices · b, ...) outcomes
    t = x.shape[2:]
    x = jnp.swapaxes(x.reshape(c, devices, -1, *t), 0, 1)
    if by_population:
      x = jnp.swapaxes(x.reshape(k, s, p // k, *t), 0, 1)
    return x.reshape(s, p, *t)

  chunks = to_chunks(exp.cfg, population, devices)
  # Reshapes and transposes only, so that under sharding a device's chunks stay on it (the
  # partitioner keeps them local; a gather by index would not be).
  out = jax.lax.map(lambda x: mjx_rollout.evaluate(exp.sim, x), chunks) if c > 1 else \
      jax.tree.map(lambda x: x[None], mjx_rollout.evaluate(exp.sim, chunks[0]))
  return jax.tree.map(from_chunks, out)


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


def make_step(exp: Experiment, generations: int, devices: int = 1, layout=None):
  """jit(scan over ``generations`` of (evaluate all seeds' robots, vmap(advance) over seeds)).

  Evaluation is ``evaluate_population`` on the ``devices`` the state is sharded over
  (``layout``: its leaves' shardings, layout_of; _advance_on says how the strategy's part
  is laid out). Selection and mutation stay vmapped over seeds, so the seeds remain
  independent runs. The old state is donated.
  """
  advance = _advance_on(exp, layout)

  def generation(state: EvoState):
    population = state.population
    if layout is not None:  # evaluated where it lies, whatever layout advance asks for
      population = jax.lax.with_sharding_constraint(population, layout.population)
    out = evaluate_population(exp, population, devices)
    return advance(state, out.fitness, out.diverged)

  return _scanned(generation, generations)


def make_pair_step(exps: tuple[Experiment, ...], generations: int):
  """controller=pair: one jitted scan of generations of both halves' populations.

  ``exps`` are the halves (config.pair_halves: modular, non-modular), their states a tuple
  of EvoStates. Their robots are evaluated as one batch: every genome in the non-modular
  genome space (a modular genome tiled over the cells is the same network,
  networks.as_nonmodular), the modular seeds first, through the non-modular half's
  simulator, which is the same robot, terrain and step. Each half then selects and mutates
  its own populations with its own genome layout: two independent evolutions (§4.1), one
  batch of 2 × seeds × population robots — at 2,000 robots a call the GPU is not full, so
  twice the robots cost less than twice the time (benchmarks/RESULTS.md).
  """
  host = exps[[e.controller.kind for e in exps].index('nonmodular')]
  advances = [jax.vmap(make_advance(e)) for e in exps]

  def generation(states):
    pops = [networks.as_nonmodular(e.controller.layout, st.population)
            for e, st in zip(exps, states)]
    out = evaluate_population(host, jnp.concatenate(pops, axis=0))
    cuts = np.cumsum([st.population.shape[0] for st in states])[:-1].tolist()
    fits, divs = jnp.split(out.fitness, cuts), jnp.split(out.diverged, cuts)
    new, metrics = zip(*(adv(st, f, d) for adv, st, f, d in zip(advances, states, fits, divs)))
    return tuple(new), tuple(metrics)

  return _scanned(generation, generations)


class _HostStep:
  """backend=mujoco: ``generations`` × (host evaluation of all seeds, jitted advance).

  Called like the compiled MJX step: EvoState (seeds leading) → (EvoState, GenMetrics of
  (seeds, generations) arrays).
  """

  def __init__(self, exp: Experiment, state: EvoState, generations: int):
    self.exp, self.generations = exp, generations
    self.advance = jax.jit(_advance_on(exp, layout_of(state)), donate_argnums=0).lower(
        state, jnp.zeros(state.population.shape[:2], jnp.float32),
        jnp.zeros(state.population.shape[:2], bool)).compile()

  def __call__(self, state: EvoState):
    ms = []
    for _ in range(self.generations):
      pop = np.asarray(state.population)
      s, p = pop.shape[:2]
      out = mujoco_cpu.evaluate(self.exp.sim, pop.reshape(s * p, -1))
      state, m = self.advance(state, jnp.asarray(out.fitness.reshape(s, p)),
                              jnp.asarray(out.diverged.reshape(s, p)))
      ms.append(m)
    return state, jax.tree.map(lambda *xs: jnp.stack(xs, axis=1), *ms)


class CallResult(NamedTuple):
  state: EvoState  # a pair run: a tuple of them, one per half
  metrics: dict  # name → (seeds, generations) numpy arrays; a pair run: a tuple of dicts
  seconds: float


def compile_step(exp: Experiment | tuple[Experiment, ...], state: EvoState, generations: int):
  """AOT-compiles the step for this state's shapes; returns (compiled, seconds).

  A tuple of Experiments (a pair run's halves, with a tuple of states): make_pair_step.
  """
  t = time.perf_counter()
  if isinstance(exp, tuple):
    compiled = make_pair_step(exp, generations).lower(state).compile()
  elif exp.on_host:
    compiled = _HostStep(exp, state, generations)
  else:
    devices = _devices(state)
    check_chunks(exp.cfg, devices)
    compiled = make_step(exp, generations, devices, layout_of(state)).lower(state).compile()
  return compiled, time.perf_counter() - t


def run_call(compiled, state: EvoState) -> CallResult:
  t = time.perf_counter()
  state, m = compiled(state)
  # Blocks until the call is done; over several processes, a collective (distributed.py).
  m = jax.tree.map(np.asarray, distributed.gather(m))
  m = tuple(x._asdict() for x in m) if type(m) is tuple else m._asdict()  # a pair: 2
  return CallResult(state, m, time.perf_counter() - t)


def check_trainable(cfg: Config):
  if cfg.controller.kind == 'hand':
    raise ConfigError("controller=hand: the hand-designed controller has nothing to evolve; "
                      "evaluate it with `mjxevo eval controller=hand`")
