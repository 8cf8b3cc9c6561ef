"""study_robust.py: the starts every champion is re-evaluated on (the toy study in
test_study.py runs robust_eval and hand_eval end to end)."""

from __future__ import annotations

import numpy as np

from mjxevo import study, study_robust


def test_starts_are_fixed_and_start_zero_is_unperturbed():
  s = study.from_dict({'robust_starts': 8})
  a, b = study_robust.starts_noise(s, 10), study_robust.starts_noise(s, 10)
  assert a.shape == (8, 10) and np.array_equal(a, b)
  assert not a[0].any() and 1e-7 < np.abs(a[1:]).mean() < 1e-5
