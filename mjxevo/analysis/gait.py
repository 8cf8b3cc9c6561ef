"""Gaits from leg joint angles: common period, relative phases, named pattern, gait switches.

The paper reads gaits by eye from plots of leg angles over time (§3.2 Fig. 4, §4.3 Fig. 8).
Here a gait is what §2.2 derives from the coupled cell system: one period T shared by all legs
plus fixed phase shifts between them; a named gait is a row of per-leg phase shifts (§1 Fig. 1,
§2.2 Table 1; §4.4 for six legs: mjxevo.analysis.gait_patterns). Pure numpy.

Each stretch (the whole series, each window) is fitted by mjxevo.analysis.gait_fit: its
phase convention and per-leg signals are stated there; its thresholds are re-exported here.
Switches (§4.3, Fig. 8) are found by labelling sliding windows, then placed by a change-point fit
of the per-instant pattern costs over the windows around each change (`_refine_switch`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from mjxevo.analysis.gait_fit import (  # noqa: F401  (re-exported: gait.MIN_AMPLITUDE, ...)
  FREQ_TOL,
  MIN_AMPLITUDE,
  MIN_CONCENTRATION,
  MIN_CYCLES,
  TINY,
  leg_signal,
  segment,
)
from mjxevo.analysis.gait_patterns import (
  HEXAPOD_LEGS,
  IRREGULAR,
  PHASE_TOL,
  QUADRUPED_LEGS,
  check_patterns,
  patterns_for,
)

MIN_SAMPLES = 16


class TooShort(ValueError):
  """No leg of a series completes MIN_CYCLES cycles, in the whole or in any window: too
  short an input, or legs that barely move (to a study, a result: a crippled gait)."""


class WindowTooShort(ValueError):
  """A `window_s` that holds fewer than MIN_CYCLES periods of the series' gait."""


class GaitWindow(NamedTuple):
  """The gait of one sliding window [start, end) in seconds."""

  start: float
  end: float
  label: str
  period: float
  regularity: float


class GaitChange(NamedTuple):
  """A switch of gait label at `time` seconds (§4.3, Fig. 8: bound to trot)."""

  time: float
  from_label: str
  to_label: str


def _num(value):
  """A JSON number, or None where undefined (NaN)."""
  value = float(value)
  return value if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True)
class GaitReport:
  """What `analyze` found; per-leg tuples follow `leg_names` (NaN where a leg is locked).

  `amplitudes` are peak-to-peak ranges of motion over one cycle in rad (2π for a leg that
  turns full circles); `regularity` in [0, 1] is the mean over legs of the variance explained
  by a Fourier series at the common frequency (0 for locked legs); `nearest` and `mismatch`
  are the closest named pattern and its max circular phase error, even when too far to name
  (where every window names one gait that the whole series' fit misses, `analyze` takes the
  windows' label, period and regularity).
  """

  label: str
  period: float
  phases: tuple[float, ...]
  amplitudes: tuple[float, ...]
  locked: tuple[str, ...]
  regularity: float
  leg_names: tuple[str, ...]
  windows: tuple[GaitWindow, ...] = ()
  changes: tuple[GaitChange, ...] = ()
  periods: tuple[float, ...] = ()
  rotating: tuple[bool, ...] = ()
  nearest: str = IRREGULAR
  mismatch: float = math.nan

  def to_dict(self) -> dict:
    """Plain floats, lists and strings (NaN as None), ready for json.dumps."""
    nums = lambda xs: [_num(x) for x in xs]  # noqa: E731
    return {
      'label': self.label,
      'period': _num(self.period),
      'phases': nums(self.phases),
      'amplitudes': nums(self.amplitudes),
      'locked': list(self.locked),
      'regularity': _num(self.regularity),
      'leg_names': list(self.leg_names),
      'periods': nums(self.periods),
      'rotating': [bool(r) for r in self.rotating],
      'nearest': self.nearest,
      'mismatch': _num(self.mismatch),
      'windows': [
        {k: v if isinstance(v, str) else _num(v) for k, v in w._asdict().items()}
        for w in self.windows
      ],
      'changes': [{**c._asdict(), 'time': _num(c.time)} for c in self.changes],
    }

  def summary(self) -> str:
    """One line, e.g. 'trot (period 0.82 s, regularity 0.97)'."""
    period = f'period {self.period:.2f} s' if math.isfinite(self.period) else 'no period'
    text = f'{self.label} ({period}, regularity {self.regularity:.2f})'
    if self.locked:
      text += f'; locked: {", ".join(self.locked)}'
    for c in self.changes:
      text += f'; {c.from_label}->{c.to_label} at {c.time:.1f} s'
    return text


def offset(report: GaitReport, seconds: float) -> GaitReport:
  """`report` of a series that starts ``seconds`` into a longer one, its window and change
  times moved onto that one's clock (`analyze` counts from the series' first sample)."""
  return dataclasses.replace(
    report,
    windows=tuple(w._replace(start=w.start + seconds, end=w.end + seconds) for w in report.windows),
    changes=tuple(c._replace(time=c.time + seconds) for c in report.changes),
  )


def _windows(x, dt, window_s, step_s, patterns, tol, whole):
  """Labels over sliding windows (one window of the whole series if it is shorter), and
  which legs oscillate in at least one window."""
  n = x.shape[0]
  n_win, n_step = int(round(window_s / dt)), max(1, int(round(step_s / dt)))
  if n_win >= n:
    whole_window = GaitWindow(0.0, n * dt, whole.label, whole.period, whole.regularity)
    return [whole_window], whole.active
  out, active = [], np.zeros_like(whole.active)
  for i0 in range(0, n - n_win + 1, n_step):
    seg = segment(x[i0 : i0 + n_win], dt, patterns, tol)
    out.append(GaitWindow(i0 * dt, (i0 + n_win) * dt, seg.label, seg.period, seg.regularity))
    active |= seg.active
  return out, active


def _runs(labels, max_transition):
  """Runs [label, first, last] of equal labels, dropping short 'irregular' runs between two
  others: windows that straddle a switch mix two gaits and read as irregular (§4.3, Fig. 8)."""
  runs = []
  for i, label in enumerate(labels):
    if runs and runs[-1][0] == label:
      runs[-1][2] = i
    else:
      runs.append([label, i, i])
  kept = []
  for r, (label, first, last) in enumerate(runs):
    inner = 0 < r < len(runs) - 1
    if label == IRREGULAR and inner and last - first + 1 <= max_transition:
      continue
    if kept and kept[-1][0] == label:
      kept[-1][2] = last
    else:
      kept.append([label, first, last])
  return kept


def _refine_switch(x, dt, before, after, pattern_a, pattern_b, not_before=None):
  """Switch time inside the span of windows `before` and `after`, by a change-point fit.

  Each leg's phasor at the gait frequency is averaged over a sliding period (complex
  demodulation); a pattern's cost at each instant is 1 - |mean_j u_j exp(-2πi p_j)|, which
  ignores a common phase drift. The curve cost_A - cost_B (a missing pattern, 'irregular',
  counts 0) is fitted by two constants; the best split is the switch. With `not_before`
  (s) the fit starts late enough that the switch is at or after it; if less than a
  period's room is left, the switch is `not_before` itself.
  """
  i0, i1 = int(round(before.start / dt)), int(round(after.end / dt))
  period = float(np.nanmean([before.period, after.period]))
  p = max(2, int(round(period / dt)))  # boxcar of exactly one period cancels the 2f image
  if not_before is not None:
    i0 = max(i0, math.ceil(not_before / dt - 1 - (p - 1) / 2))
    if i1 - i0 < p + 2:
      return not_before
  seg = x[i0:i1]
  carrier = np.exp(-2j * np.pi * np.arange(seg.shape[0]) / p)
  units = []
  for j in range(seg.shape[1]):
    c = np.concatenate([[0.0], np.cumsum(leg_signal(seg[:, j])[0] * carrier)])
    box = (c[p:] - c[:-p]) / p
    # Unit phasors, but a leg that stops (|box| far below its usual size) fades to 0.
    scale = max(float(np.percentile(np.abs(box), 90)), TINY)
    units.append(box / np.maximum(np.abs(box), scale))
  units = np.stack(units, axis=1)
  curve = np.zeros(units.shape[0])
  for pattern, sign in ((pattern_a, 1.0), (pattern_b, -1.0)):
    if pattern is not None:
      phasor = np.exp(-2j * np.pi * np.asarray(pattern))
      curve += sign * (1.0 - np.abs(np.mean(units * phasor, axis=1)))
  cum, k = np.cumsum(curve), np.arange(1, curve.size)
  score = cum[:-1] ** 2 / k + (cum[-1] - cum[:-1]) ** 2 / (curve.size - k)
  time = (i0 + 1 + int(np.argmax(score)) + (p - 1) / 2) * dt  # centre of first new boxcar
  return time if not_before is None else max(time, not_before)


def _changes(x, dt, windows, window_s, step_s, patterns):
  """(time, from, to) for each label change, refined by `_refine_switch`, in time order.

  Each switch is fitted over the span of the two windows around it, so the spans of two
  switches around a short run overlap; where the second would fall before the first, it
  is fitted again from the first on.
  """
  runs = _runs([w.label for w in windows], int(math.ceil(window_s / step_s)))
  out = []
  for (label_a, _, last_a), (label_b, first_b, _) in zip(runs, runs[1:]):
    wa, wb = windows[last_a], windows[first_b]
    pa, pb = patterns.get(label_a), patterns.get(label_b)
    time = _refine_switch(x, dt, wa, wb, pa, pb)
    if out and time < out[-1].time:
      time = _refine_switch(x, dt, wa, wb, pa, pb, not_before=out[-1].time)
    out.append(GaitChange(float(time), label_a, label_b))
  return out


def _validate(angles, dt, leg_names, joint):
  """Leg angles as (T, L) float array and the leg names; one-line ValueError otherwise."""
  a = np.asarray(angles, dtype=float)
  if a.ndim not in (2, 3):
    raise ValueError(f'angles must have shape (T, L) or (T, L, J); got shape {a.shape}')
  if not np.all(np.isfinite(a)):
    t, leg = np.argwhere(~np.isfinite(a))[0][:2]
    raise ValueError(f'angles must be finite; found NaN or inf at time step {t}, leg {leg}')
  if a.ndim == 3:
    if not -a.shape[2] <= joint < a.shape[2]:
      raise ValueError(f'joint={joint} is out of range for {a.shape[2]} joints per leg')
    a = a[:, :, joint]
  n, n_legs = a.shape
  if n_legs < 2:
    raise ValueError(f'angles must hold at least 2 legs (axis 1); got {n_legs}')
  if n < MIN_SAMPLES:
    raise ValueError(f'angles has {n} time steps; at least {MIN_SAMPLES} are needed')
  try:
    dt = float(dt)
  except (TypeError, ValueError):
    raise ValueError(f'dt must be a positive number of seconds; got {dt!r}') from None
  if not (math.isfinite(dt) and dt > 0):
    raise ValueError(f'dt must be a positive number of seconds; got {dt!r}')
  if leg_names is None:
    leg_names = {4: QUADRUPED_LEGS, 6: HEXAPOD_LEGS}.get(n_legs)
    leg_names = leg_names or tuple(f'leg{i}' for i in range(n_legs))
  leg_names = tuple(str(name) for name in leg_names)
  if len(leg_names) != n_legs or len(set(leg_names)) != n_legs:
    raise ValueError(f'leg_names must be {n_legs} distinct names; got {leg_names}')
  return a, dt, leg_names


def _positive(name, value):
  if not (isinstance(value, (int, float, np.number)) and math.isfinite(value) and value > 0):
    raise ValueError(f'{name} must be a positive number of seconds; got {value!r}')
  return float(value)


def analyze(
  angles,
  dt,
  leg_names: Sequence[str] | None = None,
  window_s: float | None = None,
  step_s: float | None = None,
  *,
  joint: int = 0,
  patterns: Mapping[str, Sequence[float]] | None = None,
  tolerance: float = PHASE_TOL,
) -> GaitReport:
  """Gait of leg joint angles `angles` (T, L) or (T, L, J) in rad, sampled every `dt` s.

  Legs in the robot's order (LF, RF, LR, RR; six legs LF, RF, LM, RM, LR, RR). For (T, L, J)
  phases come from joint `joint`, by default 0, the longitudinal (forward-backward) angle.
  A leg does not oscillate in a stretch if its fitted range of motion is below MIN_AMPLITUDE,
  it completes fewer than MIN_CYCLES cycles, or a Fourier series at its own dominant frequency
  explains less than MIN_CONCENTRATION of its variance; its phase and period are then NaN.
  It is `locked` if it oscillates neither over the whole series nor in any window (a leg
  whose phase jumps at a gait switch, Fig. 8, fails the first test but not the second).
  The common period comes from the summed normalised spectra of the legs that oscillate.
  The label is the pattern of `patterns` (default `patterns_for(L)`) whose phases, after
  the best global shift, all lie within `tolerance` of the measured ones (circular
  distance); it is 'irregular' if a leg does not oscillate over the whole series, a leg's
  own frequency differs from the common one by more than FREQ_TOL, or no pattern is that
  close, unless every window carries one and the same named pattern: a gait whose period
  wanders by a few percent holds in each window but not in one fit over tens of cycles,
  and is that pattern (`nearest` too), with the windows' median period and regularity;
  phases, amplitudes and `mismatch` stay the whole series' fit (NaN where it failed).
  Windows of `window_s` (default max(4 periods, 5 s)) every `step_s` (default 1 s) are
  labelled alike. `changes` are their label switches, short 'irregular' runs between two
  labels being the windows that straddle a switch; each is placed by `_refine_switch`.
  A series in which no leg oscillates, over the whole or in any window, while some leg moves
  more slowly than MIN_CYCLES allows is too short (TooShort); a slow drift that outweighs
  a leg's swing over the whole series is not, as long as the windows hold the swing.
  """
  x, dt, names = _validate(angles, dt, leg_names, joint)
  if not 0 < tolerance < 0.5:
    raise ValueError(f'tolerance must lie in (0, 0.5) of a period; got {tolerance!r}')
  table = check_patterns(patterns_for(len(names)) if patterns is None else patterns, len(names))
  whole = segment(x, dt, table, tolerance)
  has_period = math.isfinite(whole.period)
  if window_s is None:
    window_s = max(4 * whole.period, 5.0) if has_period else 5.0
  window_s = _positive('window_s', window_s)
  if has_period and window_s < MIN_CYCLES * whole.period:
    raise WindowTooShort(
      f'window_s={window_s:g} holds fewer than {MIN_CYCLES:g} periods of the '
      f'gait (period {whole.period:.3g} s); use a longer window'
    )
  step_s = _positive('step_s', 1.0 if step_s is None else step_s)
  windows, active_somewhere = _windows(x, dt, window_s, step_s, table, tolerance, whole)
  if whole.only_slow and not active_somewhere.any():
    raise TooShort(
      f'series of {x.shape[0] * dt:.2f} s is too short: no leg completes '
      f'{MIN_CYCLES:g} cycles; give at least two periods of motion'
    )
  changes = _changes(x, dt, windows, window_s, step_s, table)
  label, period, regularity, nearest = whole.label, whole.period, whole.regularity, whole.nearest
  held = {w.label for w in windows}
  if label == IRREGULAR and not changes and len(held) == 1 and IRREGULAR not in held:
    # Every window holds one gait that one fit over the whole series does not: its period
    # wanders by a few percent, which decoheres a single frequency over tens of cycles.
    label = nearest = held.pop()
    period = float(np.median([w.period for w in windows]))
    regularity = float(np.median([w.regularity for w in windows]))
  floats = lambda xs: tuple(float(v) for v in xs)  # noqa: E731
  return GaitReport(
    label=label,
    period=float(period),
    phases=floats(whole.phases),
    amplitudes=floats(whole.amplitudes),
    regularity=float(regularity),
    locked=tuple(name for name, on in zip(names, whole.active | active_somewhere) if not on),
    leg_names=names,
    windows=tuple(windows),
    changes=tuple(changes),
    periods=floats(whole.periods),
    rotating=tuple(bool(r) for r in whole.rotating),
    nearest=nearest,
    mismatch=float(whole.mismatch),
  )
