"""Tests of mjxevo.loop_report: metrics.jsonl's rows and the run's log lines."""

import json

import numpy as np

from mjxevo import config, loop_report


def _cfg(**run):
  return config.from_dict(
    {
      'evolution': {'generations': 6},
      'run': {'seeds': [3, 5], 'progress': False, 'log_every': 2, **run},
    }
  )


def test_rows_per_generation_and_seed_share_the_calls_seconds():
  m = {
    'best': np.array([[1.0, 2.0], [3.0, 4.0]]),
    'champion_fitness': np.array([[1.0, 2.5], [-np.inf, 4.0]]),
    'mean': np.array([[0.5, 0.6], [0.7, 0.8]]),
    'std': np.array([[0.1, 0.2], [0.3, 0.4]]),
    'diverged': np.array([[0, 1], [2, 0]]),
  }
  rows = list(loop_report.metrics_rows(_cfg(), 4, m, 2.0, 1000.0))
  assert [(r['generation'], r['seed']) for r in rows] == [(4, 3), (4, 5), (5, 3), (5, 5)]
  assert [r['champion'] for r in rows] == [1.0, None, 2.5, 4.0]  # -inf: none yet (JSON null)
  assert [r['diverged'] for r in rows] == [0, 2, 1, 0]
  assert all(r['seconds'] == 1.0 and r['steps_per_s'] == 500.0 for r in rows)
  json.loads(json.dumps(rows, allow_nan=False))  # valid JSON, as metrics.jsonl needs


def test_without_a_bar_a_line_every_log_every_generations_and_at_the_end():
  lines = []
  cfg = _cfg()
  report = loop_report.Reporter(cfg, [(cfg, None)], [''], 0, lines.append)
  row = lambda g, c: {'generation': g, 'seed': 3, 'champion': c, 'diverged': 1}  # noqa: E731
  report(0, 1, [[row(0, None)]], 1e3)
  report(1, 3, [[row(2, 1.25)]], 1e3)
  report(3, 5, [[row(4, 2.5)]], 1e3)
  report(5, 6, [[row(5, 2.5)]], 1e3)
  report.close()
  assert lines == [
    'mjxevo: generation 3/6: champion 1.2500, 1 diverged',
    'mjxevo: generation 5/6: champion 2.5000, 1 diverged',
    'mjxevo: generation 6/6: champion 2.5000, 1 diverged',
  ]
