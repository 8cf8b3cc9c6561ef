"""Shared test set-up: the JAX CPU backend, and small configs reused across modules.

MJX compiles take 10–20 s each on a 2-core CPU, so tests share compiled functions through
module- or session-scoped fixtures and keep sizes small (population 8, a few hundred steps).
"""
import os

os.environ.setdefault('JAX_PLATFORMS', 'cpu')
os.environ.setdefault('MUJOCO_GL', 'osmesa')

import pytest  # noqa: E402

from mjxevo import config  # noqa: E402


def small_config(**sections) -> config.Config:
  """Population 8, 2 s episodes, two seeds, three generations: a test-sized run."""
  base = {
      'evolution': {'population': 8, 'generations': 3},
      'sim': {'episode_s': 2.0},
      'run': {'seeds': [0, 1], 'progress': False},
  }
  for k, v in sections.items():
    base[k] = {**base.get(k, {}), **v}
  return config.from_dict(base)


@pytest.fixture(scope='session')
def small_cfg() -> config.Config:
  return small_config()
