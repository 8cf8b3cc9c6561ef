"""What "the same run" means to the tests that compare two run folders (resume, the pair,
batches; test helpers, not the package's): the same metrics bit for bit as JSON floats, less
their wall-clock fields, the same champions, and the same newest checkpointed state."""

from pathlib import Path

import numpy as np

from mjxevo import checkpoint, runio

CLOCK = ('seconds', 'steps_per_s')  # metrics.jsonl's wall-clock fields


def metrics(run_dir: Path) -> list[dict]:
  """RUN_DIR/metrics.jsonl's rows without their wall-clock fields."""
  return [{k: v for k, v in r.items() if k not in CLOCK} for r in runio.read_metrics(run_dir)]


def assert_same_run(a: Path, b: Path) -> None:
  """Run folders ``a`` and ``b`` hold the same metrics, champions and newest checkpoint."""
  assert metrics(a) == metrics(b)
  ca, cb = runio.load_champions(a), runio.load_champions(b)
  for k in ('seeds', 'genomes', 'fitness', 'generation', 'lanes'):
    np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)
  ka, kb = checkpoint.latest(a), checkpoint.latest(b)
  assert ka.generation == kb.generation
  sa, sb = np.load(ka.path / 'state.npz'), np.load(kb.path / 'state.npz')
  assert sorted(sa.files) == sorted(sb.files)
  for k in sa.files:
    np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)
