"""What one MJX step costs on the device: kernels per step, busy time, the top kernels.

    python -m benchmarks.profile_step [OVERRIDES...] [--robots 200,2000] [--steps 200]

Issue 8 asks, where a speed target is missed, what bounds it. This traces one compiled
evaluation (``mjx_rollout.evaluate``, the training workload without selection) with
``jax.profiler`` and reads the trace back with ``jax.profiler.ProfileData``: every event
on the device's stream lines is one kernel (or copy/memset) the GPU ran. Per step:

- kernels: device events / steps — the launch chain XLA emits for one MJX step;
- busy ms: the summed event durations / steps — the time the GPU actually computed;
- wall ms: the run's wall time / steps.

busy ≪ wall means the step is bound by launches and host round trips (the while loops'
predicates), not by arithmetic; busy ≈ wall and rising with robots means it is bound by
work. Prints a table and the 15 costliest kernels; ``--json`` writes it all.
"""
from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import json
import os
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np


def _device_events(trace_dir: str):
  """(name, duration_ns) of every event on a device plane's stream lines."""
  paths = glob.glob(os.path.join(trace_dir, '**', '*.xplane.pb'), recursive=True)
  if not paths:
    raise FileNotFoundError(f'no .xplane.pb under {trace_dir}')
  data = jax.profiler.ProfileData.from_file(max(paths, key=os.path.getmtime))
  events, seen = [], []
  for plane in data.planes:
    seen.append(f'{plane.name}: ' + ', '.join(line.name for line in plane.lines))
    if not plane.name.startswith('/device:'):
      continue
    for line in plane.lines:
      # Stream lines hold what ran; XLA's "Ops"/"Modules" lines only group them.
      if 'stream' not in line.name.lower():
        continue
      events.extend((e.name, e.duration_ns) for e in line.events)
  return events, seen


def profile(cfg, robots: int, steps: int) -> dict:
  from mjxevo import train
  from mjxevo.sim import mjx_rollout
  cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, backend='mjx', episode_s=steps * cfg.sim.dt))
  exp = train.make_experiment(cfg)
  g = exp.controller.init(jax.random.PRNGKey(0), robots) if exp.controller.genome_size else \
      jnp.zeros((robots, 0))
  f = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g)).lower(g).compile()
  jax.block_until_ready(f(g))  # warm: allocations, autotuning
  with tempfile.TemporaryDirectory() as d:
    jax.profiler.start_trace(d)
    t = time.perf_counter()
    jax.block_until_ready(f(g))
    wall = time.perf_counter() - t
    jax.profiler.stop_trace()
    events, planes = _device_events(d)
  by_name = collections.defaultdict(lambda: [0, 0])
  for name, ns in events:
    by_name[name][0] += 1
    by_name[name][1] += ns
  ranked = sorted(by_name.items(), key=lambda kv: -kv[1][1])
  busy = sum(ns for _, ns in events) * 1e-9
  return {
      'robots': robots, 'steps': steps, 'device': jax.devices()[0].device_kind,
      'kernels_per_step': len(events) / steps, 'busy_ms_per_step': busy / steps * 1e3,
      'wall_ms_per_step': wall / steps * 1e3, 'distinct_kernels': len(by_name),
      'planes': planes[:8],
      # Every kernel, costliest first (the table prints 15): where the launches go.
      'top': [{'name': n[:90], 'count_per_step': c / steps, 'ms_per_step': ns * 1e-6 / steps}
              for n, (c, ns) in ranked],
  }


def main(argv=None):
  from mjxevo import cli
  p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  p.add_argument('overrides', nargs='*')
  p.add_argument('--robots', default='200,2000')
  p.add_argument('--steps', type=int, default=200)
  p.add_argument('--json', metavar='PATH')
  a = p.parse_args(argv)
  cfg = cli.compose(a.overrides)
  rows = [profile(cfg, int(n), a.steps) for n in a.robots.split(',')]
  print(f'{"robots":>6} {"kernels/step":>12} {"busy ms/step":>12} {"wall ms/step":>12} {"distinct":>8}')
  for r in rows:
    print(f'{r["robots"]:6d} {r["kernels_per_step"]:12.1f} {r["busy_ms_per_step"]:12.3f} '
          f'{r["wall_ms_per_step"]:12.3f} {r["distinct_kernels"]:8d}')
  for r in rows:
    if not r['kernels_per_step']:
      print('no device stream events; planes seen:', *r['planes'], sep='\n  ')
    print(f'\ncostliest kernels at {r["robots"]} robots (per step):')
    for t in r['top'][:15]:
      print(f'  {t["ms_per_step"]:8.4f} ms  ×{t["count_per_step"]:6.1f}  {t["name"]}')
  if a.json:
    with open(a.json, 'w') as f:
      json.dump(rows, f, indent=1)


if __name__ == '__main__':
  main()
