"""`mjxevo bench`: MJX against the CPU MuJoCo peer, side by side, for one experiment.

    mjxevo bench [OVERRIDES...] [--quick] [--json PATH] [--steps N] [--sizes 200,2000,4000]
                 [--cpu-sizes ...] [--no-cpu] [--no-mjx-cpu] [--repeats K] [--devices 1,2,4]

For the composed config (hydra-style overrides, e.g. `experiment=flat controller=modular`):
(a) MJX on the current JAX backend at 200 robots (one population), 2,000 (10 runs) and
4,000 (10 runs × 2 controllers' worth of robots, of this controller); (b) the CPU MuJoCo
peer (mujoco.batch over all cores, the same controller code jitted on the CPU); (c) MJX
on the JAX CPU backend when the default backend is an accelerator. Each row: compile
seconds, robot-steps/s, seconds per generation (the run time scaled to the paper's 6,000
steps), peak device memory where the backend reports it, and the divergence rate.

``--devices 1,2,4`` adds (d): MJX robot-steps/s against device count. Each count runs in a
subprocess of its own, since the device count is fixed when JAX starts: on the CPU backend
with that many virtual devices (``--xla_force_host_platform_device_count``), on an
accelerator with the first that many; the robots are split over them by a NamedSharding
on a distributed.make_mesh mesh, as ``run.devices=all`` splits a run.

The genomes are the controller's random initial population (§4.1), seeds 0, 1, …, the
workload of a first generation. Benchmarks, not tests: nothing here asserts a speed.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

PAPER_STEPS = 6000


def _cfg_with_steps(cfg, steps: int):
  sim = dataclasses.replace(cfg.sim, episode_s=steps * cfg.sim.dt)
  return cfg.replace(sim=sim)


def _genomes(exp, n: int) -> np.ndarray:
  if exp.controller.genome_size == 0:
    return np.zeros((n, 0), np.float32)
  return np.asarray(exp.controller.init(jax.random.PRNGKey(0), n))


def _peak_bytes(device) -> int | None:
  try:
    stats = device.memory_stats()
  except Exception:  # backends without memory statistics (CPU)
    return None
  return int(stats['peak_bytes_in_use']) if stats and 'peak_bytes_in_use' in stats else None


def _row(name, device, n, steps, compile_s, run_s, diverged, peak=None, **extra):
  return {
    'backend': name,
    'device': device,
    'robots': n,
    'steps': steps,
    'compile_s': compile_s,
    'run_s': run_s,
    'robot_steps_per_s': n * steps / run_s,
    's_per_generation': run_s * PAPER_STEPS / steps,
    'peak_device_bytes': peak,
    'diverged_rate': float(diverged) / n,
    **extra,
  }


def _compile_and_time(exp, g, repeats: int):
  """(compile seconds, seconds of each timed run, the last Outcome in numpy, what the runs'
  fitnesses say of repeatability) of evaluating genomes `g` (placed where they should run:
  jit follows the data)."""
  from mjxevo.sim import mjx_rollout

  t = time.perf_counter()
  compiled = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g)).lower(g).compile()
  compile_s = time.perf_counter() - t
  times, fitness = [], []
  for _ in range(repeats):
    t = time.perf_counter()
    out = jax.tree.map(np.asarray, compiled(g))
    times.append(time.perf_counter() - t)
    fitness.append(out.fitness)
  # A GPU need not give the same bits twice (benchmarks/NOTES.md §2g): the digest compares
  # runs across processes, `repeats_identical` the runs of this one.
  same = {
    'fitness_sha1': hashlib.sha1(fitness[-1].tobytes()).hexdigest()[:16],
    'repeats_identical': all(np.array_equal(f, fitness[0]) for f in fitness),
  }
  return compile_s, times, out, same


def bench_mjx(cfg, n: int, steps: int, repeats: int = 2, device=None) -> dict:
  """MJX evaluation of n robots for `steps` steps on `device` (default: the default one)."""
  from mjxevo import train

  cfg = _cfg_with_steps(cfg.replace(sim=dataclasses.replace(cfg.sim, backend='mjx')), steps)
  device = device or jax.devices()[0]
  with jax.default_device(device):
    exp = train.make_experiment(cfg)
    g = jax.device_put(jnp.asarray(_genomes(exp, n)), device)
    compile_s, times, out, same = _compile_and_time(exp, g, repeats)
  return _row(
    'mjx',
    f'{device.platform}:{device.device_kind}',
    n,
    steps,
    compile_s,
    min(times),
    out.diverged.sum(),
    _peak_bytes(device),
    mean_fitness=float(out.fitness.mean()),
    run_s_all=times,
    **same,
  )


def bench_mjx_sharded(cfg, n: int, steps: int, devices: int, repeats: int = 2) -> dict:
  """bench_mjx with the n robots split over the first ``devices`` devices."""
  from jax.sharding import NamedSharding
  from jax.sharding import PartitionSpec as P

  from mjxevo import distributed, train

  if n % devices:
    raise ValueError(
      f'--devices {devices}: {n} robots cannot be split evenly; use sizes '
      f'that are multiples of every device count'
    )
  cfg = _cfg_with_steps(cfg.replace(sim=dataclasses.replace(cfg.sim, backend='mjx')), steps)
  mesh = distributed.make_mesh(devices)
  exp = train.make_experiment(cfg)
  g = jax.device_put(jnp.asarray(_genomes(exp, n)), NamedSharding(mesh, P(distributed.AXIS)))
  compile_s, times, out, same = _compile_and_time(exp, g, repeats)
  d = mesh.devices.flat[0]
  virtual = ' virtual' if d.platform == 'cpu' and devices > 1 else ''
  return _row(
    'mjx',
    f'{d.platform}:{d.device_kind} ×{devices}{virtual}',
    n,
    steps,
    compile_s,
    min(times),
    out.diverged.sum(),
    _peak_bytes(d),
    devices=devices,
    mean_fitness=float(out.fitness.mean()),
    run_s_all=times,
    **same,
  )


_DEVICE_WORKER = r"""
import json, sys
sys.path.insert(0, {root!r})
from benchmarks import harness
from mjxevo import cli
a = json.loads(sys.argv[1])
cfg = cli.compose(a['overrides'])
rows = [harness.bench_mjx_sharded(cfg, n, a['steps'], a['devices'], a['repeats'])
        for n in a['sizes']]
print(json.dumps({{'rows': rows, 'device_count': __import__('jax').device_count()}}))
"""


def bench_devices(
  overrides: list[str], sizes: list[int], steps: int, devices: int, repeats: int = 2
) -> list[dict]:
  """Rows of bench_mjx_sharded for ``devices`` devices, measured in a fresh subprocess."""
  import subprocess

  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  flags = [
    f
    for f in os.environ.get('XLA_FLAGS', '').split()
    if not f.startswith('--xla_force_host_platform_device_count')
  ]
  env = {
    **os.environ,
    'XLA_FLAGS': ' '.join([*flags, f'--xla_force_host_platform_device_count={devices}']),
  }
  payload = json.dumps(
    {'overrides': overrides, 'sizes': sizes, 'steps': steps, 'devices': devices, 'repeats': repeats}
  )
  r = subprocess.run(
    [sys.executable, '-c', _DEVICE_WORKER.format(root=root), payload],
    env=env,
    capture_output=True,
    text=True,
  )
  if r.returncode:
    tail = (r.stderr.strip().splitlines() or ['no output'])[-1]
    raise RuntimeError(f'bench --devices {devices}: the subprocess failed: {tail}')
  return json.loads(r.stdout.strip().splitlines()[-1])['rows']


def bench_cpu(cfg, n: int, steps: int, threads: int = 0) -> dict:
  """The CPU MuJoCo peer (mujoco.batch) on the same robots and genomes."""
  from mjxevo import train
  from mjxevo.sim import mujoco_cpu

  cfg = _cfg_with_steps(cfg, steps)
  cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, backend='mujoco', threads=threads))
  exp = train.make_experiment(cfg)
  g = _genomes(exp, n)
  t = time.perf_counter()
  mujoco_cpu.evaluate(exp.sim, g[:1], steps=2)  # jits the controller for the batch shape
  mujoco_cpu.evaluate(exp.sim, g, steps=2)
  compile_s = time.perf_counter() - t
  t = time.perf_counter()
  out = mujoco_cpu.evaluate(exp.sim, g)
  run_s = time.perf_counter() - t
  return _row(
    'mujoco',
    f'cpu:{exp.sim.threads} threads',
    n,
    steps,
    compile_s,
    run_s,
    out.diverged.sum(),
    None,
    mean_fitness=float(out.fitness.mean()),
    threads=exp.sim.threads,
  )


def versions() -> dict:
  import mujoco

  out = {
    'python': platform.python_version(),
    'jax': jax.__version__,
    'mujoco': mujoco.__version__,
    'jax_backend': jax.default_backend(),
    'devices': [str(d.device_kind) for d in jax.devices()],
    'cpu_count': os.cpu_count(),
    'machine': platform.machine(),
    'date': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC'),
    'matmul_precision': os.environ.get('JAX_DEFAULT_MATMUL_PRECISION'),
  }
  try:
    import importlib.metadata as md

    out['mujoco_mjx'] = md.version('mujoco-mjx')
    out['jaxlib'] = md.version('jaxlib')
  except Exception:
    pass
  return out


def _table(rows: list[dict]) -> str:
  cpu = {r['robots']: r['robot_steps_per_s'] for r in rows if r['backend'] == 'mujoco'}
  one = {r['robots']: r['robot_steps_per_s'] for r in rows if r.get('devices') == 1}
  head = (
    f'{"backend":7} {"device":28} {"robots":>6} {"steps":>5} {"compile s":>9} '
    f'{"robot-steps/s":>13} {"s/gen@6000":>10} {"peak MiB":>8} {"diverged":>8} {"×CPU MuJoCo":>11}'
    f' {"devices":>7} {"×1 device":>9}'
  )
  lines = [head, '-' * len(head)]
  for r in rows:
    peak = '-' if r['peak_device_bytes'] is None else f'{r["peak_device_bytes"] / 2**20:.0f}'
    ratio = cpu.get(r['robots'])
    ratio = '-' if ratio is None else f'{r["robot_steps_per_s"] / ratio:.2f}'
    devices = r.get('devices')
    scale = one.get(r['robots']) if devices else None
    scale = '-' if scale is None else f'{r["robot_steps_per_s"] / scale:.2f}'
    lines.append(
      f'{r["backend"]:7} {r["device"][:28]:28} {r["robots"]:6d} {r["steps"]:5d} '
      f'{r["compile_s"]:9.1f} {r["robot_steps_per_s"]:13.4g} '
      f'{r["s_per_generation"]:10.3g} {peak:>8} {r["diverged_rate"]:8.2%} {ratio:>11}'
      f' {devices or "-":>7} {scale:>9}'
    )
  return '\n'.join(lines)


def _ints(s: str) -> list[int]:
  return [int(x) for x in s.split(',') if x]


def parse(argv: list[str]):
  from mjxevo.usage import Parser  # the CLI's one-line errors, exit 2

  p = Parser(prog='mjxevo bench', description=__doc__.split('\n\n')[0])
  p.add_argument('overrides', nargs='*', help='hydra-style overrides, e.g. controller=nonmodular')
  p.add_argument(
    '--quick', action='store_true', help='small sizes and few steps (1–2 min, 2 cores)'
  )
  p.add_argument('--json', metavar='PATH', help='write every row and the versions as JSON')
  p.add_argument('--steps', type=int, help='steps per episode (default 1000; quick 200)')
  p.add_argument('--sizes', type=_ints, help='MJX robot counts (default 200,2000,4000)')
  p.add_argument('--cpu-sizes', type=_ints, help='CPU MuJoCo robot counts (default: --sizes)')
  p.add_argument('--mjx-cpu-sizes', type=_ints, help='MJX-on-CPU robot counts (default 200)')
  p.add_argument('--threads', type=int, default=0, help='CPU MuJoCo threads (0: all cores)')
  p.add_argument('--repeats', type=int, default=2, help='timed MJX runs per size (min taken)')
  p.add_argument('--no-cpu', action='store_true', help='skip the CPU MuJoCo peer')
  p.add_argument('--no-mjx-cpu', action='store_true', help='skip MJX on the CPU backend')
  p.add_argument(
    '--devices',
    type=_ints,
    default=[],
    help='device counts: MJX at --sizes split over each many devices (virtual '
    'CPU devices on the CPU backend), each count in its own subprocess',
  )
  a = p.parse_args(argv)
  if any(d < 1 for d in a.devices):
    p.error(f'--devices {",".join(map(str, a.devices))}: counts must be >= 1')
  if a.quick:
    a.steps = a.steps or 200
    a.sizes = a.sizes or [16, 64]
    a.mjx_cpu_sizes = a.mjx_cpu_sizes or [16]
  a.steps = a.steps or 1000
  a.sizes = a.sizes or [200, 2000, 4000]
  a.cpu_sizes = a.cpu_sizes or a.sizes
  a.mjx_cpu_sizes = a.mjx_cpu_sizes or [200]
  uneven = [(n, d) for d in a.devices for n in a.sizes if n % d]
  if uneven:
    p.error(
      f'--sizes {uneven[0][0]} cannot be split evenly over --devices {uneven[0][1]}; use '
      'sizes that are multiples of every device count'
    )
  return a


def run(cfg, a, log=print) -> dict:
  rows = []
  for n in a.sizes:
    rows.append(bench_mjx(cfg, n, a.steps, a.repeats))
    row = rows[-1]
    log(f'bench: mjx {row["device"]} {n} robots: {row["robot_steps_per_s"]:.4g} robot-steps/s')
  if not a.no_cpu:
    for n in a.cpu_sizes:
      rows.append(bench_cpu(cfg, n, a.steps, a.threads))
      log(f'bench: mujoco {n} robots: {rows[-1]["robot_steps_per_s"]:.4g} robot-steps/s')
  for d in a.devices:
    rows.extend(bench_devices(a.overrides, a.sizes, a.steps, d, a.repeats))
    log(
      f'bench: mjx on {d} device(s): '
      + ', '.join(
        f'{r["robots"]} robots {r["robot_steps_per_s"]:.4g}' for r in rows[-len(a.sizes) :]
      )
      + ' robot-steps/s'
    )
  if not a.no_mjx_cpu and jax.default_backend() != 'cpu':
    for n in a.mjx_cpu_sizes:
      rows.append(bench_mjx(cfg, n, a.steps, 1, device=jax.devices('cpu')[0]))
      log(f'bench: mjx cpu {n} robots: {rows[-1]["robot_steps_per_s"]:.4g} robot-steps/s')
  return {
    'config': {
      'experiment': cfg.experiment,
      'controller': cfg.controller.kind,
      'sim': dataclasses.asdict(cfg.sim),
    },
    'versions': versions(),
    'rows': rows,
  }


def cmd_bench(argv: list[str]):
  from mjxevo import cli

  a = parse(argv)
  cfg = cli.compose(a.overrides)
  result = run(cfg, a, log=lambda m: print(m, file=sys.stderr, flush=True))
  print(_table(result['rows']))
  if a.json:
    with open(a.json, 'w') as f:
      json.dump(result, f, indent=1)
  return result
