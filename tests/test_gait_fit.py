"""Tests of mjxevo.analysis.gait_fit: the periodic fit of one stretch of leg angles (the
signals of §3.1's turning legs and §4.5's swinging hips; the phases of §2.2, Table 1)."""

import math

import numpy as np
import pytest

from mjxevo.analysis import gait_fit, gait_patterns

DT = 0.01
TROT = gait_patterns.QUADRUPED_PATTERNS['trot']


def test_leg_signal_of_a_turning_leg_is_a_unit_phasor_turning_forward():
  t = np.arange(500) * DT
  for direction in (1.0, -1.0):
    theta = direction * 2 * np.pi * t / 0.8 + 0.3
    z, rotating = gait_fit.leg_signal(np.mod(theta, 2 * np.pi))  # wrapped, as MuJoCo's mod 2π
    assert rotating
    np.testing.assert_allclose(np.abs(z + np.exp(1j * direction * theta).mean()), 1.0, atol=1e-9)
    # exp(±i·angle) with the sign that makes it turn forward: the phase always increases
    assert np.all(np.diff(np.unwrap(np.angle(z + np.exp(1j * direction * theta).mean()))) > 0)


def test_leg_signal_of_a_swinging_leg_is_its_detrended_angle():
  t = np.arange(400) * DT
  swing = 0.4 * np.sin(2 * np.pi * t / 1.1)
  x, rotating = gait_fit.leg_signal(swing + 0.2 + 0.05 * t)  # offset and a slow drift
  assert not rotating
  np.testing.assert_allclose(x, swing - np.polyval(np.polyfit(t, swing, 1), t), atol=1e-9)


@pytest.mark.parametrize('period', [0.6, 1.3])
def test_segment_of_a_trot_reads_its_period_phases_and_amplitudes(period):
  t = np.arange(1000)[:, None] * DT
  x = 0.4 * np.sin(2 * np.pi * (t / period + np.asarray(TROT)))
  fit = gait_fit.segment(x, DT, gait_patterns.QUADRUPED_PATTERNS, gait_patterns.PHASE_TOL)
  assert fit.label == fit.nearest == 'trot'
  assert fit.period == pytest.approx(period, rel=1e-3)
  np.testing.assert_allclose(fit.periods, period, rtol=1e-3)
  d = (fit.phases - (np.asarray(TROT) - TROT[0])) % 1.0
  assert np.all(np.minimum(d, 1 - d) < 1e-3), fit.phases
  np.testing.assert_allclose(fit.amplitudes, 0.8, rtol=1e-3)  # peak to peak of 0.4 sin
  assert fit.regularity > 0.998  # measured 0.9999 (0.6 s) and 0.9989 (1.3 s)
  assert fit.active.all() and not fit.rotating.any() and not fit.only_slow


def test_segment_of_still_and_slow_legs():
  n = 300
  still = np.zeros((n, 4))
  fit = gait_fit.segment(still, DT, gait_patterns.QUADRUPED_PATTERNS, gait_patterns.PHASE_TOL)
  assert fit.label == gait_patterns.IRREGULAR and math.isnan(fit.period)
  assert not fit.active.any() and not fit.only_slow
  # one cycle in 3 s: below MIN_CYCLES, so nothing oscillates and the stretch is too slow
  slow = 0.5 * np.sin(2 * np.pi * np.arange(n)[:, None] * DT / 3.0) + np.zeros((1, 4))
  fit = gait_fit.segment(slow, DT, gait_patterns.QUADRUPED_PATTERNS, gait_patterns.PHASE_TOL)
  assert not fit.active.any() and fit.only_slow
  np.testing.assert_allclose(fit.amplitudes, np.ptp(slow, axis=0))  # the raw range
