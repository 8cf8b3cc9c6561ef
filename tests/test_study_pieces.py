"""study_pieces.py: what a study piece records of itself and reads back from pieces.jsonl."""

from __future__ import annotations

import json

import pytest

from mjxevo import study, study_pieces


def test_seconds_left_pools_each_job_s_pieces_on_the_device(tmp_path):
  """The end-of-piece estimate: generations left × seconds per generation over all of a job's
  pieces on this kind of device (compiles out, a robust-only job's seconds in); a piece's
  admission uses the last job that advanced."""
  jobs = [  # flat on device X: 30 s for 10 generations, then 20 s for 10; bumps elsewhere
    {'device': 'X', 'jobs': [{'experiment': 'flat', 'from': 0, 'to': 10, 'seconds': 40.0,
                              'compile_s': 10.0}]},
    {'device': 'Y', 'jobs': [{'experiment': 'bumps', 'from': 0, 'to': 5, 'seconds': 9.0,
                              'compile_s': 4.0}]},
    {'device': 'X', 'jobs': [{'experiment': 'flat', 'from': 10, 'to': 20, 'seconds': 25.0,
                              'compile_s': 5.0}]},
    {'device': 'X', 'jobs': [{'experiment': 'flat', 'from': 20, 'to': 20, 'seconds': 3.0,
                              'compile_s': 0.0, 'robust': [20]}]},  # a killed piece's robust
  ]  # fmt: skip
  (tmp_path / 'pieces.jsonl').write_text(''.join(json.dumps(p) + '\n' for p in jobs))
  s = study.from_dict({'experiments': ['flat', 'bumps'], 'generations': 100})
  left = study_pieces.seconds_left
  assert left(s, tmp_path, 'Y', {'flat': 20, 'bumps': 5}) is None  # no flat on Y
  # flat done: only the bumps' 95 generations at 1 s each
  assert left(s, tmp_path, 'Y', {'flat': 100, 'bumps': 5}) == pytest.approx(95.0)
  assert left(s, tmp_path, 'X', {'flat': 20, 'bumps': 100}) == pytest.approx(
    80 * (30.0 + 20.0 + 3.0) / 20
  )
  # the last run's
  assert study_pieces.least_cost(tmp_path, 'flat', 'X') == pytest.approx(5.0 + 20.0 / 10)
  assert study_pieces.least_cost(tmp_path, 'flat', 'Y') == 0.0


def test_the_ci_scripts_host_line_runs():
  """.ci/run names the host CPU's class before the tests (CPU bits depend on it); its
  `python -c` lines must run, or CI fails before its first test."""
  import re
  import subprocess
  import sys
  from pathlib import Path

  script = (Path(__file__).parents[1] / '.ci' / 'run').read_text()
  lines = re.findall(r"\.venv/bin/python -c '([^']*)'", script)
  assert lines, 'no python -c line in .ci/run'
  for code in lines:
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
  assert 'host CPU: ' + study_pieces.host_cpu() in out.stdout
