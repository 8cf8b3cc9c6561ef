"""The study report's figures, drawn from a study (study_data.load_study) without simulating
anything, each saved as PNG: Figure 6 (a)-(d) in the paper's layout, the modular lead at every
robust generation (study_tables.gap_table's rows), the gait census as bars
(study_tables.census_table's rows), and the leg angles of the clearest gait switch at the
first wall (§4.3, Figure 8).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from mjxevo.analysis import plots
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_stats as ss
from mjxevo.analysis.study_claims import NAME

COLORS = plots.CONTROLLER_COLORS
MARKERS = {'modular': 'o', 'nonmodular': 's'}


def _letter(i: int, experiment: str) -> str:
  return sd.PAPER_LETTERS.get(experiment, 'abcdefghijklmnop'[i])


def figure6(study: sd.Study, out: Path) -> Path:
  """Fig. 6: champion fitness (saved, metrics.jsonl) mean ± std over seeds, against
  generations completed; robust means of the per-seed medians (± std) as markers; the
  hand-designed median over its starts with its interquartile range."""
  from matplotlib.figure import Figure

  exps = sd.paper_order(study.spec['experiments'])
  cols = 2 if len(exps) > 1 else 1
  rows = math.ceil(len(exps) / cols)
  fig = Figure(figsize=(6.4 * cols, 4.3 * rows + 0.5), dpi=plots.DPI)
  axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
  n_gen = int(study.spec['generations'])
  for i, (ax, e) in enumerate(zip(axes, exps)):
    for c in study.spec['controllers']:
      table = study.champion[e, c]
      color, name = COLORS.get(c), NAME.get(c, c)
      if table.size:
        with warnings.catch_warnings():
          warnings.simplefilter('ignore', RuntimeWarning)  # generations no seed reached
          m, s = np.nanmean(table, axis=0), np.nanstd(table, axis=0)
        g = np.arange(1, table.shape[1] + 1)
        ax.plot(g, m, color=color, lw=2, label=f'{name} (saved, {table.shape[0]} seeds)')
        ax.fill_between(g, m - s, m + s, color=color, alpha=0.22, lw=0)
      gs = sorted(study.robust.get(e, {}))
      meds = [ss.champions(study.robust[e][g], c).median for g in gs]
      keep = [k for k, x in enumerate(meds) if x.size]
      if keep:
        ax.errorbar(
          [gs[k] for k in keep],
          [np.mean(meds[k]) for k in keep],
          [np.std(meds[k]) for k in keep],
          fmt=MARKERS.get(c, 'D'),
          color=color,
          mec='black',
          ms=7,
          capsize=3,
          zorder=5,
          label=f'{name} robust',
        )
    h = study.hand.get(e)
    if h is not None:
      q25, med, q75 = np.percentile(np.asarray(h['fitness'], float), [25, 50, 75])
      ax.axhline(med, color='black', lw=1.5, label=f'hand-designed (median {med:.2f})')
      ax.axhspan(q25, q75, color='black', alpha=0.1, lw=0)
    ax.set_xlim(0, n_gen)
    plots.fitness_axes(ax, f'({_letter(i, e)}) {e}')
  head = f'Figure 6 — study {study.spec.get("name", "")}: mean ± std over seeds'
  plots.finish_panels(fig, axes, len(exps), head, fontsize=11)
  return plots.save(fig, out)


EXPERIMENT_COLORS = {
  'flat': 'tab:gray',
  'bumps': 'tab:brown',
  'hexapod': 'tab:green',
  'universal': 'tab:purple',
}


def gaps_figure(gt: list[dict], out: Path, alpha: float = 0.05) -> Path:
  """Section 2's gap table drawn: per experiment, the ratio of the modular median to the
  non-modular one (left) and the two-sided MWU p between their seeds (right, log scale, the
  rules' `alpha` dashed) at every robust generation; filled markers at the milestones, where
  the claims are judged, hollow ones between them."""
  from matplotlib.figure import Figure

  fig = Figure(figsize=(12.8, 4.6), dpi=plots.DPI)
  left, right = fig.subplots(1, 2)
  exps = list(dict.fromkeys(r['experiment'] for r in gt))
  for i, e in enumerate(exps):
    rows = [r for r in gt if r['experiment'] == e]
    color = EXPERIMENT_COLORS.get(e, f'C{i}')
    g = [r['generation'] for r in rows]
    for ax, key in ((left, 'ratio'), (right, 'p')):
      y = [np.nan if r[key] is None else r[key] for r in rows]
      ax.plot(g, y, color=color, lw=1.5, label=e)
      for milestone in (True, False):
        sel = [k for k, r in enumerate(rows) if r['milestone'] == milestone]
        ax.plot(
          [g[k] for k in sel],
          [y[k] for k in sel],
          'o',
          color=color,
          mfc=color if milestone else 'white',
          ms=6 if milestone else 4,
          zorder=5,
        )
  left.axhline(1.0, color='black', lw=1)
  left.set_ylabel('modular / non-modular (robust medians)')
  left.set_title('The modular lead')
  right.set_yscale('log')
  right.axhline(alpha, color='black', lw=1, ls='--', label=f'p = {alpha:g}')
  right.set_ylabel('p, two-sided Mann–Whitney U over the seeds')
  right.set_title(f'Its significance (below the dashed line: p < {alpha:g})')
  for ax in (left, right):
    ax.set_xlabel('generation')
    ax.grid(alpha=0.3)
    ax.set_xlim(left=0)
  right.legend(fontsize=8, loc='upper right', ncol=5)
  head = 'Modular against non-modular at every robust generation (filled: the milestones)'
  fig.suptitle(head, fontsize=11)
  fig.tight_layout()
  fig.mjxevo_title = head
  return plots.save(fig, out)


CENSUS_COLORS = {  # sg.CENSUS_ORDER's categories; the named gaits as plots.GAIT_COLORS
  **plots.GAIT_COLORS,
  'walk-reverse': '#d9c83a',
  'wave-antiphase': '#f4a6d0',
  'wave-reverse': '#e78ac3',
  'wave-antiphase-reverse': '#c76ba6',
  'switch': '#fb8072',
}


def census_figure(ct: list[dict], out: Path) -> Path:
  """`census_bars(ct)` saved as PNG at `out`."""
  return plots.save(census_bars(ct), out)


def census_bars(ct: list[dict]):
  """Section 4 as bars: per (experiment, controller) row of census_table, the share of
  its analysed champions in each gait of sg.CENSUS_ORDER, locked legs written beside."""
  from matplotlib.figure import Figure

  rows = [r for r in ct if r['n']]
  present = [k for k in sg.CENSUS_ORDER if any(r['gaits'].get(k) for r in rows)]
  fig = Figure(figsize=(9.5, 0.42 * len(rows) + 2.0), dpi=plots.DPI)
  ax = fig.subplots()
  y = np.arange(len(rows))[::-1]
  left = np.zeros(len(rows))
  for k in present:
    width = np.array([r['gaits'].get(k, 0) / r['n'] for r in rows])
    ax.barh(y, width, left=left, color=CENSUS_COLORS.get(k, '#cccccc'), ec='white', label=k)
    left = left + width
  for yi, r in zip(y, rows):
    if r['locked_leg']:
      ax.text(1.01, yi, f'locked leg {r["locked_leg"]}/{r["n"]}', va='center', fontsize=8)
  ax.set_yticks(
    y, [f'{r["experiment"]} · {NAME.get(r["controller"], r["controller"])}' for r in rows]
  )
  ax.set_xlim(0, 1.22)
  ax.set_xticks(np.linspace(0, 1, 6), [f'{x:.0%}' for x in np.linspace(0, 1, 6)])
  ax.set_xlabel('share of the champions (hand-designed: its one controller)')
  fig.legend(loc='lower center', ncol=6, fontsize=8, frameon=False)
  gens = sorted({r['generation'] for r in rows if r['generation'] is not None})
  head = f'Gait census: the steady state (start 0 from {sg.CENSUS_FROM:.0%} of its episode on)'
  head += f', generation {", ".join(map(str, gens))}' if gens else ''
  fig.suptitle(head, fontsize=10)
  legend_rows = math.ceil(len(present) / 6)
  fig.tight_layout(rect=(0, (0.12 + 0.18 * legend_rows) / fig.get_figheight(), 1, 1))
  fig.mjxevo_title = head
  return fig


def switch_figure(study: sd.Study, sw: dict, out: Path) -> tuple[Path, str]:
  """Leg angles (Fig. 8) of the clearest switch at the first wall, the wall time marked;
  without a switch, the best modular champion that reaches the wall. (path, caption)."""
  e = sw['experiment']
  rob = study.robust[e][sw['generation']]
  rows = [r for r in sw['rows'] if r['controller'] == 'modular']
  switched = [r for r in rows if r['status'] == 'switch']
  if switched:
    pick = max(switched, key=lambda r: r['clarity'])
    what = f'clearest switch: {pick["before"]}→{pick["after"]}'
  else:
    reach = [r for r in rows if r['t_wall'] is not None] or rows or sw['rows']
    pick = max(reach, key=lambda r: float(np.median(rob['fitness'][r['index']])))
    what = f'no modular champion switches; {NAME[pick["controller"]]} seed {pick["seed"]} shown'
  i = pick['index']
  names = [str(n) for n in rob['leg_names']]
  g = sg.gait_of(rob['angles'][i], float(rob['dt_record']), names, window_s=sg.SWITCH_WINDOW_S)
  title = f'{e}, generation {sw["generation"]}, {NAME[pick["controller"]]} seed {pick["seed"]}'
  fig = plots.leg_angles_figure(
    np.asarray(rob['time'], float),
    rob['angles'][i],
    names,
    [str(n) for n in rob['joint_names']],
    report=g.rep,
    title=title,
    note=g.note,
  )
  if pick['t_wall'] is not None:
    for ax in fig.axes:
      ax.axvline(pick['t_wall'], color='tab:green', lw=2)
    _mark(fig.axes[-1], pick['t_wall'], 0.03, 'first wall ', 'tab:green', ha='right', va='bottom')
  for side in ('before', 'after'):  # the windows the rule reads, above the bands
    if pick[f'{side}_window'] is not None:
      a, b = pick[f'{side}_window']
      strip = fig.axes[0]
      strip.plot(
        [a, b],
        [1.12, 1.12],
        '|-',
        color='k',
        lw=1.5,
        clip_on=False,
        transform=strip.get_xaxis_transform(),
      )
      # each label outside its bracket, so that two windows side by side keep both legible
      x, ha = (a, 'right') if side == 'before' else (b, 'left')
      _mark(strip, x, 1.12, f' {side}: {pick[side]} ', 'k', ha=ha, va='center')
  plots.save(fig, out)
  wall = '' if pick['t_wall'] is None else f'; green line: first wall at {pick["t_wall"]:.1f} s'
  return out, (
    f'{what} ({title}{wall}; bands and dashed lines: the gaits and changes gait.analyze finds '
    'over the episode, short irregular runs merged into the gait around them; brackets: the '
    'two windows the wall rule reads, as the table gives them)'
  )


def _mark(ax, x: float, y: float, text: str, color: str, ha: str, va: str):
  """`text` at data x, axes-fraction y of `ax`, on a white ground."""
  ax.text(
    x,
    y,
    text,
    color=color,
    fontsize=9,
    ha=ha,
    va=va,
    transform=ax.get_xaxis_transform(),
    clip_on=False,
    bbox=dict(facecolor='white', edgecolor='none', pad=1, alpha=0.8),
  )
