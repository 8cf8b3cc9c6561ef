"""One process's rows for issue 21's device check (benchmarks/device_step21.sh).

    python -m benchmarks.step21 --label NAME --json PATH [--sizes 200,2000,4000]
                                [--steps 1000] [--repeats 2] [OVERRIDES...]

For the composed config (e.g. ``sim.deterministic=on``, ``sim.backend=warp``), at each size:
the experiment built (its seconds: the model, the initial state's compile), the evaluation
compiled (seconds), run ``--repeats`` times (robot-steps/s of the fastest), and a digest of
the fitness vector (``fitness_sha1``) with whether the repeats in this process agreed.
Each row is appended to ``--json`` (one JSON object a line) as soon as it is measured, so a
process cut off by its timeout keeps what it did; the shell script compares the digests of
two processes of one config. Benchmarks, not tests: nothing here asserts.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import jax
import jax.numpy as jnp


def main(argv=None):
  from benchmarks import harness
  from mjxevo import cli, train
  from mjxevo.sim import deterministic

  p = argparse.ArgumentParser(prog='python -m benchmarks.step21')
  p.add_argument('overrides', nargs='*')
  p.add_argument('--label', required=True)
  p.add_argument('--json', required=True, help='rows are appended here, one a line')
  p.add_argument('--sizes', type=harness._ints, default=[200, 2000, 4000])
  p.add_argument('--steps', type=int, default=1000)
  p.add_argument('--repeats', type=int, default=2)
  a = p.parse_args(argv)
  cfg = cli.compose(a.overrides)
  device = jax.devices()[0]
  for n in a.sizes:
    row = {
      'label': a.label,
      'overrides': a.overrides,
      'robots': n,
      'steps': a.steps,
      'backend': cfg.sim.backend,
      'deterministic': cfg.sim.deterministic,
      'fixed_sums': deterministic.resolve(cfg.sim.deterministic, device.platform),
      'device': f'{device.platform}:{device.device_kind}',
      'xla_flags': os.environ.get('XLA_FLAGS', ''),
      'cache': bool(os.environ.get('JAX_COMPILATION_CACHE_DIR')),
      'pid': os.getpid(),
    }
    try:
      sized = cfg.replace(
        sim=dataclasses.replace(cfg.sim, episode_s=a.steps * cfg.sim.dt),
        evolution=dataclasses.replace(cfg.evolution, population=n),
      )
      t = time.perf_counter()
      exp = train.make_experiment(sized)
      row['make_s'] = time.perf_counter() - t
      g = jax.device_put(jnp.asarray(harness._genomes(exp, n)), device)
      compile_s, times, out, same = harness._compile_and_time(exp, g, a.repeats)
      row.update(
        compile_s=compile_s,
        run_s=min(times),
        run_s_all=times,
        robot_steps_per_s=n * a.steps / min(times),
        mean_fitness=float(out.fitness.mean()),
        diverged=int(out.diverged.sum()),
        peak_device_bytes=harness._peak_bytes(device),
        **same,
      )
    except Exception as e:  # a row says what failed; the next size still runs
      row['error'] = f'{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ""}'[:300]
    with open(a.json, 'a') as f:
      f.write(json.dumps(row) + '\n')
    rate = row.get('robot_steps_per_s')
    print(
      f'step21 {a.label} {n} robots: '
      + (
        f'{rate:.4g} robot-steps/s, compile {row["compile_s"]:.1f} s, '
        f'digest {row["fitness_sha1"]}, repeats identical {row["repeats_identical"]}'
        if rate
        else row['error']
      ),
      file=sys.stderr,
      flush=True,
    )


def table(rows: list[dict]) -> str:
  """The speed rows side by side, then the digests of each config across processes."""
  lines = [
    '| label | backend | fixed sums | robots | make s | compile s | robot-steps/s | '
    'repeats identical | digest | mean fitness |',
    '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
  ]
  for r in rows:
    if 'error' in r:
      lines.append(
        f'| {r["label"]} | {r["backend"]} | {r["fixed_sums"]} | {r["robots"]} | '
        f'error: {r["error"]} | | | | | |'
      )
      continue
    lines.append(
      f'| {r["label"]} | {r["backend"]} | {r["fixed_sums"]} | {r["robots"]} | '
      f'{r["make_s"]:.1f} | {r["compile_s"]:.1f} | {r["robot_steps_per_s"] / 1e6:.3f} M | '
      f'{r["repeats_identical"]} | {r["fitness_sha1"]} | {r["mean_fitness"]:.5f} |'
    )
  groups = {}
  for r in rows:
    if 'error' in r:
      continue
    key = (r['backend'], r['fixed_sums'], r['xla_flags'], r['cache'], r['robots'], r['steps'])
    groups.setdefault(key, []).append(r)
  lines += [
    '',
    '| backend | fixed sums | XLA_FLAGS | compile cache | robots | processes | digests | '
    'same across processes |',
    '| --- | --- | --- | --- | --- | --- | --- | --- |',
  ]
  for (backend, fixed, flags, cache, n, _), rs in groups.items():
    digests = [r['fitness_sha1'] for r in rs]
    verdict = 'one process' if len(rs) < 2 else ('yes' if len(set(digests)) == 1 else 'NO')
    lines.append(
      f'| {backend} | {fixed} | {flags or "-"} | {cache} | {n} | {len(rs)} | '
      f'{" ".join(digests)} | {verdict} |'
    )
  return '\n'.join(lines)


if __name__ == '__main__':
  if sys.argv[1:2] == ['--table']:
    with open(sys.argv[2]) as f:
      print(table([json.loads(x) for x in f if x.strip()]))
  else:
    main()
