"""The pilot's champions on the study's robust figure (issue 18, item 2), on CPU MuJoCo.

A CPU MuJoCo episode has no float32 lane to be lucky in, but it is chaotic all the same: a
champion's saved score is the episode of one start. Here each pilot champion (the last
generation of ``ROOT/EXPERIMENT/CONTROLLER``, benchmarks/pilot_cpu.py's folders) and the
experiment's hand-designed controller run from the study's starts
(``study_robust.starts_noise``: start 0 the model's own, the others with joint velocities
perturbed by 1e-6 rad/s, the same starts as the study's), in float64 on the run's own
backend and episode, and the table gives each seed's median and interquartile range over
the starts, the controllers' medians of those medians, and a two-sided Mann–Whitney U
test of the two controllers' per-seed medians. It counts, too, the champions whose start-0
episode ends on the robot's mirror plane (y = 0): an equivariant (modular) network can keep
a mirror-symmetric robot exactly symmetric in float64, walking a perfectly straight line
that a 1e-6 perturbation may leave (benchmarks/NOTES.md §12f).

  python -m benchmarks.pilot_robust ROOT [EXPERIMENT ...] [--more ROOT2 ...]
                                   [--json OUT.json] [--plot OUT.png] [--curves OUT.png]

``--more`` adds the seeds of other pilot roots (``pilot_cpu ... seeds=[6,7,8,9]``) to an
experiment they hold; their runs must match ROOT's in everything but the seeds. Writes
nothing into the roots; ``--json`` keeps every score, ``--plot`` draws each champion's
saved score against its scores over the starts (median and IQR), one panel per experiment,
``--curves`` the saved champion scores per generation, mean ± std over the pooled seeds
(the pilot's Figure 6), with the hand-designed controller's start 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from benchmarks.pilot_cpu import COMMON, CONTROLLERS

EXPERIMENTS = ('flat', 'bumps', 'hexapod', 'universal')


def champions(folder: Path) -> dict:
  """A pilot_cpu run folder's champions.npz as arrays; one line if it has none."""
  if not (folder / 'champions.npz').is_file():
    raise SystemExit(f'{folder}: no champions.npz (a pilot_cpu run folder?)')
  with np.load(folder / 'champions.npz') as z:
    return {k: z[k] for k in z.files}


def robust_scores(cfg, genomes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Fitness (n, S) and final (x, y) (n, S, 2) of each genome (n, G) from each of the
  study's S starts under ``cfg`` (its backend must be CPU MuJoCo), in one batch of n·S
  robots; a diverged episode scores 0 (as mujoco_cpu.evaluate scores it)."""
  from mjxevo import study, study_robust, train
  from mjxevo.sim import mujoco_cpu

  exp = train.make_experiment(cfg)
  if not exp.on_host:
    raise SystemExit(f'pilot_robust: sim.backend={cfg.sim.backend}, not CPU MuJoCo')
  noise = study_robust.starts_noise(study.from_dict({}), exp.sim.model.nv)
  n, S = len(genomes), len(noise)
  batch = np.repeat(np.asarray(genomes, np.float32), S, axis=0)
  out = mujoco_cpu.evaluate(exp.sim, batch, dqvel=np.tile(noise, (n, 1)))
  return out.fitness.reshape(n, S), out.final_xy.reshape(n, S, 2)


def _results_but_seeds(cfg) -> str:
  """The results hash of ``cfg`` with its seeds left out."""
  return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seeds=())).results_hash()


def pooled(folders: list[Path]) -> tuple[object, dict]:
  """One controller's runs of one experiment over several roots, as one: the first run's
  config and the champions of all, seeds concatenated; one line if the runs differ in
  anything but their seeds or stopped at other generations."""
  from mjxevo import runio

  cfgs = [runio.read_config(f) for f in folders]
  champs = [champions(f) for f in folders]
  for f, cfg, z in zip(folders[1:], cfgs[1:], champs[1:]):
    if _results_but_seeds(cfg) != _results_but_seeds(cfgs[0]):
      raise SystemExit(f'{f}: not the run of {folders[0]} with other seeds')
    if int(z['generation']) != int(champs[0]['generation']):
      raise SystemExit(
        f'{f}: generation {int(z["generation"])}, {folders[0]}: {int(champs[0]["generation"])}'
      )
  keys = ('genomes', 'seeds', 'fitness')
  out = {k: np.concatenate([z[k] for z in champs]) for k in keys}
  return cfgs[0], {**out, 'generation': champs[0]['generation']}


def experiment(roots: list[Path], name: str) -> dict:
  """Both controllers' champions and the hand-designed controller of ``root/name`` on the
  study's starts, the champions pooled over the roots that hold ``name``."""
  import mjxevo
  from mjxevo import study

  roots = [r for i, r in enumerate(roots) if i == 0 or (r / name).is_dir()]
  cfgs, champs = {}, {}
  for c in CONTROLLERS:
    cfgs[c], champs[c] = pooled([r / name / c for r in roots])
  s = study.from_dict({})
  doc = {'experiment': name, 'starts': s.robust_starts, 'eps': s.robust_eps}
  for c, z in champs.items():
    scores, xy = robust_scores(cfgs[c], z['genomes'])
    doc[c] = {
      'generation': int(z['generation']),  # generations completed
      'seeds': z['seeds'].tolist(),
      'saved': z['fitness'].tolist(),
      'scores': scores.tolist(),
      'final_xy': xy.tolist(),
    }
  m = cfgs['modular']
  # as pilot_cpu evaluates it
  hand = [f'experiment={name}', 'controller=hand', *COMMON[:-1]]
  hand = mjxevo.compose([*hand, f'sim.episode_s={m.sim.episode_s:g}'])
  scores, xy = robust_scores(hand, np.zeros((1, 0), np.float32))
  doc['hand'] = {'scores': scores.tolist(), 'final_xy': xy.tolist()}
  doc['episode_s'] = m.sim.episode_s
  doc['population'] = m.evolution.population
  return doc


MIRROR_M = 0.01  # m: |y| at the end below which an episode stayed on the mirror plane y = 0


def table(docs: list[dict]) -> str:
  """Markdown: per experiment, each controller's median [min, max] over seeds of the saved
  score and of the seed's median over the starts, the two-sided MWU p of both, the hand's
  median [IQR] over the starts, each controller's median IQR over a champion's starts, and
  how many champions' start-0 episodes end on the mirror plane (|y| < MIRROR_M)."""
  from mjxevo.analysis.study_stats import mwu

  def span(x):
    return f'{np.median(x):.2f} [{x.min():.2f}, {x.max():.2f}]'

  rows = [
    '| experiment | generation | modular: saved → robust (m) | non-modular: saved → robust (m) '
    '| p saved → robust | hand-designed: median [IQR] (m) '
    "| a champion's IQR, median: modular / non-modular (m) "
    '| start 0 on the mirror plane: modular / non-modular |',
    '| --- | --- | --- | --- | --- | --- | --- | --- |',
  ]
  for d in docs:
    saved = [np.asarray(d[c]['saved']) for c in CONTROLLERS]
    robust = [np.median(d[c]['scores'], axis=1) for c in CONTROLLERS]
    ps = []
    for m, n in (saved, robust):
      p, sign = mwu(m, n)
      ps.append(f'{p:.3f}' + {1: '+', -1: '−', 0: ''}[sign])
    h = np.asarray(d['hand']['scores'])[0]
    q = np.percentile(h, [25, 75])
    iqr = [
      np.median(np.subtract(*np.percentile(d[c]['scores'], [75, 25], axis=1))) for c in CONTROLLERS
    ]
    plane = [
      int((np.abs(np.asarray(d[c]['final_xy'])[:, 0, 1]) < MIRROR_M).sum()) for c in CONTROLLERS
    ]
    k = len(saved[0])
    rows.append(
      f'| {d["experiment"]} | {d["modular"]["generation"]} '
      f'| {span(saved[0])} → {span(robust[0])} | {span(saved[1])} → {span(robust[1])} '
      f'| {ps[0]} → {ps[1]} | {np.median(h):.2f} [{q[0]:.2f}, {q[1]:.2f}] '
      f'| {iqr[0]:.2f} / {iqr[1]:.2f} | {plane[0]}/{k} / {plane[1]}/{k} |'
    )
  rows.append(
    '\np: two-sided Mann–Whitney U, seeds against seeds; + modular higher, − non-modular.'
  )
  return '\n'.join(rows)


def plot(docs: list[dict], out: Path) -> Path:
  """Saved score (x: the episode a champion was selected on, start 0 for pilot_cpu's runs,
  a perturbed one for pilot_noisy's) against the starts' median with its IQR (y) of every
  champion, one panel per experiment, the hand-designed controller's median as a line; a
  point under the diagonal lost on the robust figure."""
  from matplotlib.backends.backend_agg import FigureCanvasAgg
  from matplotlib.figure import Figure

  from mjxevo.analysis import plots

  fig = Figure(figsize=(3.2 * len(docs), 3.4), dpi=plots.DPI)
  FigureCanvasAgg(fig)
  for i, d in enumerate(docs):
    ax = fig.add_subplot(1, len(docs), i + 1)
    top = 0.0
    for c in CONTROLLERS:
      saved = np.asarray(d[c]['saved'])
      q = np.percentile(d[c]['scores'], [25, 50, 75], axis=1)
      ax.errorbar(
        saved, q[1], yerr=[q[1] - q[0], q[2] - q[1]], fmt='o', ms=4, capsize=2,
        color=plots.CONTROLLER_COLORS[c], label=c,
      )  # fmt: skip
      top = max(top, saved.max(), q[2].max())
    hand = float(np.median(d['hand']['scores']))
    ax.axhline(hand, color=plots.CONTROLLER_COLORS['hand'], ls=':', lw=1, label='hand-designed')
    ax.plot([0, top * 1.05], [0, top * 1.05], color='0.6', lw=0.8)
    ax.set(
      title=f'{d["experiment"]} (generation {d["modular"]["generation"]})',
      xlabel='saved score (m)', xlim=(0, top * 1.05), ylim=(0, top * 1.05),
    )  # fmt: skip
    if i == 0:
      ax.set_ylabel(f'over {d["starts"]} starts: median, IQR (m)')
      ax.legend(fontsize=7, loc='upper left')
  fig.tight_layout()
  fig.mjxevo_title = 'pilot champions: saved score against the robust figure'
  return plots.save(fig, out)


def curves(roots: list[Path], docs: list[dict], out: Path) -> Path:
  """The runs' saved champion fitness per generation, mean ± std over all the roots'
  seeds, one panel per experiment of ``docs`` (plots.learning_curves_figure pools runs of
  one experiment and controller), the hand-designed controller's start 0 as a line."""
  from mjxevo.analysis import plots

  runs = [r / d['experiment'] / c for d in docs for c in CONTROLLERS for r in roots]
  runs = [r for r in runs if (r / 'config.json').is_file()]
  hand = {d['experiment']: np.asarray(d['hand']['scores'])[0, 0] for d in docs}
  names = [r.parent.parent.name for r in runs]  # the roots: data, seeds6-9
  seeds = len(docs[0]['modular']['seeds'])
  title = f'pilot: saved champion fitness, mean ± std over {seeds} seeds (CPU MuJoCo)'
  return plots.learning_curves(runs, out, hand=hand, names=names, title=title)


def _rounded(doc):
  """``doc`` with its floats to 0.1 mm (metres) and 1e-9 (the perturbation's size)."""
  if isinstance(doc, dict):
    return {k: _rounded(v) for k, v in doc.items()}
  if isinstance(doc, list):
    return [_rounded(v) for v in doc]
  if isinstance(doc, float):
    return round(doc, 9 if abs(doc) < 1e-3 else 4)
  return doc


def main(argv: list[str]) -> int:
  ap = argparse.ArgumentParser(prog='python -m benchmarks.pilot_robust', description=__doc__)
  ap.add_argument('root', type=Path)
  ap.add_argument('experiments', nargs='*', default=list(EXPERIMENTS))
  ap.add_argument('--more', type=Path, nargs='+', default=[], metavar='ROOT')
  ap.add_argument('--json', type=Path)
  ap.add_argument('--plot', type=Path)
  ap.add_argument('--curves', type=Path)
  a = ap.parse_args(argv)
  docs = []
  for name in a.experiments:
    docs.append(experiment([a.root, *a.more], name))
    d = docs[-1]
    for c in CONTROLLERS:
      s = np.asarray(d[c]['scores'])
      print(
        f'{name} {c}: saved',
        np.round(d[c]['saved'], 2).tolist(),
        'robust median',
        np.round(np.median(s, axis=1), 2).tolist(),
        flush=True,
      )
    print(f'{name} hand: median {np.median(d["hand"]["scores"]):.2f}', flush=True)
  print(table(docs))
  if a.json:
    a.json.write_text(json.dumps(_rounded(docs)) + '\n')
  if a.plot:
    print('wrote', plot(docs, a.plot))
  if a.curves:
    print('wrote', curves([a.root, *a.more], docs, a.curves))
  return 0


if __name__ == '__main__':
  sys.exit(main(sys.argv[1:]))
