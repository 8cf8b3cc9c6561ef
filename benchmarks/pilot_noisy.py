"""The CPU pilot evolved from perturbed starts: is its non-reproduction the mirror plane's?

Beyond the paper, and not its method. benchmarks/NOTES.md §12f found that CPU MuJoCo
(float64, one exact start) lets modular champions walk exactly on the robot's mirror plane,
knife-edge gaits that a 1e-6 push undoes; the study's float32 MJX breaks that symmetry by
round-off. Here the pilot's evolution (benchmarks/pilot_cpu.py: its configs, seeds, GA and
keys) is run again with every episode of every generation started from joint velocities
perturbed by ``eps``·N(0, 1) (the study's robust starts are 1e-6: study_robust.starts_noise), drawn
afresh for each robot and generation from the seed's run key (``fold_in``: the GA's own
stream is untouched, so ``--eps 0`` is pilot_cpu's run to the bit). The champions are then
judged on the study's 32 starts like the pilot's (benchmarks/pilot_robust.py).

  python -m benchmarks.pilot_noisy OUT_DIR EXPERIMENT [--eps 1e-6] [--generations 30]
      [--controllers modular,nonmodular] [OVERRIDES...]

Each ``OUT_DIR/EXPERIMENT/CONTROLLER`` is a run folder as pilot_robust reads one
(config.json, metrics.jsonl, champions.npz) with its state after every generation
(``state.npz``, written atomically); a rerun resumes from it, and a larger
``--generations`` continues. One line a generation.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.pilot_cpu import COMMON, CONTROLLERS, SEEDS

NOISE_TAG = 0x5EED  # folded into a seed's run key for its generation's start perturbations


def compose(experiment: str, controller: str, overrides: list[str]):
  import mjxevo

  seeds = ','.join(map(str, SEEDS))
  return mjxevo.compose(
    [*COMMON, f'experiment={experiment}', f'controller={controller}', f'seeds=[{seeds}]']
    + overrides
  )


def pushes(keys, population: int, nv: int, eps: float) -> np.ndarray:
  """(seeds · population, nv) joint-velocity perturbations of one generation: eps·N(0, 1)
  from each seed's run key (EvoState.key, (seeds, 2)) folded with NOISE_TAG."""
  import jax

  def one(k):
    return jax.random.normal(jax.random.fold_in(k, NOISE_TAG), (population, nv))

  return np.asarray(jax.vmap(one)(keys), np.float64).reshape(-1, nv) * eps


def _save_state(path: Path, states, rows: list[dict]):
  import jax

  from mjxevo import runio

  buf = io.BytesIO()
  leaves = {f'leaf_{i}': np.asarray(x) for i, x in enumerate(jax.tree.leaves(states))}
  np.savez(buf, rows=json.dumps(rows), **leaves)
  runio.atomic_write_bytes(path, buf.getvalue())


def _load_state(path: Path, template) -> tuple[object, list[dict]]:
  import jax
  import jax.numpy as jnp

  leaves, treedef = jax.tree.flatten(template)
  with np.load(path) as z:
    saved = [z[f'leaf_{i}'] for i in range(len(leaves))]
    rows = json.loads(str(z['rows']))
  for a, ref in zip(saved, leaves):
    if a.shape != ref.shape or a.dtype != ref.dtype:
      raise SystemExit(f'{path}: a state of another config ({a.dtype}{list(a.shape)})')
  return jax.tree.unflatten(treedef, [jnp.asarray(a) for a in saved]), rows


def evolve(run: Path, cfg, eps: float, generations: int) -> list[dict]:
  """Evolves ``cfg``'s seeds to ``generations`` in folder ``run`` from perturbed starts."""
  import jax
  import jax.numpy as jnp

  from mjxevo import runio, train
  from mjxevo.sim import mujoco_cpu

  exp = train.make_experiment(cfg)
  run.mkdir(parents=True, exist_ok=True)
  if not (run / 'config.json').is_file():
    runio.write_config(run, cfg, exp.spec.xml)
  elif runio.read_config(run).resume_hash() != cfg.resume_hash():
    raise SystemExit(f'{run}: trained under another config')
  meta = run / 'noise.json'
  if meta.is_file() and json.loads(meta.read_text())['eps'] != eps:
    raise SystemExit(f'{run}: evolved with eps={json.loads(meta.read_text())["eps"]}')
  runio.atomic_write_bytes(meta, json.dumps({'eps': eps, 'tag': NOISE_TAG}).encode())
  states, rows = train.init_states(exp), []
  if (run / 'state.npz').is_file():
    states, rows = _load_state(run / 'state.npz', states)
  advance = jax.jit(jax.vmap(train.make_advance(exp)))
  s, p = len(cfg.run.seeds), cfg.evolution.population
  nv = exp.sim.model.nv
  while int(states.generation[0]) < generations:
    t = time.perf_counter()
    g = int(states.generation[0])
    pop = np.asarray(states.population).reshape(s * p, -1)
    out = mujoco_cpu.evaluate(exp.sim, pop, dqvel=pushes(states.key, p, nv, eps))
    states, m = advance(
      states, jnp.asarray(out.fitness.reshape(s, p)), jnp.asarray(out.diverged.reshape(s, p))
    )
    m = {k: np.asarray(v) for k, v in m._asdict().items()}
    for i, seed in enumerate(cfg.run.seeds):
      rows.append(
        {
          'generation': g,
          'seed': seed,
          'best': float(m['best'][i]),
          'mean': float(m['mean'][i]),
          'std': float(m['std'][i]),
          'diverged': int(m['diverged'][i]),
          'champion': float(m['champion_fitness'][i]),
        }
      )
    _save_state(run / 'state.npz', states, rows)
    champ = np.asarray(states.champion_fitness)
    print(
      f'{run}: generation {g + 1}/{generations}, champions {[round(float(x), 2) for x in champ]} '
      f'({time.perf_counter() - t:.0f} s)',
      flush=True,
    )
  runio.atomic_write_bytes(
    run / runio.METRICS, ''.join(json.dumps(r) + '\n' for r in rows).encode()
  )
  runio.save_champions(
    run,
    cfg.run.seeds,
    np.asarray(states.champion),
    np.asarray(states.champion_fitness),
    int(states.generation[0]),
    np.asarray(states.champion_lane),
  )
  return rows


def main(argv: list[str]):
  ap = argparse.ArgumentParser(
    prog='python -m benchmarks.pilot_noisy', description=__doc__.split('\n\n')[0]
  )
  ap.add_argument('out', type=Path)
  ap.add_argument('experiment')
  ap.add_argument('--eps', type=float, default=1e-6)
  ap.add_argument('--generations', type=int, default=30)
  ap.add_argument('--controllers', default=','.join(CONTROLLERS))
  ap.add_argument('overrides', nargs='*')
  a = ap.parse_intermixed_args(argv)
  for c in a.controllers.split(','):
    cfg = compose(a.experiment, c, [*a.overrides, f'generations={a.generations}'])
    evolve(a.out / a.experiment / c, cfg, a.eps, a.generations)


if __name__ == '__main__':
  main(sys.argv[1:])
