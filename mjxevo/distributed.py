"""Sharding runs over devices and hosts with JAX's own machinery (jax.sharding).

The compiled generation is vmapped over seeds (train.make_step). Placing the stacked run
state on a ``NamedSharding`` over a device ``Mesh`` is all it takes: jit follows the data
(GSPMD), so the generation stays one compiled program, partitioned by XLA.

- ``axis='seeds'``: each device holds whole populations. Evaluation, selection and
  mutation of a population then happen on its device, with no cross-device traffic
  (the vmapped lanes are independent); the seed count must divide evenly.
- ``axis='population'``: one population spans the devices (robots split over them);
  selection's gathers become collectives that XLA inserts. For populations too large for
  one device, or a single seed on many devices.

Across hosts, JAX's multi-controller runtime: every process runs this same
program, ``initialize()`` joins them (``jax.distributed.initialize``), after which
``jax.devices()`` spans every host and the same mesh code applies. Each process computes
the shards on its own devices; values that span processes are gathered with ``gather``
(a collective: every process calls it at the same point), and only process 0 writes.
On the CPU backend the cross-process collectives are gloo's, JAX's default there.
"""

from __future__ import annotations

import os
from typing import Mapping, NamedTuple

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from mjxevo.config import MAX_PROCESSES, ConfigError, RunConfig, allowed, check_coordinator

AXIS = 'devices'

# ---------------------------------------------------------------------------- processes


class Launch(NamedTuple):
  """How this process joins a distributed run; None: what JAX's cluster detection finds."""

  coordinator: str | None
  num_processes: int | None
  process_id: int | None


def _env_int(environ: Mapping[str, str], name: str, lo: int, hi: int) -> int | None:
  text = environ.get(name, '').strip()
  if not text:
    return None
  try:
    value = int(text)
  except ValueError:
    value = None
  if value is None or not lo <= value <= hi:
    raise ConfigError(f'{name}={text!r}: expected an integer {lo}..{hi}')
  return value


def _srun_tasks(environ: Mapping[str, str]) -> int:
  """Tasks of the SLURM step this process is in (0 outside one), as JAX's SlurmCluster sees it.

  SLURM_STEP_NODELIST exists only inside an srun step, so a batch script that runs mjxevo
  directly (one process of an allocation of several tasks) is not taken for one of them.
  """
  need = ('SLURM_JOB_ID', 'SLURM_STEP_NODELIST', 'SLURM_NTASKS', 'SLURM_PROCID', 'SLURM_LOCALID')
  if not all(k in environ for k in need):
    return 0
  return _env_int(environ, 'SLURM_NTASKS', 1, MAX_PROCESSES) or 0


def plan(run: RunConfig, environ: Mapping[str, str] = os.environ) -> Launch | None:
  """Whether and how this process joins a multi-process run: the config, else the environment.

  ``run.coordinator`` / ``num_processes`` / ``process_id`` fall back to MJXEVO_COORDINATOR,
  MJXEVO_NUM_PROCESSES and MJXEVO_PROCESS_ID. With ``run.distributed=auto`` a run is
  distributed when a coordinator is given or under an srun step of several tasks (JAX then
  reads the rest from SLURM); ``on`` (or MJXEVO_DISTRIBUTED=1) leaves everything missing to
  JAX's cluster detection; ``off`` never distributes. Pure: reads only its arguments.
  """
  if run.distributed == 'off':
    return None
  coordinator = run.coordinator or environ.get('MJXEVO_COORDINATOR', '').strip()
  if not run.coordinator:
    check_coordinator('MJXEVO_COORDINATOR', coordinator)
  num = run.num_processes or _env_int(environ, 'MJXEVO_NUM_PROCESSES', 1, MAX_PROCESSES)
  pid = (
    run.process_id
    if run.process_id >= 0
    else _env_int(environ, 'MJXEVO_PROCESS_ID', 0, MAX_PROCESSES - 1)
  )
  cluster = _srun_tasks(environ) > 1
  on = run.distributed == 'on' or environ.get('MJXEVO_DISTRIBUTED') == '1'
  if not (coordinator or cluster or on):
    if num is not None and num > 1:
      raise ConfigError(
        f'run.num_processes={num}: a run of several processes needs '
        "run.coordinator=host:port (or MJXEVO_COORDINATOR), process 0's address"
      )
    return None
  if coordinator and not cluster and not on and (num is None or pid is None):
    missing = 'run.num_processes' if num is None else 'run.process_id'
    raise ConfigError(
      f'run.coordinator={coordinator}: {missing} is not set (nor '
      f'MJXEVO_{missing[4:].upper()}), and no SLURM step to read it from'
    )
  if num is not None and pid is not None and pid >= num:
    key = 'run.process_id' if run.process_id >= 0 else 'MJXEVO_PROCESS_ID'
    raise ConfigError(f'{key}={pid}: allowed 0..{num - 1} for {num} processes')
  return Launch(coordinator or None, num, pid)


def initialize(launch: Launch | None) -> bool:
  """Joins the multi-controller runtime (once per process); returns whether it is distributed.

  Must come before any JAX computation (JAX refuses otherwise). A second call, e.g. by the
  next job of a sweep run in the same process, finds the runtime started and keeps it.
  """
  if launch is None:
    return jax.distributed.is_initialized()
  if jax.distributed.is_initialized():
    return True
  try:
    jax.distributed.initialize(*launch)
  except (RuntimeError, ValueError) as e:
    where = launch.coordinator or "the cluster's coordinator"
    first = next((x for x in str(e).splitlines() if x.strip()), type(e).__name__)
    raise ConfigError(
      f'cannot start the distributed run (coordinator {where}, process '
      f'{launch.process_id} of {launch.num_processes}): {first[:200]}'
    ) from None
  return True


def is_writer() -> bool:
  """Only process 0 writes metrics, checkpoints, champions and the run folder's files."""
  return jax.process_index() == 0


def gather(tree):
  """Each leaf's whole value on this process: a collective, so every process calls it.

  In a single process the tree comes back as it is (its arrays are all addressable here).
  Typed PRNG keys are not handled: the run state holds raw uint32 keys.
  """
  if jax.process_count() == 1:
    return tree
  from jax.experimental import multihost_utils

  def one(x):
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
      return multihost_utils.process_allgather(x, tiled=True)
    return np.asarray(x)

  return jax.tree.map(one, tree)


def agree(values) -> np.ndarray:
  """Every process's ``values`` (small ints), stacked by process index: (processes, k)."""
  mine = np.asarray(values, np.int32).reshape(1, -1)
  if jax.process_count() == 1:
    return mine
  from jax.experimental import multihost_utils

  return np.asarray(multihost_utils.process_allgather(mine[0]))


def check_run(devices: str, backend: str):
  """What a run over several processes cannot do, refused before anything is built."""
  n = jax.process_count()
  if n == 1:
    return
  if devices == 'one':
    raise ConfigError(
      f'run.devices=one: this run has {n} processes, each of which must hold '
      'a part of it; use run.devices=all'
    )
  if backend == 'mujoco':
    raise ConfigError(
      f"sim.backend=mujoco runs on one host's CPU, not over {n} processes; "
      'use sim.backend=mjx, or run.distributed=off'
    )


# ---------------------------------------------------------------------------- devices


def make_mesh(devices: str | int = 'all') -> Mesh:
  """A 1-D mesh over all devices (every host's), the first `devices` of them, or one."""
  devs = jax.devices()
  if devices == 'one':
    devs = devs[:1]
  elif isinstance(devices, int):
    if not 1 <= devices <= len(devs):
      raise ConfigError(
        f"run.devices={devices}: allowed 1..{len(devs)} (devices present), 'one' or 'all'"
      )
    devs = devs[:devices]
  elif devices != 'all':
    raise ConfigError(f"run.devices={devices!r}: allowed 'one', 'all' or a count")
  return Mesh(np.asarray(devs), (AXIS,))


def state_sharding(mesh: Mesh, state, axis: str = 'seeds'):
  """Shardings for a stacked EvoState (leading axis: seeds; population: axis 1)."""
  n = mesh.devices.size
  seeds = state.population.shape[0]
  pop = state.population.shape[1]
  if axis == 'seeds':
    if seeds % n:
      raise ConfigError(
        f'run.seeds: {seeds} seeds cannot be split evenly over {n} devices; '
        f'use a multiple of {n}, or run.shard=population'
      )
    return jax.tree.map(lambda x: NamedSharding(mesh, P(AXIS)), state)
  if axis == 'population':
    if pop % n:
      raise ConfigError(
        f'evolution.population={pop} cannot be split evenly over {n} devices; use a multiple of {n}'
      )

    def spec(x):
      return NamedSharding(mesh, P(None, AXIS) if x.ndim >= 2 and x.shape[1] == pop else P())

    return jax.tree.map(spec, state)
  raise ConfigError(f'run.shard={axis!r}: ' + allowed(RunConfig, 'shard'))


def place(state, mesh: Mesh, axis: str = 'seeds'):
  """Puts the run state on the mesh; the compiled generation then runs partitioned.

  Over several processes each holds the whole state (computed alike from the seeds, or read
  from the same checkpoint) and puts only its own devices' slices of it.
  """
  shardings = state_sharding(mesh, state, axis)
  if jax.process_count() == 1:
    return jax.device_put(state, shardings)

  def put(x, sharding):
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

  return jax.tree.map(put, state, shardings)
