"""The periodic fit of one stretch of leg angles: each leg's signal, its own frequency, the
legs' common period, their phases and the nearest named pattern (mjxevo.analysis.gait labels
the whole series and its sliding windows with it). Pure numpy.

Phase convention (§2.2, "x_3(t) = x_1(t + T/2)"): leg j has phase θ_j, a fraction of a period in
[0, 1), when x_j(t) = x_ref(t + θ_j T), ref being the first leg that oscillates. It is measured
as the angle of the fundamental Fourier coefficient at the common frequency. Signals per leg
(:func:`leg_signal`):
  * a leg that rotates through full turns (the table robot's 360° hinge, §3.1; its unbounded
    angle is a ramp, its angle mod 2π the sawtooth of Fig. 4) is read as exp(±i·angle), the sign
    chosen so the leg turns forward; wrapped angles are unwrapped first, so both work;
  * a leg that swings back and forth (the ±30° universal hips, §4.5) is read as its linearly
    detrended angle. Legs are assumed to share one sign convention and one joint type: the
    phase of a turning leg (angle 0) and of a swinging one (its peak) have no common reference.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjxevo.analysis.gait_patterns import IRREGULAR
from mjxevo.analysis.gait_patterns import nearest as nearest_pattern

MIN_AMPLITUDE = 0.05  # rad peak-to-peak; a leg moving less is locked
MIN_CONCENTRATION = 0.3  # fraction of a leg's variance its periodic fit must explain
FREQ_TOL = 0.05  # relative difference of a leg's own frequency from the common one
MIN_CYCLES = 2.0  # a leg must complete this many cycles in the series (or window)
N_HARMONICS = 8  # Fourier harmonics fitted, so sawtooth-like swings count as periodic
TINY = 1e-12


class Segment(NamedTuple):
  """The fit of one stretch: its label and nearest pattern, common period and per-leg
  phases, amplitudes, own periods, rotation and activity (NaN where a leg is inactive)."""

  label: str
  period: float
  phases: np.ndarray
  amplitudes: np.ndarray
  periods: np.ndarray
  rotating: np.ndarray
  active: np.ndarray
  regularity: float
  nearest: str
  mismatch: float
  only_slow: bool  # nothing oscillates, but some leg moves more slowly than MIN_CYCLES allows


def leg_signal(theta):
  """(signal, rotating): exp(i·angle) of a leg turning full circles, else the detrended angle."""
  theta = np.unwrap(theta)  # wrapped angles (mod 2π) of a rotating leg become a ramp again
  t = np.arange(theta.size, dtype=float) - 0.5 * (theta.size - 1)
  slope, intercept = np.dot(t, theta) / np.dot(t, t), theta.mean()  # least-squares line
  if abs(slope) * theta.size >= math.pi:  # at least half a turn of net rotation
    z = np.exp(1j * math.copysign(1.0, slope) * theta)
    return z - z.mean(), True
  return theta - (slope * t + intercept), False


def _power(signal, m):
  """Hann-windowed power spectrum, zero-padded to m, non-negative frequencies."""
  spec = np.fft.fft(signal * np.hanning(signal.size), m)[: m // 2 + 1]
  return np.abs(spec) ** 2


def _peak(power, df, lo, hi):
  """Frequency of the highest spectral peak in [lo, hi], refined by a log-parabola."""
  k0 = max(1, int(math.ceil(lo / df)))
  k1 = min(power.size - 2, int(hi / df))
  k = k0 + int(np.argmax(power[k0 : k1 + 1]))
  a, b, c = np.log(power[k - 1 : k + 2] + TINY)
  denom = a - 2 * b + c
  delta = 0.5 * (a - c) / denom if denom < 0 else 0.0
  return (k + float(np.clip(delta, -0.5, 0.5))) * df


def _harmonic_fit(signals, f, dt):
  """Least-squares Fourier series at f: (coefficients for k = -K..K, explained variance R²).

  `signals` is (n, L) complex; the harmonics make sawtooth-like swings count as periodic.
  """
  n = signals.shape[0]
  k_max = max(1, min(N_HARMONICS, int(0.5 / (f * dt) - 1e-9), (n // 4 - 1) // 2))
  ks = np.arange(-k_max, k_max + 1)
  step = 2 * np.pi * f * dt
  cols = [np.ones(n, complex), np.exp(1j * step * np.arange(n))]
  for _ in range(k_max - 1):  # powers of the carrier are cheaper than exp of every column
    cols.append(cols[-1] * cols[1])
  pos = np.stack(cols, axis=1)
  basis = np.concatenate([pos[:, :0:-1].conj(), pos], axis=1)
  # Normal equations; the Gram matrix is a geometric sum in closed form (k f dt < 1/2 keeps
  # its denominators away from 0), and einsum avoids threaded BLAS on these small products.
  d = ks[None, :] - ks[:, None]
  z = np.exp(1j * step * d)
  with np.errstate(invalid='ignore', divide='ignore'):
    gram = np.where(d == 0, n, (1 - z**n) / (1 - z))
  rhs = np.einsum('nk,nl->kl', basis.conj(), signals)
  coef = np.linalg.solve(gram, rhs)
  resid = np.sum(np.abs(signals) ** 2, axis=0) - np.einsum('kl,kl->l', rhs.conj(), coef).real
  var = np.sum(np.abs(signals - signals.mean(axis=0)) ** 2, axis=0)
  r2 = np.where(var > TINY, 1.0 - resid / np.maximum(var, TINY), 0.0)
  return ks, coef, np.clip(r2, 0.0, 1.0)


def _ptp(ks, coef):
  """Peak-to-peak of the fitted periodic waveform over one cycle."""
  grid = np.linspace(0.0, 1.0, 64, endpoint=False)
  return float(np.ptp((np.exp(2j * np.pi * np.outer(grid, ks)) @ coef).real))


def segment(x, dt, patterns, tol):
  """Period, phases, regularity and label of one stretch x (n, L) of leg angles."""
  n, n_legs = x.shape
  dur = n * dt
  sigs, rotating = zip(*(leg_signal(x[:, j]) for j in range(n_legs)))
  sigs, rotating = np.stack(sigs, axis=1).astype(complex), np.array(rotating)
  m = 1 << int(math.ceil(math.log2(8 * n)))  # zero-padding: peak to 1/8 of a bin, then refined
  df, hi = 1.0 / (m * dt), 0.25 / dt
  powers = [_power(sigs[:, j], m) for j in range(n_legs)]
  own_f = np.array([_peak(p, df, 0.5 / dur, hi) for p in powers])
  amps, own_r2 = np.zeros(n_legs), np.zeros(n_legs)
  too_slow = own_f < MIN_CYCLES / dur
  for j in range(n_legs):
    ks, coef, r2 = _harmonic_fit(sigs[:, j : j + 1], own_f[j], dt)
    # a series fitted over less than MIN_CYCLES of its period is ill-conditioned (its
    # waveform can swing thousands of rad): a leg that slow moves through its raw range
    if rotating[j]:
      amps[j] = 2 * math.pi
    else:
      amps[j] = float(np.ptp(x[:, j])) if too_slow[j] else _ptp(ks, coef[:, 0])
    own_r2[j] = r2[0]
  moving = amps >= MIN_AMPLITUDE
  slow = moving & too_slow
  active = moving & ~slow & (own_r2 >= MIN_CONCENTRATION)
  nan = np.full(n_legs, np.nan)
  if not active.any():
    return Segment(
      IRREGULAR,
      math.nan,
      nan,
      amps,
      nan,
      rotating,
      active,
      0.0,
      IRREGULAR,
      math.nan,
      bool(slow.any()),
    )
  # Common frequency: peak of the legs' spectra, each normalised so every leg counts alike.
  total = sum(powers[j] / powers[j].sum() for j in np.flatnonzero(active))
  f_c = _peak(total, df, MIN_CYCLES / dur, hi)
  ks, coef, r2_c = _harmonic_fit(sigs, f_c, dt)
  c1 = coef[list(ks).index(1)]
  ref = int(np.flatnonzero(active)[0])
  phases = np.mod(np.angle(c1 / c1[ref]) / (2 * np.pi), 1.0)
  phases = np.where(active, np.where(phases >= 1.0, 0.0, phases), np.nan)
  shared = (np.abs(own_f - f_c) <= FREQ_TOL * f_c) & (r2_c >= MIN_CONCENTRATION)
  regularity = float(np.mean(np.where(active, r2_c, 0.0)))
  nearest, mismatch = IRREGULAR, math.nan
  if active.all():
    nearest, mismatch = nearest_pattern(phases, patterns)
  named = active.all() and shared.all() and mismatch <= tol
  return Segment(
    nearest if named else IRREGULAR,
    1.0 / f_c,
    phases,
    amps,
    np.where(active, 1.0 / own_f, np.nan),
    rotating,
    active,
    regularity,
    nearest,
    mismatch,
    False,
  )
