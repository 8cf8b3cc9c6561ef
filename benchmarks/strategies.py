"""Strategy comparison (issue 19): the paper's GA against evosax's OpenES, SNES and CMA-ES.

    python -m benchmarks.strategies --out DIR [--strategies paper,openes,snes,cma_es]
        [--experiments flat,universal] [--controllers modular,nonmodular] [--seeds 10]
        [--budget-s S] [--robust-starts 32] [--table-only] [OVERRIDES...]

Each (experiment, controller, strategy) is one ordinary run folder,
``DIR/runs/<experiment>-<controller>-<strategy>/``, of ``mjxevo train experiment=E
controller=C evolution=S seeds=[0..N-1] OVERRIDES`` (the seeds vmapped into one call):
without OVERRIDES the paper's budget, population 200 × 500 generations of 60 s episodes,
for every strategy alike. The runs advance breadth first over the milestones 25, 50, 100,
250 and the last generation, each resumed where the previous piece left it
(``loop.run``'s resume: the same numbers as a run never stopped); with ``--budget-s`` a
piece stops at a checkpoint when its time is spent (after at least one generation, so that
every piece makes progress), and a series of 10-minute GPU jobs
(benchmarks/device_strategies.sh) completes the comparison.

Written to DIR after every piece (``--table-only``: only that, from the folders as they are):
- ``strategies.json``: per run, the generation reached, each seed's champion fitness as
  saved (the lane it scored at) and, once the run is finished, on MJX with
  ``--robust-starts`` K > 0, its median over K starts whose joint velocities differ by
  1e-6·N(0, 1) (study_robust.py's robust fitness: a float32 episode is chaotic, one lane's score is
  one draw; computed once, kept in DIR/robust/), seconds per generation, the device and
  versions;
- ``strategies.md``: the table (median over seeds, [min, max]);
- ``strategies.png``: champion fitness against generation, median over seeds with the
  interquartile band, one panel per (experiment, controller), one line per strategy.
A benchmark, not a test: nothing here asserts a number.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

STRATEGIES = ('paper', 'openes', 'snes', 'cma_es')
EXPERIMENTS = ('flat', 'universal')
CONTROLLERS = ('modular', 'nonmodular')
MILESTONES = (25, 50, 100, 250)
COLORS = {
  'paper': '#1f77b4',
  'openes': '#ff7f0e',
  'snes': '#2ca02c',
  'cma_es': '#d62728',
  'pgpe': '#9467bd',
}
LABELS = {
  'paper': 'GA (§4.1)',
  'openes': 'OpenES',
  'snes': 'SNES',
  'cma_es': 'CMA-ES',
  'pgpe': 'PGPE',
}


@dataclasses.dataclass(frozen=True)
class Job:
  experiment: str
  controller: str
  strategy: str

  @property
  def name(self) -> str:
    return f'{self.experiment}-{self.controller}-{self.strategy}'


def jobs_of(args) -> list[Job]:
  return [Job(e, c, s) for e in args.experiments for c in args.controllers for s in args.strategies]


def job_config(job: Job, seeds: int, overrides: list[str]):
  """The Config of ``mjxevo train`` for ``job``; a bad override raises ConfigError."""
  from mjxevo import cli

  seed_list = ','.join(map(str, range(seeds)))
  return cli.compose_config(
    [
      f'experiment={job.experiment}',
      f'controller={job.controller}',
      f'evolution={job.strategy}',
      f'seeds=[{seed_list}]',
      'run.progress=false',
      *overrides,
    ]
  )


def reached(run_dir: Path) -> int:
  from mjxevo import checkpoint

  return checkpoint.generations(run_dir)[-1] if checkpoint.generations(run_dir) else 0


def targets(total: int) -> list[int]:
  return [m for m in MILESTONES if m < total] + [total]


def advance(jobs: list[Job], cfgs: dict, out: Path, budget_s: float | None, log=print) -> bool:
  """Runs every job to each milestone in turn, within ``budget_s`` (None: no limit);
  returns whether every job reached its last generation. The first call of a piece always
  runs (at least one generation, however small the budget): the budget is checked after
  it, never before, so a piece's progress does not depend on the machine's speed."""
  from mjxevo import loop

  t0 = time.monotonic()
  started = False

  def left() -> float:
    return float('inf') if budget_s is None else budget_s - (time.monotonic() - t0)

  for target_of in range(max(len(targets(c.evolution.generations)) for c in cfgs.values())):
    for job in jobs:
      cfg = cfgs[job]
      ts = targets(cfg.evolution.generations)
      run_dir = out / 'runs' / job.name
      if target_of >= len(ts) or reached(run_dir) >= ts[target_of]:
        continue
      if started and left() <= 0:
        log(f'strategies: budget spent before {job.name} reached {ts[target_of]}')
        return False
      goal = cfg.replace(
        evolution=dataclasses.replace(cfg.evolution, generations=ts[target_of]),
        run=dataclasses.replace(cfg.run, resume=True),
      )
      log(f'strategies: {job.name} → generation {ts[target_of]} ({left():.0f} s left)')
      started = True
      summary = loop.run(goal, run_dir, log=log, stop=lambda done, call_s: left() < call_s)
      if summary['reached'] < ts[target_of]:
        return False
  return True


# ---------------------------------------------------------------------------- the table


def robust_fitness(cfg, genomes: np.ndarray, starts: int, eps: float = 1e-6) -> np.ndarray:
  """(seeds,) median fitness of each genome over ``starts`` starts 1e-6·N(0, 1) apart in
  joint velocity (start 0 unperturbed), as study_robust.py judges champions; one MJX batch."""
  import jax
  import jax.numpy as jnp

  from mjxevo import train
  from mjxevo.sim import mjx_rollout

  exp = train.make_experiment(cfg)
  nv = int(exp.sim.data0.qvel.shape[0])
  noise = np.random.default_rng(20081).standard_normal((starts, nv)).astype(np.float32) * eps
  noise[0] = 0.0
  n = len(genomes)
  batch = jnp.asarray(np.repeat(genomes.astype(np.float32), starts, axis=0))
  run = jax.jit(
    lambda g, dq: (
      mjx_rollout.from_starts(
        exp.sim, g, dq, jnp.zeros(1, jnp.int32), cfg.sim.steps
      ).outcome.fitness
    )
  )
  fit = np.asarray(run(batch, jnp.asarray(np.tile(noise, (n, 1)))))
  return np.median(fit.reshape(n, starts), axis=1)


def summarise(jobs: list[Job], cfgs: dict, out: Path, robust_starts: int) -> list[dict]:
  """A row per run folder that holds champions; ``cfgs``: each job's planned Config."""
  from mjxevo import runio

  rows = []
  for job in jobs:
    run_dir = out / 'runs' / job.name
    if not (run_dir / 'champions.npz').exists():
      continue
    cfg = runio.read_config(run_dir)
    champs = runio.load_champions(run_dir)
    metrics = runio.read_metrics(run_dir)
    row = {
      'experiment': job.experiment,
      'controller': job.controller,
      'strategy': job.strategy,
      'run_dir': str(run_dir),
      'generation': int(champs['generation']),
      'generations': cfgs[job].evolution.generations,
      'population': cfg.evolution.population,
      'episode_s': cfg.sim.episode_s,
      'backend': cfg.sim.backend,
      'seeds': champs['seeds'].tolist(),
      'saved': champs['fitness'].tolist(),
      's_per_generation': (float(np.mean([r['seconds'] for r in metrics])) if metrics else None),
    }
    if robust_starts > 0 and cfg.sim.backend == 'mjx' and row['generation'] == row['generations']:
      row['robust'] = _robust_once(out / 'robust' / f'{job.name}.json', cfg, champs, robust_starts)
      row['robust_starts'] = robust_starts
    rows.append(row)
  return rows


def _robust_once(path: Path, cfg, champs: dict, starts: int) -> list[float]:
  """robust_fitness of a finished run's champions, computed once and kept at ``path``."""
  from mjxevo import runio

  key = {
    'generation': int(champs['generation']),
    'starts': starts,
    'results_hash': cfg.results_hash(),
  }
  if path.exists():
    doc = runio.read_json(path)
    if {k: doc.get(k) for k in key} == key:
      return doc['robust']
  robust = robust_fitness(cfg, champs['genomes'], starts).tolist()
  runio.ensure_dir(path.parent)
  runio.atomic_write_bytes(path, json.dumps({**key, 'robust': robust}).encode())
  return robust


def _cell(values) -> str:
  v = np.asarray(values, float)
  if not v.size:
    return '–'
  return f'{np.median(v):.2f} [{v.min():.2f}, {v.max():.2f}]'


def markdown(rows: list[dict], env: dict) -> str:
  lines = [
    '# Strategy comparison (benchmarks/strategies.py)',
    '',
    f'Device {env["device"]} ({env["backend"]}), jax {env["jax"]}, mujoco '
    f'{env["mujoco"]}, revision {env["revision"]}, written {env["written"]}.',
    '',
    'Champion fitness (m) at the generation reached: median over seeds [min, max]; '
    '"robust": each champion\'s median over perturbed starts (study_robust.py).',
    '',
    '| experiment | controller | strategy | generation | population × episode | seeds '
    '| saved champion | robust champion | s / generation |',
    '| --- | --- | --- | --- | --- | --- | --- | --- | --- |',
  ]
  for r in rows:
    spg = '–' if r['s_per_generation'] is None else f'{r["s_per_generation"]:.3g}'
    label = LABELS.get(r['strategy'], r['strategy'])
    lines.append(
      f'| {r["experiment"]} | {r["controller"]} | {label} '
      f'| {r["generation"]}/{r["generations"]} '
      f'| {r["population"]} × {r["episode_s"]:g} s | {len(r["seeds"])} '
      f'| {_cell(r["saved"])} | {_cell(r.get("robust", []))} | {spg} |'
    )
  return '\n'.join(lines) + '\n'


def figure(jobs: list[Job], out: Path, title: str) -> Path | None:
  """Median champion fitness over seeds per generation (IQR band), a panel per experiment
  and controller, a line per strategy."""
  from matplotlib.backends.backend_agg import FigureCanvasAgg
  from matplotlib.figure import Figure

  from mjxevo.analysis import plots

  panels = list(dict.fromkeys((j.experiment, j.controller) for j in jobs))
  cols = min(2, len(panels))
  rows_n = -(-len(panels) // cols)
  fig = Figure(figsize=(5.2 * cols, 3.6 * rows_n), dpi=plots.DPI)
  FigureCanvasAgg(fig)
  axes = [fig.add_subplot(rows_n, cols, i + 1) for i in range(rows_n * cols)]
  drawn = 0
  for ax, (experiment, controller) in zip(axes, panels):
    for job in jobs:
      run_dir = out / 'runs' / job.name
      if (job.experiment, job.controller) != (experiment, controller) or not (
        run_dir / 'metrics.jsonl'
      ).exists():
        continue
      table = plots.champion_table(run_dir)  # (seeds, generations)
      g = np.arange(table.shape[1])
      q1, med, q3 = np.nanpercentile(table, [25, 50, 75], axis=0)
      color = COLORS.get(job.strategy)
      ax.plot(g, med, color=color, label=LABELS.get(job.strategy, job.strategy))
      ax.fill_between(g, q1, q3, color=color, alpha=0.2, linewidth=0)
      drawn += 1
    plots.fitness_axes(ax, f'{experiment}, {plots.CONTROLLER_NAMES.get(controller, controller)}')
  if not drawn:
    return None
  plots.finish_panels(fig, axes, len(panels), title)
  return plots.save(fig, out / 'strategies.png')


def write_outputs(jobs: list[Job], cfgs: dict, out: Path, robust_starts: int) -> dict:
  import datetime

  from mjxevo import runio, study_pieces

  now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
  env = {**study_pieces.environment(), 'written': now}
  rows = summarise(jobs, cfgs, out, robust_starts)
  doc = {'environment': env, 'runs': rows}
  runio.atomic_write_bytes(out / 'strategies.json', json.dumps(doc, indent=1).encode())
  runio.atomic_write_bytes(out / 'strategies.md', markdown(rows, env).encode())
  head = (
    f'Champion fitness, median over seeds (IQR band): GA against evosax strategies '
    f'({env["device"]})'
  )
  png = figure(jobs, out, head)
  return {'rows': rows, 'figure': None if png is None else str(png)}


def parse(argv: list[str]):
  p = argparse.ArgumentParser(
    prog='python -m benchmarks.strategies', description=__doc__.split('\n\n')[0]
  )
  names = lambda s: [x for x in s.split(',') if x]  # noqa: E731
  p.add_argument('--out', type=Path, required=True)
  p.add_argument('--strategies', type=names, default=list(STRATEGIES))
  p.add_argument('--experiments', type=names, default=list(EXPERIMENTS))
  p.add_argument('--controllers', type=names, default=list(CONTROLLERS))
  p.add_argument('--seeds', type=int, default=10)
  p.add_argument('--budget-s', type=float, default=None)
  p.add_argument('--robust-starts', type=int, default=32)
  p.add_argument('--table-only', action='store_true')
  p.add_argument('overrides', nargs='*', help='mjxevo train overrides for every run')
  return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
  from mjxevo.config import ConfigError
  from mjxevo.runio import RunError

  args = parse(sys.argv[1:] if argv is None else argv)
  jobs = jobs_of(args)
  try:
    cfgs = {j: job_config(j, args.seeds, args.overrides) for j in jobs}  # all checked first
    done = True if args.table_only else advance(jobs, cfgs, args.out, args.budget_s)
    res = write_outputs(jobs, cfgs, args.out, args.robust_starts)
  except (ConfigError, RunError) as e:
    print(f'strategies: error: {e}', file=sys.stderr)
    return 2
  state = (
    'table only'
    if args.table_only
    else 'all runs complete'
    if done
    else 'stopped (the same command continues)'
  )
  print(
    f'strategies: {state}; {len(res["rows"])} runs tabled in {args.out}/strategies.md, '
    f'figure {res["figure"]}'
  )
  return 0


if __name__ == '__main__':
  sys.exit(main())
