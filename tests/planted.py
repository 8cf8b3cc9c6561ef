"""What the analysis tests plant in a run folder in place of a training run (test helpers,
not the package's: a run writes its metrics through runio.MetricsLog, which keeps the
position its checkpoints record)."""

import json
from pathlib import Path


def append_metrics(run_dir: Path, rows):
  """Appends ``rows`` to RUN_DIR/metrics.jsonl, one JSON object a line, as a run writes
  them, whatever the file holds already."""
  with open(Path(run_dir) / 'metrics.jsonl', 'a') as f:
    f.writelines(json.dumps(r) + '\n' for r in rows)
