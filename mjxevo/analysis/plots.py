"""The paper's figures as PNG: leg angles over time (Fig. 4, 8) and learning curves (Fig. 6).

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no global backend), so
they work headless and never touch a caller's matplotlib state. Inputs are numpy arrays and
run folders (config.json, metrics.jsonl); nothing here simulates.
"""

from __future__ import annotations

import io
import math
import textwrap
from pathlib import Path
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from mjxevo import runio
from mjxevo.analysis import files

CONTROLLER_COLORS = {'modular': 'tab:blue', 'nonmodular': 'tab:red', 'hand': 'black'}
CONTROLLER_NAMES = {'modular': 'modular', 'nonmodular': 'non-modular', 'hand': 'hand-designed'}
FIGURE6_PANELS = ('flat', 'bumps', 'hexapod', 'universal')  # Fig. 6 (a)-(d), the paper's order
GAIT_COLORS = {
  'pronk': '#8dd3c7',
  'pace': '#fdb462',
  'bound': '#bebada',
  'trot': '#80b1d3',
  'walk': '#ffed6f',
  'tripod': '#b3de69',
  'wave': '#fccde5',
  'irregular': '#e0e0e0',
}
TWO_PI = 2 * math.pi
DPI = 110
TITLE_WIDTH = 120  # characters of a figure title line (11 pt on an 11-inch figure)


def _figure(width: float, height: float):
  from matplotlib.backends.backend_agg import FigureCanvasAgg
  from matplotlib.figure import Figure

  fig = Figure(figsize=(width, height), dpi=DPI)
  FigureCanvasAgg(fig)
  return fig


def save(fig, out: Path) -> Path:
  """PNG of `fig`, its title and run names also kept as PNG text (Title, Description)."""
  meta = {
    'Software': 'mjxevo',
    'Title': getattr(fig, 'mjxevo_title', ''),
    'Description': getattr(fig, 'mjxevo_description', ''),
  }
  buf = io.BytesIO()
  fig.savefig(buf, format='png', metadata=meta)
  return files.write_bytes(out, buf.getvalue())


def run_names(run_dirs: Sequence[Path]) -> list[str]:
  """Shortest path suffixes that tell the runs apart ('flat-modular/20261212-0528'); the
  runs of a controller=pair batch keep their batch's folder ('20261212-0528/modular')."""
  from mjxevo.config import PAIR

  parts = [Path(p).resolve().parts for p in run_dirs]
  half = any(p[-1] in PAIR and len(p) > 1 for p in parts)
  for k in range(2 if half else 1, max((len(p) for p in parts), default=1) + 1):
    names = ['/'.join(p[-k:]) for p in parts]
    if len(set(names)) == len(names):
      return names
  return [str(p) for p in run_dirs]


# ------------------------------------------------------------------------------ leg angles


def is_rotating(theta: np.ndarray) -> bool:
  """A leg that turns full circles (the 360° hinge, §3.1): at least half a turn net."""
  theta = np.unwrap(np.asarray(theta, float))
  return abs(theta[-1] - theta[0]) >= math.pi


def sawtooth(time: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """(time, angle mod 2π) with a NaN point inserted at each wrap, so the line breaks there
  instead of drawing the jump; the sawtooth of Fig. 4."""
  w = np.mod(np.unwrap(np.asarray(theta, float)), TWO_PI)
  at = np.flatnonzero(np.abs(np.diff(w)) > math.pi) + 1
  return np.insert(np.asarray(time, float), at, np.nan), np.insert(w, at, np.nan)


def gait_spans(report, t0: float, t1: float) -> list[tuple[float, float, str]]:
  """(start, end, label) of the gaits along [t0, t1], as `report` reads them (Fig. 8).

  The labels switch at the report's changes; windows that straddle a switch (labelled
  'irregular' because they mix two gaits) belong to the switch, not to a gait of their own.
  They start at the first window (a report read past the start-up: `report.analyze`).
  """
  if not report.windows:
    return [(t0, t1, report.label)]
  label = report.changes[0].from_label if report.changes else report.windows[0].label
  spans, start = [], max(t0, report.windows[0].start)  # a report read from a later time on
  for c in report.changes:
    spans.append((start, c.time, label))
    start, label = c.time, c.to_label
  spans.append((start, t1, label))
  clipped = [(max(a, t0), min(b, t1), lab) for a, b, lab in spans]
  return [s for s in clipped if s[1] > s[0]]


def leg_angles(time: np.ndarray, angles: np.ndarray, out: Path, *args, **kw) -> Path:
  """`leg_angles_figure(time, angles, ...)` saved as PNG at `out`."""
  return save(leg_angles_figure(time, angles, *args, **kw), out)


def leg_angles_figure(
  time: np.ndarray,
  angles: np.ndarray,
  leg_names: Sequence[str] | None = None,
  joint_names: Sequence[str] | None = None,
  report=None,
  title: str | None = None,
  t_range: tuple[float, float] | None = None,
  wrap: bool | Sequence[bool] | None = None,
  note: str = '',
):
  """Leg angles over time, one panel per leg, gait labels along the top (Fig. 4, 8).

  `angles` is (T, L) or (T, L, J) in rad. Joints that turn full circles (the 360° hinge,
  §3.1) are drawn mod 2π, as the sawtooth of Fig. 4; swinging ones (universal hips, §4.5)
  as their angle, one line style per joint. `wrap` says which joints (one flag, or one per
  joint) are drawn mod 2π; by default those on which some leg turns at least half a circle.
  `report` (a gait.GaitReport of the same series) adds the windows' labels as coloured
  bands above the panels and its gait changes as dashed lines (Fig. 8); without one,
  `note` is written there.
  """
  time = np.asarray(time, float)
  a = np.asarray(angles, float)
  a = a[:, :, None] if a.ndim == 2 else a
  n, n_legs, n_joints = a.shape
  if time.shape != (n,):
    raise ValueError(f'time has shape {time.shape}, angles {a.shape}: need one time per row')
  legs = list(leg_names or (report.leg_names if report else [f'leg{i}' for i in range(n_legs)]))
  joints = list(joint_names or [f'joint{j}' for j in range(n_joints)])
  keep = slice(None)
  if t_range is not None:
    keep = (time >= t_range[0]) & (time <= t_range[1])
  t, a = time[keep], a[keep]
  t0, t1 = (float(t[0]), float(t[-1])) if t.size else (0.0, 1.0)
  fig = _figure(11, 1.0 + 1.3 * n_legs)
  heights = [0.35] + [1.0] * n_legs
  axes = fig.subplots(n_legs + 1, 1, sharex=True, gridspec_kw={'height_ratios': heights})
  strip, panels = axes[0], axes[1:]
  if wrap is None:
    wrap = [any(is_rotating(a[:, i, j]) for i in range(n_legs)) for j in range(n_joints)]
  elif isinstance(wrap, (bool, np.bool_)):
    wrap = [bool(wrap)] * n_joints
  if len(wrap) != n_joints:
    raise ValueError(f'wrap has {len(wrap)} flags for {n_joints} joints per leg')
  styles = ['-', '--', ':', '-.']
  for i, ax in enumerate(panels):
    for j in range(n_joints):
      x, y = sawtooth(t, a[:, i, j]) if wrap[j] else (t, a[:, i, j])
      ax.plot(x, y, styles[j % 4], color=f'C{i}', lw=1.1, label=joints[j] if n_joints > 1 else None)
    if all(wrap):
      ax.set_ylim(0, TWO_PI)
      ax.set_yticks([0, math.pi, TWO_PI], ['0', 'π', '2π'])
    ax.set_ylabel(legs[i], rotation=0, ha='right', va='center', fontsize=11)
    ax.grid(True, axis='x', alpha=0.3)
    if n_joints > 1 and i == 0:
      ax.legend(loc='upper right', fontsize=8, ncol=n_joints)
  panels[-1].set_xlabel('time (s)')
  panels[-1].set_xlim(t0, t1)
  strip.set_yticks([])
  strip.set_ylim(0, 1)
  for side in ('left', 'right', 'top'):
    strip.spines[side].set_visible(False)
  if report is not None:
    for a0, b0, label in gait_spans(report, t0, t1):
      color = GAIT_COLORS.get(label.split('-')[0], '#cccccc')
      strip.axvspan(a0, b0, color=color, alpha=0.9, lw=0)
      strip.text((a0 + b0) / 2, 0.5, label, ha='center', va='center', fontsize=9, clip_on=True)
    for c in report.changes:
      if t0 <= c.time <= t1:
        for ax in axes:
          ax.axvline(c.time, color='k', ls='--', lw=0.9)
  elif note:
    strip.axvspan(t0, t1, color=GAIT_COLORS['irregular'], lw=0)
    strip.text((t0 + t1) / 2, 0.5, note, ha='center', va='center', fontsize=9)
  head = title or 'Leg angles'
  if report is not None:
    head += f' — {report.summary()}'
  fig.suptitle(textwrap.fill(head, TITLE_WIDTH), fontsize=11)  # a report's summary runs long
  fig.tight_layout()
  fig.mjxevo_title = head
  return fig


# --------------------------------------------------------------------------- learning curves


class Curve(NamedTuple):
  """Champion fitness of one (experiment, controller) group of runs, over generations."""

  experiment: str
  controller: str
  runs: tuple[str, ...]  # names of the runs pooled here
  champion: np.ndarray  # (trials, generations) NaN-padded: one row per seed of each run

  @property
  def generations(self) -> np.ndarray:
    return np.arange(1, self.champion.shape[1] + 1)

  @property
  def mean(self) -> np.ndarray:
    return np.nanmean(self.champion, axis=0)

  @property
  def std(self) -> np.ndarray:
    return np.nanstd(self.champion, axis=0)


def champion_table(run_dir: Path) -> np.ndarray:
  """(seeds, generations) champion fitness of a run from metrics.jsonl ('champion')."""
  rows = runio.read_metrics(run_dir)
  if not rows:
    raise runio.RunError(f'{run_dir}: no metrics.jsonl rows (has the run finished a generation?)')
  seeds = sorted({int(r['seed']) for r in rows})
  n_gen = max(int(r['generation']) for r in rows) + 1
  out = np.full((len(seeds), n_gen), np.nan)
  for r in rows:
    champion = r['champion']  # None while every robot of the seed has diverged
    out[seeds.index(int(r['seed'])), int(r['generation'])] = (
      np.nan if champion is None else float(champion)
    )
  return out


def curves(run_dirs: Sequence[Path], names: Sequence[str] | None = None) -> list[Curve]:
  """Runs grouped by (experiment, controller.kind) of their configs, seeds pooled (§4.1);
  experiments in Figure 6's order (flat, bumps, hexapod, universal; others after, in the
  runs' order), controllers modular, non-modular, hand."""
  names = list(names or run_names(run_dirs))
  groups: dict[tuple[str, str], tuple[list[str], list[np.ndarray]]] = {}
  for run_dir, name in zip(run_dirs, names):
    cfg = runio.read_config(run_dir)
    runs, tables = groups.setdefault((cfg.experiment, cfg.controller.kind), ([], []))
    runs.append(name)
    tables.append(champion_table(run_dir))
  out = []
  for (experiment, controller), (runs, tables) in groups.items():
    width = max(t.shape[1] for t in tables)
    padded = [np.pad(t, ((0, 0), (0, width - t.shape[1])), constant_values=np.nan) for t in tables]
    out.append(Curve(experiment, controller, tuple(runs), np.concatenate(padded)))
  return sorted(
    out,
    key=lambda c: (_rank(FIGURE6_PANELS, c.experiment), _rank(CONTROLLER_COLORS, c.controller)),
  )


def _rank(listed, name: str) -> int:
  """Sort key: the ``listed`` names first, in their order; then the others (a stable sort
  keeps them in the order given)."""
  listed = list(listed)
  return listed.index(name) if name in listed else len(listed)


def _hand_for(hand, experiment: str) -> float | None:
  if hand is None:
    return None
  if isinstance(hand, Mapping):
    value = hand.get(experiment)
    return None if value is None else float(value)
  return float(hand)


def learning_curves(run_dirs: Sequence[Path], out: Path, *args, **kw) -> Path:
  """`learning_curves_figure(run_dirs, ...)` saved as PNG at `out`."""
  return save(learning_curves_figure(run_dirs, *args, **kw), out)


def fitness_axes(ax, title: str, legend_loc: str = 'best', legend_size: int = 7):
  """The labels, grid and legend of a panel of champion fitness against generation."""
  ax.set_title(title)
  ax.set_xlabel('generation')
  ax.set_ylabel('champion fitness (m)')
  ax.grid(True, alpha=0.3)
  ax.legend(loc=legend_loc, fontsize=legend_size)


def finish_panels(fig, axes, used: int, head: str, fontsize: int = 10):
  """Hides the panels after the first ``used``, titles and lays out the figure."""
  for ax in axes[used:]:
    ax.set_visible(False)
  fig.suptitle(head, fontsize=fontsize, wrap=True)
  fig.tight_layout()
  fig.mjxevo_title = head


def learning_curves_figure(
  run_dirs: Sequence[Path],
  hand: float | Mapping[str, float] | None = None,
  names: Sequence[str] | None = None,
  title: str | None = None,
):
  """Champion fitness per generation, mean ± std over seeds, per controller (Fig. 6).

  One panel per experiment; runs of the same experiment and controller are pooled (their
  seeds are the trials). `hand` is the hand-designed controller's fitness, one number or
  one per experiment name, drawn as a horizontal line.
  """
  names = list(names or run_names(run_dirs))
  data = curves(run_dirs, names)
  experiments = list(dict.fromkeys(c.experiment for c in data))
  cols = min(len(experiments), 2)
  rows = math.ceil(len(experiments) / cols)
  fig = _figure(6.5 * cols, 4.2 * rows + 0.4)
  axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
  for ax, experiment in zip(axes, experiments):
    for c in (c for c in data if c.experiment == experiment):
      color = CONTROLLER_COLORS.get(c.controller, None)
      g, m, s = c.generations, c.mean, c.std
      n = c.champion.shape[0]
      label = (
        f'{CONTROLLER_NAMES.get(c.controller, c.controller)} '
        f'({n} seed{"s" * (n != 1)}: {", ".join(c.runs)})'
      )
      ax.plot(g, m, color=color, lw=2.2, label=label)
      ax.fill_between(g, m - s, m + s, color=color, alpha=0.25, lw=0)
    value = _hand_for(hand, experiment)
    if value is not None:
      ax.axhline(
        value,
        color=CONTROLLER_COLORS['hand'],
        ls='--',
        lw=1.5,
        label=f'hand-designed ({value:.2f})',
      )
    fitness_axes(ax, experiment, legend_loc='lower right', legend_size=8)
  head = title or f'Champion fitness, mean ± std over seeds — runs: {", ".join(names)}'
  finish_panels(fig, axes, len(experiments), head, fontsize=10)
  fig.mjxevo_description = 'runs: ' + ', '.join(f'{n} ({Path(d)})' for n, d in zip(names, run_dirs))
  return fig
