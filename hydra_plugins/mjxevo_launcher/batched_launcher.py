"""``hydra/launcher=batched``: a sweep's jobs that can share a batch, trained as one.

    mjxevo train --multirun controller=modular,nonmodular evolution.sigma=0.1,0.2,0.4 \\
        hydra/launcher=batched

The six jobs differ only in controller and evolution settings, so they are one batch
(mjxevo/batch.py): one compiled generation evaluates all their robots in one MJX batch, and
each job keeps its ordinary run folder in the sweep (hydra.sweep.dir/hydra.sweep.subdir, its
.hydra/ record written by Hydra as for any job). Jobs that cannot share a batch (another
robot, terrain or physics, CPU MuJoCo, several devices) form batches of their own, or run
alone as under Hydra's basic launcher, each with a one-line note. The batches run one after
another in this process. `mjxevo resume SWEEP_DIR` replays the sweep with resume=true.

Hydra finds the class here by scanning the ``hydra_plugins`` namespace package, and
configs/hydra/launcher/batched.yaml names it. This module is imported by every Hydra app at
start-up, so it imports nothing of mjxevo until a sweep is launched.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any, Optional, Sequence

from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobReturn, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

log = logging.getLogger(__name__)


def _run_folder(_node) -> Path:
  """A batched job's task: its run folder (run_job has made it and written .hydra/)."""
  return Path(HydraConfig.get().runtime.output_dir)


class BatchedLauncher(Launcher):
  def __init__(self) -> None:
    super().__init__()
    self.config: Optional[DictConfig] = None
    self.task_function: Optional[TaskFunction] = None
    self.hydra_context: Optional[HydraContext] = None

  def setup(
    self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig
  ) -> None:
    self.config, self.hydra_context, self.task_function = config, hydra_context, task_function

  def _job(self, overrides: Sequence[str], idx: int) -> DictConfig:
    sweep_config = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
    with open_dict(sweep_config):
      sweep_config.hydra.job.id = idx
      sweep_config.hydra.job.num = idx
    return sweep_config

  def _run(self, sweep_config: DictConfig, task: TaskFunction) -> JobReturn:
    ret = run_job(
      hydra_context=self.hydra_context,
      task_function=task,
      config=sweep_config,
      job_dir_key='hydra.sweep.dir',
      job_subdir_key='hydra.sweep.subdir',
    )
    configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
    return ret

  def launch(
    self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
  ) -> Sequence[JobReturn]:
    from mjxevo import batch, cli, distributed, usage

    setup_globals()
    configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
    sweep_dir = Path(os.path.abspath(str(self.config.hydra.sweep.dir)))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    jobs = [self._job(o, initial_job_idx + i) for i, o in enumerate(job_overrides)]
    try:
      cfgs = [cli.to_config(_task(j)) for j in jobs]
      # A job of several processes (distributed.py) runs alone, as its launch needs.
      why = [
        None if distributed.plan(c.run) is None else 'run.distributed: several processes'
        for c in cfgs
      ]
    except usage.user_errors() as e:
      usage.fail(str(e))
    groups, notes = batch.group(cfgs, why)
    log.info(
      f'Batched launcher: {len(jobs)} jobs in {len(groups)} batch{"es" if len(groups) > 1 else ""}'
    )
    for i, overrides in enumerate(job_overrides):
      log.info(f'\t#{initial_job_idx + i} : {" ".join(filter_overrides(overrides))}')
    for note in notes:
      print(f'mjxevo: {note}', flush=True)
    rets: dict[int, JobReturn] = {}
    for g in groups:
      if len(g) == 1:  # an ordinary job: Hydra's basic launcher would run it so
        rets[g[0]] = self._run(jobs[g[0]], self.task_function)
      else:
        for i, r in zip(g, self._batch([jobs[i] for i in g], [cfgs[i] for i in g], sweep_dir)):
          rets[i] = r
    return [rets[i] for i in range(len(jobs))]

  def _batch(self, jobs: list[DictConfig], cfgs: list, root: Path) -> list[JobReturn]:
    """The jobs' run folders made (and their .hydra/ records written) by Hydra, then trained
    as one batch rooted at the sweep's folder; a refused batch puts back the records."""
    from mjxevo import loop, runio, usage

    logging.raiseExceptions = False  # a log file on a full disk: no traceback per record
    record = {}
    for j in jobs:
      HydraConfig.instance().set_config(j)
      folder = Path(str(OmegaConf.select(j, 'hydra.sweep.dir'))) / str(
        OmegaConf.select(j, 'hydra.sweep.subdir')
      )
      hydra_dir = folder / str(j.hydra.output_subdir or '.hydra')
      if hydra_dir.is_dir():
        record.update({p: p.read_bytes() for p in hydra_dir.glob('*.yaml')})
    rets = [self._run(j, _run_folder) for j in jobs]
    try:
      summary = loop.run_batch([(c, r.return_value) for c, r in zip(cfgs, rets)], root)
    except usage.user_errors() as e:
      for p, data in record.items():
        try:
          runio.atomic_write_bytes(p, data)
        except runio.RunError:
          pass
      usage.fail(str(e))
    for r, s in zip(rets, summary['runs']):
      r.return_value = s
    return rets


def _task(job: DictConfig) -> Any:
  """The job's own config, without Hydra's section (as run_job hands it to the task)."""
  task = OmegaConf.masked_copy(job, [k for k in job.keys() if k != 'hydra'])
  return task
