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

Across hosts, ``initialize()`` calls ``jax.distributed.initialize`` (coordinator address,
process count and id from arguments or the environment, e.g. under SLURM), after which
``jax.devices()`` spans every host and the same mesh code applies; only process 0 writes.
"""
from __future__ import annotations

import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from mjxevo.config import ConfigError

AXIS = 'devices'


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> bool:
  """Starts JAX's multi-controller runtime when asked (arguments or MJXEVO_COORDINATOR…).

  Returns whether it did. With no coordinator anywhere, a single-process run is assumed;
  under SLURM, jax.distributed.initialize() finds everything by itself when
  MJXEVO_DISTRIBUTED=1 is set.
  """
  coordinator = coordinator or os.environ.get('MJXEVO_COORDINATOR')
  if coordinator is None and os.environ.get('MJXEVO_DISTRIBUTED') != '1':
    return False
  if num_processes is None and 'MJXEVO_NUM_PROCESSES' in os.environ:
    num_processes = int(os.environ['MJXEVO_NUM_PROCESSES'])
  if process_id is None and 'MJXEVO_PROCESS_ID' in os.environ:
    process_id = int(os.environ['MJXEVO_PROCESS_ID'])
  jax.distributed.initialize(coordinator, num_processes, process_id)
  return True


def is_writer() -> bool:
  """Only process 0 writes metrics, checkpoints and champions."""
  return jax.process_index() == 0


def make_mesh(devices: str | int = 'all') -> Mesh:
  """A 1-D mesh over all devices (every host's), the first `devices` of them, or one."""
  devs = jax.devices()
  if devices == 'one':
    devs = devs[:1]
  elif isinstance(devices, int):
    if not 1 <= devices <= len(devs):
      raise ConfigError(f'run.devices={devices}: allowed 1..{len(devs)} (devices present), '
                        "'one' or 'all'")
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
      raise ConfigError(f'run.seeds: {seeds} seeds cannot be split evenly over {n} devices; '
                        f'use a multiple of {n}, or run.shard=population')
    return jax.tree.map(lambda x: NamedSharding(mesh, P(AXIS)), state)
  if axis == 'population':
    if pop % n:
      raise ConfigError(f'evolution.population={pop} cannot be split evenly over {n} devices; '
                        f'use a multiple of {n}')

    def spec(x):
      return NamedSharding(mesh, P(None, AXIS) if x.ndim >= 2 and x.shape[1] == pop else P())
    return jax.tree.map(spec, state)
  raise ConfigError(f"run.shard={axis!r}: allowed 'seeds', 'population'")


def place(state, mesh: Mesh, axis: str = 'seeds'):
  """Puts the run state on the mesh; the compiled generation then runs partitioned."""
  return jax.device_put(state, state_sharding(mesh, state, axis))
