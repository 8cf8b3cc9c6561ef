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
work. Prints a table and the 15 costliest kernels, each with the source lines its fusion
was made of (read from the compiled program's HLO: :func:`hlo_sources`), so that a costly
kernel names the MJX or mjxevo code to change; ``--json`` writes it all.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import functools
import glob
import gzip
import json
import os
import re
import tempfile
import time

import jax
import jax.numpy as jnp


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


def _tables(text: str) -> dict[str, dict[int, str]]:
  """The HLO text's FileNames, FunctionNames, FileLocations and StackFrames tables."""
  tables, current = {}, None
  for line in text.splitlines():
    if line in ('FileNames', 'FunctionNames', 'FileLocations', 'StackFrames'):
      current = tables.setdefault(line, {})
    elif current is not None and (m := re.match(r'^(\d+) (.*)$', line)):
      current[int(m.group(1))] = m.group(2)
    else:
      current = None
  return tables


def hlo_sources(text: str, depth: int = 3) -> dict[str, list[str]]:
  """Kernel name → where its fusion's instructions come from, most frequent first: the
  innermost source line and, in brackets, the stage that called it (the outermost frame
  below mjx_rollout.py: MJX's ``collision``, ``kinematics``, mjxevo's solver, ...).

  Read from an optimised HLO module's text (``compiled.as_text()``): a profile's kernel is
  named after its fusion instruction with '.' as '_' (``loop_add_fusion.3`` runs as
  ``loop_add_fusion_3``); each instruction's ``stack_frame_id`` points into the module's
  StackFrames table, whose ``parent_frame_id`` is printed one above the parent's id
  (checked on this tree's CPU HLO: chains read ``quat_to_mat ← kinematics ← forward``
  only so). ``depth`` entries per kernel at most.
  """
  t = _tables(text)
  fields = lambda v: {k: int(x) for k, x in re.findall(r'(\w+)=(\d+)', v)}
  files = {k: v.strip('"').rsplit('/', 1)[-1] for k, v in t.get('FileNames', {}).items()}
  funcs = {k: v.strip('"').replace('.<locals>', '') for k, v in t.get('FunctionNames', {}).items()}
  locs = {}
  for k, v in t.get('FileLocations', {}).items():
    f = fields(v)
    locs[k] = (
      files.get(f.get('file_name_id'), '?'),
      f'{files.get(f.get("file_name_id"), "?")}:'
      f'{f.get("line", "?")} {funcs.get(f.get("function_name_id"), "?")}',
    )
  raw = {k: fields(v) for k, v in t.get('StackFrames', {}).items()}

  @functools.lru_cache(maxsize=None)
  def where(frame: int) -> str:
    chain, cur = [], frame
    while cur in raw and len(chain) < 64:
      chain.append(locs.get(raw[cur].get('file_location_id'), ('?', '?')))
      cur = raw[cur].get('parent_frame_id', 0) - 1
    if not chain:
      return '?'
    top = next((i for i, (file, _) in enumerate(chain) if file == 'mjx_rollout.py'), len(chain))
    below = [loc for _, loc in chain[:top] if not loc.endswith('wrapper')]  # decorators
    stage = below[-1] if below else None
    return chain[0][1] + (f' [{stage}]' if stage and stage != chain[0][1] else '')

  computations, fusions, current = collections.defaultdict(list), {}, None
  for line in text.splitlines():
    if m := re.match(r'^(?:ENTRY )?%([\w.\-]+) .*\{$', line):
      current = m.group(1)
      continue
    name = re.match(r'^\s*(?:ROOT\s+)?%([\w.\-]+) = ', line)
    if current is None or not name:
      continue
    frame = re.search(r'stack_frame_id=(\d+)', line)
    here = where(int(frame.group(1))) if frame else None
    if here:
      computations[current].append(here)
    called = re.search(r' fusion\(.*calls=%([\w.\-]+)', line)
    if called:
      fusions[name.group(1)] = (called.group(1), here)
  out = {}
  for fusion, (comp, own) in fusions.items():
    lines = collections.Counter(computations.get(comp) or ([own] if own else []))
    out[fusion.replace('.', '_')] = [f for f, _ in lines.most_common(depth)]
  return out


def _stage(sources) -> str:
  """The stage of a kernel: its commonest source's caller (hlo_sources' brackets), else
  the line's function; library kernels (cuBLAS, cuSOLVER, copies) have no fusion."""
  if not sources:
    return '(no fusion: library call or copy)'
  first = sources[0]
  return first[first.index('[') + 1 : -1] if '[' in first else first.split(' ', 1)[-1]


def profile(cfg, robots: int, steps: int, hlo: str | None = None) -> dict:
  from mjxevo import train
  from mjxevo.sim import mjx_rollout

  cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, backend='mjx', episode_s=steps * cfg.sim.dt))
  exp = train.make_experiment(cfg)
  g = (
    exp.controller.init(jax.random.PRNGKey(0), robots)
    if exp.controller.genome_size
    else jnp.zeros((robots, 0))
  )
  f = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g)).lower(g).compile()
  text = f.as_text()
  sources = hlo_sources(text)
  if hlo:  # the whole optimised program, for what the table does not show
    with gzip.open(hlo, 'wt') as out:
      out.write(text)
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
  stages = collections.defaultdict(lambda: [0, 0])
  for n, (c, ns) in ranked:
    stage = stages[_stage(sources.get(n))]
    stage[0] += c
    stage[1] += ns
  return {
    'robots': robots,
    'steps': steps,
    'device': jax.devices()[0].device_kind,
    'kernels_per_step': len(events) / steps,
    'busy_ms_per_step': busy / steps * 1e3,
    'wall_ms_per_step': wall / steps * 1e3,
    'distinct_kernels': len(by_name),
    'planes': planes[:8],
    # Every kernel, costliest first (the table prints 15): where the launches go.
    # Kernels and time per step by the stage their fusion came from (hlo_sources).
    'stages': [
      {'stage': k, 'count_per_step': c / steps, 'ms_per_step': ns * 1e-6 / steps}
      for k, (c, ns) in sorted(stages.items(), key=lambda kv: -kv[1][1])
    ],
    'top': [
      {
        'name': n[:90],
        'count_per_step': c / steps,
        'ms_per_step': ns * 1e-6 / steps,
        'source': sources.get(n, []),
      }
      for n, (c, ns) in ranked
    ],
  }


def main(argv=None):
  from mjxevo import cli

  p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  p.add_argument('overrides', nargs='*')
  p.add_argument('--robots', default='200,2000')
  p.add_argument('--steps', type=int, default=200)
  p.add_argument('--json', metavar='PATH')
  p.add_argument('--hlo', metavar='DIR', help="write each size's optimised HLO text, gzipped")
  a = p.parse_args(argv)
  cfg = cli.compose(a.overrides)
  if a.hlo:
    os.makedirs(a.hlo, exist_ok=True)
  rows = [
    profile(cfg, int(n), a.steps, a.hlo and os.path.join(a.hlo, f'step-{n}.hlo.txt.gz'))
    for n in a.robots.split(',')
  ]
  print(
    f'{"robots":>6} {"kernels/step":>12} {"busy ms/step":>12} {"wall ms/step":>12} {"distinct":>8}'
  )
  for r in rows:
    print(
      f'{r["robots"]:6d} {r["kernels_per_step"]:12.1f} {r["busy_ms_per_step"]:12.3f} '
      f'{r["wall_ms_per_step"]:12.3f} {r["distinct_kernels"]:8d}'
    )
  for r in rows:
    if not r['kernels_per_step']:
      print('no device stream events; planes seen:', *r['planes'], sep='\n  ')
    print(f'\nby stage at {r["robots"]} robots (per step):')
    for t in r['stages'][:12]:
      print(f'  {t["ms_per_step"]:8.4f} ms  ×{t["count_per_step"]:6.1f}  {t["stage"]}')
    print(f'\ncostliest kernels at {r["robots"]} robots (per step):')
    for t in r['top'][:15]:
      print(
        f'  {t["ms_per_step"]:8.4f} ms  ×{t["count_per_step"]:6.1f}  {t["name"]}  '
        f'{"; ".join(t["source"])}'
      )
  if a.json:
    with open(a.json, 'w') as f:
      json.dump(rows, f, indent=1)


if __name__ == '__main__':
  main()
