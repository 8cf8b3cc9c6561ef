"""Seeing and measuring evolved behaviour (§4): from run and study folders, after training.

- `gait_patterns`, `gait`: the named gaits' phase patterns (read from configs/cell_system/)
  and gaits from leg joint angles (pure numpy).
- `record`: champions' trajectories, re-simulated (through `train` and `sim`) and saved in
  the run folder; everything else here reads them and simulates nothing.
- `plots`, `report`: the paper's figures and one report folder for a set of runs.
- `render` (mp4, MuJoCo's renderer) and `viewer` (brax's interactive HTML page): drawn
  from recorded poses.
- `study_data`, `study_gaits`, `study_stats`, `study_claims`, `study_verdicts`,
  `study_report`: the reproduction study read, its gaits, its robust figures and tests, the
  rules that test the paper's claims on it, the claims' verdicts, its report.
- `files`: atomic writes of the outputs; `commands`: the analysis verbs of the CLI.
"""
