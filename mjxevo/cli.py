"""The `mjxevo` command. Hydra lives here and only here.

    mjxevo train [OVERRIDES...] [--multirun]     evolve (Hydra: configs/, run folder)
    mjxevo resume RUN_DIR                        continue a run from its newest checkpoint
    mjxevo eval RUN_DIR [--json] [--record [--every K]]
                                                 re-evaluate (and record) a run's champions
    mjxevo eval [OVERRIDES...] [--json]          evaluate a configured controller (hand)
    mjxevo gait RUN_DIR... [--seed S] [--from T] [--json]
                                                 the champions' gaits (pronk, trot, ...)
    mjxevo render RUN_DIR [--seed S] [--out PATH] [--seconds T]
                                                 mp4 of a champion walking, and a 3D HTML page
    mjxevo report RUN_DIR... --out DIR [--from T]
                                                 curves, gait table, plots, videos: index.html
    mjxevo study [study=figure6|toy] [study.KEY=V ...] [JOB OVERRIDES...]
                                                 the paper's study (§4), advanced within a budget
    mjxevo study-report STUDY_DIR --out DIR      Figure 6, claims, gait census of a study
    mjxevo bench [--quick] [--json PATH] [OVERRIDES...]
                                                 MJX against CPU MuJoCo throughput

Every command answers -h/--help with its usage (exit 0); `mjxevo help COMMAND` too. A
user's mistake ends with one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path

from mjxevo.usage import fail
from mjxevo.usage import user_errors as _user_errors

USAGE = __doc__.split('\n\n')[1]


def configs_dir() -> str:
  """configs/ for Hydra: the repository's in a checkout, else the packaged copy
  (config.configs_dir), with ``section_defaults`` registered in Hydra's ConfigStore first."""
  from mjxevo import config

  _register_section_defaults()
  return str(config.configs_dir())


@functools.cache
def _register_section_defaults():
  """The dataclass defaults of every section but the cell system (whose files each state a
  whole system) as the config ``section_defaults``, which configs/config.yaml's defaults list
  starts from: the YAML files then hold only what differs from the defaults, and every key
  is there for an override (``sim.dt=0.005``) to replace."""
  from hydra.core.config_store import ConfigStore

  from mjxevo import config

  defaults = config.Config().to_dict()
  ConfigStore.instance().store(
    name='section_defaults',
    node={k: v for k, v in defaults.items() if k not in ('experiment', 'cell_system')},
  )


def to_config(cfg_node):
  """OmegaConf (from Hydra) → validated frozen Config; nothing of OmegaConf goes further."""
  from omegaconf import OmegaConf

  from mjxevo import config

  return config.from_dict(OmegaConf.to_container(cfg_node, resolve=True))


def compose_config(overrides: list[str]):
  """The validated Config of ``mjxevo train OVERRIDES...`` (configs/: groups, experiments and
  presets applied), through Hydra's compose API; the library's ``mjxevo.compose``.

  A bad override raises config.ConfigError with the one line the command would print.
  """
  from hydra import compose as hydra_compose
  from hydra import initialize_config_dir
  from hydra.errors import HydraException
  from omegaconf.errors import OmegaConfBaseException

  from mjxevo.config import ConfigError

  try:
    with initialize_config_dir(config_dir=configs_dir(), version_base=None):
      return to_config(hydra_compose('config', overrides=list(overrides)))
  except (HydraException, OmegaConfBaseException) as e:
    raise ConfigError(' '.join(str(e).split()).split(' Config search path')[0]) from None


def compose(overrides: list[str]):
  """compose_config, for commands that take overrides but are not Hydra apps: a bad
  override ends the command with its one line (exit 2)."""
  try:
    return compose_config(overrides)
  except _user_errors() as e:
    fail(str(e))


_PREVALIDATE_JOBS = 64  # a larger sweep's later jobs are checked when Hydra starts them

# Hydra's flags that take a value (hydra/_internal/utils.py, get_args_parser): `--cfg job` is
# one flag, not a flag and an override. --info's value is optional, one of its choices.
_HYDRA_VALUED = ('--cfg', '-c', '--package', '-p', '--config-path', '-cp', '--config-name', '-cn')
_HYDRA_VALUED += ('--config-dir', '-cd', '--experimental-rerun')
_HYDRA_INFO = ('all', 'config', 'defaults', 'defaults-tree', 'plugins', 'searchpath')


def split_flags(argv: list[str]) -> tuple[list[str], list[str]]:
  """(Hydra's flags with their values, the overrides) of ``mjxevo train``'s arguments."""
  flags, overrides, i = [], [], 0
  while i < len(argv):
    a, after = argv[i], argv[i + 1 : i + 2]
    (flags if a.startswith('-') else overrides).append(a)
    if after and (a in _HYDRA_VALUED or (a in ('--info', '-i') and after[0] in _HYDRA_INFO)):
      flags.append(after[0])
      i += 1
    i += 1
  return flags, overrides


def config_dir_override(argv: list[str]) -> list[str]:
  """``argv`` with Hydra's ``--config-dir DIR`` (``-cd DIR``: a folder of the user's own
  config files, e.g. DIR/robot/NAME.yaml for ``robot=NAME``) as the override
  ``hydra.searchpath=[file://DIR]``, which Hydra also honours and records in the run's
  .hydra/hydra.yaml: every command that composes (prevalidate, eval, resume) then finds the
  files, and ``mjxevo resume`` replays it."""
  flags, overrides = split_flags(argv)
  given, kept = [], []
  for i, f in enumerate(flags):
    name, eq, value = f.partition('=')
    if f in ('--config-dir', '-cd') and i + 1 < len(flags):
      given.append(flags[i + 1])
    elif name in ('--config-dir', '-cd') and eq:
      given.append(value)
    elif not (i and flags[i - 1] in ('--config-dir', '-cd')):
      kept.append(f)
  if not given:
    return argv
  if len(given) > 1 or any(o.startswith('hydra.searchpath=') for o in overrides):
    fail('name your config folder once: --config-dir DIR or hydra.searchpath=[file://DIR]')
  if not Path(given[0]).is_dir():
    fail(f'--config-dir {given[0]}: no such folder')
  return [*overrides, f'hydra.searchpath=[{_quoted(Path(given[0]), "file://")}]', *kept]


def prevalidate(argv: list[str]) -> list:
  """Composes and validates every job of a (multi)run before Hydra launches any.

  Hydra's own errors (an unknown group option, a key not in the config) would otherwise
  print several lines and exit 1; and a sweep's bad value would surface only when its job
  starts. Each combination of swept values is composed here, at most _PREVALIDATE_JOBS of them;
  their Configs are returned. Hydra's own overrides (``hydra.…``, ``hydra/launcher=ray``)
  are left to Hydra: they choose where and how jobs run, never what they compute.
  """
  import itertools

  from hydra.core.override_parser.overrides_parser import OverridesParser
  from hydra.errors import HydraException

  flags, overrides = split_flags(argv)
  keep = [  # hydra.searchpath (the user's config files) does choose what they compute
    o
    for o in overrides
    if o.startswith('hydra.searchpath=') or not o.startswith(('hydra.', 'hydra/'))
  ]
  try:
    parsed = OverridesParser.create().parse_overrides(keep)
  except HydraException as e:
    fail(' '.join(str(e).split()))
  choices = []
  for text, o in zip(keep, parsed):
    if o.is_sweep_override() and ('--multirun' in flags or '-m' in flags):
      key = o.get_key_element()
      choices.append([f'{key}={v}' for v in o.sweep_string_iterator()])
    else:
      choices.append([text])
  return [
    compose(list(combo))
    for combo in itertools.islice(itertools.product(*choices), _PREVALIDATE_JOBS)
  ]


def _join_processes(cfg, argv: list[str]) -> list[str]:
  """Starts JAX's multi-controller runtime for a distributed run, before any JAX computation.

  Returns the overrides to run with: a process other than 0 tells Hydra to write nothing
  (no .hydra/ record, no log file) into the run folder that process 0 writes. Every process
  must name the same folder, so one that Hydra would stamp with the time it started is
  refused: the processes start at different moments.
  """
  from mjxevo import distributed
  from mjxevo.config import ConfigError

  try:
    launch = distributed.plan(cfg.run)
    if launch is None:
      return argv
    given = [a.partition('=')[2] for a in argv if a.startswith('hydra.run.dir=')]
    if not given or not given[-1] or '${now' in given[-1]:
      fail(
        'a run over several processes needs one run folder that all of them name: add '
        'hydra.run.dir=PATH (without ${now:...}), e.g. hydra.run.dir=runs/flat/$SLURM_JOB_ID'
      )
    distributed.initialize(launch)
  except ConfigError as e:
    fail(str(e))
  if distributed.is_writer():
    return argv
  import jax

  print(
    f'mjxevo: process {jax.process_index()} of {jax.process_count()} joined; only process 0 '
    'writes the run folder',
    file=sys.stderr,
  )
  return [*argv, 'hydra.output_subdir=null', 'hydra/job_logging=stdout']


TRAIN_DESCRIPTION = """\
Evolves controllers (§4.1) for the config that configs/config.yaml composes with OVERRIDES:
GROUP=OPTION picks a file of a config group, KEY=VALUE sets a value (Hydra's syntax), e.g.
  mjxevo train experiment=flat controller=nonmodular seeds=[0,1,2] generations=100
The run folder is runs/EXPERIMENT-CONTROLLER/TIME unless hydra.run.dir=PATH names one;
`mjxevo resume RUN_DIR` continues it. Keys and allowed values: mjxevo/config.py."""


def _train_parser():
  """argparse for `train --help` only: Hydra parses train's arguments."""
  import argparse

  import yaml

  from mjxevo.usage import Parser

  root = Path(configs_dir())
  groups = [
    k
    for d in yaml.safe_load((root / 'config.yaml').read_text())['defaults']
    if isinstance(d, dict)
    for k in d
  ]
  lines = [f'  {g}: {", ".join(sorted(f.stem for f in (root / g).glob("*.yaml")))}' for g in groups]
  p = Parser(
    prog='mjxevo train',
    usage='mjxevo train [OVERRIDES ...] [--multirun] [HYDRA FLAGS]',
    description=TRAIN_DESCRIPTION,
    formatter_class=argparse.RawDescriptionHelpFormatter,
    epilog='config groups (GROUP=OPTION):\n'
    + '\n'.join(lines)
    + "\n\nHydra's own flags pass through, e.g. --cfg job (print the composed config "
    'instead\nof running), --config-dir DIR (a folder of your own config files, e.g.\n'
    'DIR/robot/NAME.yaml for robot=NAME) and --hydra-help (all of them).',
  )
  p.add_argument('overrides', nargs='*', metavar='OVERRIDES', help='GROUP=OPTION or KEY=VALUE')
  p.add_argument(
    '-m',
    '--multirun',
    action='store_true',
    help='a sweep: one job per combination of comma-separated values, e.g. '
    'experiment=flat,bumps controller=modular,nonmodular '
    '(hydra/launcher=batched trains the jobs that can share a batch in one '
    'compiled call; submitit_slurm|ray spread them over a cluster)',
  )
  return p


def cmd_train(argv: list[str]):
  import logging

  if any(a in ('-h', '--help') for a in argv):  # mjxevo's usage; Hydra's is --hydra-help
    _train_parser().print_help()
    sys.exit(0)
  import hydra
  from hydra.core.hydra_config import HydraConfig

  argv = config_dir_override(argv)
  configs = prevalidate(argv)
  if '--multirun' not in argv and '-m' not in argv:  # a sweep's jobs join in their own process
    argv = _join_processes(configs[0], argv)
  # Hydra reports a run folder it cannot create with a traceback; an explicit one is made
  # (or refused in one line) here first. Its `${now:…}` tail is Hydra's to resolve.
  from mjxevo import runio

  run_dir = sweep_dir = None
  for a in argv:
    key, _, value = a.partition('=')
    if key in ('hydra.run.dir', 'hydra.sweep.dir') and value:
      static = value.strip('\'"').split('${')[0]
      target = static if '${' not in value else os.path.dirname(static)
      if target:
        try:
          runio.ensure_dir(Path(target))
        except runio.RunError as e:
          fail(str(e))
      if '${' not in value:
        run_dir, sweep_dir = (
          (Path(static), sweep_dir) if key == 'hydra.run.dir' else (run_dir, Path(static))
        )
  # Hydra rewrites RUN_DIR/.hydra/ (a sweep: SWEEP_DIR/multirun.yaml) before the run can
  # refuse (a resume with a changed config, a fresh run in a used folder); a refused run puts
  # back the record it replaced, which `mjxevo resume` replays.
  record = {}
  hydra_writes = 'hydra.output_subdir=null' not in argv
  if hydra_writes and run_dir is not None and (run_dir / '.hydra').is_dir():
    record = {p: p.read_bytes() for p in (run_dir / '.hydra').glob('*.yaml')}
  sweeping = '--multirun' in argv or '-m' in argv
  if sweeping and sweep_dir is not None and (sweep_dir / 'multirun.yaml').is_file():
    record[sweep_dir / 'multirun.yaml'] = (sweep_dir / 'multirun.yaml').read_bytes()

  # configs/hydra/launcher/ holds mjxevo's defaults for the submitit and Ray launchers under
  # the plugins' own names, so that `hydra/launcher=ray` gets them; Hydra 1.3 then checks
  # each file against the plugin's schema (a misspelt key is refused), which is what we
  # want, and prints a deprecation note about that matching, which is not for our users.
  import warnings

  warnings.filterwarnings(
    'ignore',
    message=r"\s*'hydra/launcher/\w+' is validated against "
    'ConfigStore schema',
  )

  @hydra.main(config_path=configs_dir(), config_name='config', version_base=None)
  def app(node):
    from mjxevo import loop

    # A log file on a full disk must not print a traceback per record.
    logging.raiseExceptions = False
    from mjxevo import distributed

    try:
      cfg = to_config(node)
      run_dir = Path(HydraConfig.get().runtime.output_dir)
      # A job that a launcher (submitit, Ray) started in a process of its own joins here.
      distributed.initialize(distributed.plan(cfg.run))
      return loop.run(cfg, run_dir)
    except _user_errors() as e:
      fail(str(e))

  flags, overrides = split_flags(argv)  # Hydra's parser takes no override after a flag
  sys.argv = ['mjxevo train', *overrides, *flags]
  try:
    app()
  except SystemExit as e:
    if record and e.code not in (0, None):
      for p, data in record.items():
        try:
          runio.atomic_write_bytes(p, data)
        except runio.RunError:
          pass
    raise


def _replayed(old: list[str], extra: list[str], drop: set[str]) -> list[str]:
  """``old`` overrides less those ``extra`` sets and ``drop``, then ``extra``."""

  def key(o):
    return o.split('=', 1)[0].lstrip('+~')

  replaced = {key(o) for o in extra} | drop
  return [o for o in old if key(o) not in replaced] + extra


def _quoted(path: Path, scheme: str = '') -> str:
  """``scheme`` + the absolute ``path``, quoted for Hydra's override grammar where needed."""
  path = str(path.resolve())
  if all(c.isalnum() or c in '/._-' for c in path):
    return scheme + path
  return "'" + (scheme + path).replace('\\', '\\\\').replace("'", "\\'") + "'"


def _overrides(path: Path) -> list[str]:
  import yaml

  try:
    old = yaml.safe_load(path.read_text())
  except (yaml.YAMLError, UnicodeDecodeError, OSError):
    old = None
  if not isinstance(old, list) or not all(isinstance(o, str) for o in old):
    fail(f'{path}: corrupt (expected a list of overrides)')
  return old


def _sweep(path: Path) -> tuple[list[str], list[str]]:
  """(Hydra's, the jobs') overrides of the sweep recorded in ``path`` (multirun.yaml)."""
  import yaml

  try:
    doc = yaml.safe_load(path.read_text())
    hydra_ov, task = (doc['hydra']['overrides'][k] for k in ('hydra', 'task'))
  except (yaml.YAMLError, UnicodeDecodeError, OSError, KeyError, TypeError):
    hydra_ov = task = None
  if not all(isinstance(x, list) and all(isinstance(o, str) for o in x) for x in (hydra_ov, task)):
    fail(f"{path}: corrupt (expected the sweep's overrides under hydra.overrides)")
  return hydra_ov, task


def _searchpath(run_dir: Path) -> list[str]:
  """The run's ``hydra.searchpath=…`` override (its user's config files: --config-dir), which
  Hydra records among its own in .hydra/hydra.yaml, not in overrides.yaml; [] if none."""
  import yaml

  try:
    doc = yaml.safe_load((run_dir / '.hydra' / 'hydra.yaml').read_text())
    given = doc['hydra']['overrides']['hydra']
  except (yaml.YAMLError, UnicodeDecodeError, OSError, KeyError, TypeError):
    return []
  return [o for o in given if isinstance(o, str) and o.startswith('hydra.searchpath=')][-1:]


def cmd_resume(argv: list[str]):
  """`mjxevo resume RUN_DIR [OVERRIDES...]`: continue a run from its newest checkpoint.

  The run's own overrides (Hydra's .hydra/overrides.yaml) are replayed, then OVERRIDES
  (e.g. `generations=1000` to extend a finished run); it is `mjxevo train <those>
  hydra.run.dir=RUN_DIR resume=true`. A sweep's folder (Hydra's multirun.yaml) replays the
  sweep, its launcher included, with resume=true: every job continues (hydra/launcher=
  batched: every batch). A run not launched by Hydra, or the root of a batch (batch.py)
  that was not, resumes from its config.json files, without overrides. A run of a batch is
  resumed only with its batch.
  """
  from mjxevo.usage import Parser

  example = 'mjxevo resume runs/flat-modular/20250101-120000 generations=1000'
  p = Parser(
    prog='mjxevo resume',
    usage='mjxevo resume RUN_DIR [OVERRIDES ...]',
    allow_abbrev=False,
    epilog=f'e.g. {example}',
    description='Continues a run (or a sweep, or a batch of runs) from its newest '
    'checkpoint with the overrides it was launched with, then OVERRIDES '
    '(e.g. generations=1000 to extend a finished run). A change that '
    'would change its results is refused.',
  )
  p.add_argument('run_dir', nargs='?', metavar='RUN_DIR', help='the run folder')
  p.add_argument('overrides', nargs='*', metavar='OVERRIDES', help='KEY=VALUE, as for train')
  args = p.parse_intermixed_args(argv)
  if args.run_dir is None or '=' in args.run_dir:
    fail(f'usage: mjxevo resume RUN_DIR [OVERRIDES...], e.g. {example}')
  run_dir, extra = Path(args.run_dir), args.overrides
  if not run_dir.is_dir():
    fail(f'{run_dir}: no such run folder')
  from mjxevo import loop, runio

  try:
    m = runio.read_run(run_dir)[1] if (run_dir / 'config.json').is_file() else None
  except _user_errors() as e:
    fail(str(e))
  if m is not None:  # before Hydra rewrites the run's record
    fail(
      f'{run_dir} is {m.describe()} trained together; resume the batch: '
      f'mjxevo resume {m.root_of(run_dir)}'
    )
  saved = run_dir / '.hydra' / 'overrides.yaml'
  if saved.is_file():
    return cmd_train(
      _replayed(_overrides(saved) + _searchpath(run_dir), extra, {'resume', 'hydra.run.dir'})
      + ['resume=true', f'hydra.run.dir={_quoted(run_dir)}']
    )
  sweep = run_dir / 'multirun.yaml'
  if sweep.is_file():
    hydra_ov, task = _sweep(sweep)
    hydra_ov = _replayed(hydra_ov, [], {'hydra.sweep.dir', 'hydra.mode'})
    return cmd_train(
      [
        '--multirun',
        *hydra_ov,
        *_replayed(task, extra, {'resume'}),
        'resume=true',
        f'hydra.sweep.dir={_quoted(run_dir)}',
      ]
    )
  try:
    if (run_dir / 'config.json').is_file():
      batches = [[run_dir]]
    else:
      batches = runio.batches_at(run_dir)
    if not batches:
      fail(f'{run_dir}: not a run folder (no config.json, no .hydra/overrides.yaml)')
    if extra:
      fail(
        f'{run_dir} was not launched by `mjxevo train` (no .hydra/overrides.yaml): resume '
        'it without overrides'
      )
    import dataclasses

    for dirs in batches:
      runs = [
        (c.replace(run=dataclasses.replace(c.run, resume=True)), d)
        for c, d in ((runio.read_config(d), d) for d in dirs)
      ]
      if len(runs) == 1:
        loop.run(*runs[0])
      else:
        loop.run_batch(runs, run_dir)
  except _user_errors() as e:
    fail(str(e))


def _print(result: dict, as_json: bool):
  if as_json:
    print(json.dumps(result))
    return
  label = f'{result["experiment"]} / {result["controller"]}'
  fit = result['fitness']
  if 'seeds' in result:
    for i, (s, saved, f, d) in enumerate(
      zip(result['seeds'], result['saved_fitness'], fit, result['diverged'])
    ):
      spread = ''
      if result.get('lanes', 1) > 1:
        spread = (
          f'; over {result["lanes"]} lanes {result["lane_fitness_min"][i]:.4f}–'
          f'{result["lane_fitness_max"][i]:.4f}, mean {result["lane_fitness_mean"][i]:.4f}'
        )
      print(
        f'{label} seed {s}: fitness {f:.4f} (saved {saved:.4f}{spread})'
        + (' DIVERGED' if d else '')
      )
  elif len(fit) == 1:
    print(f'{label}: fitness {fit[0]:.4f}' + (' DIVERGED' if result['diverged'][0] else ''))
  else:
    import numpy as np

    print(
      f'{label}: {len(fit)} genomes, fitness mean {np.mean(fit):.4f}, max {np.max(fit):.4f}, '
      f'{int(np.sum(result["diverged"]))} diverged'
    )


def _eval_parser():
  from mjxevo.analysis.commands import control_steps
  from mjxevo.usage import Parser

  p = Parser(
    prog='mjxevo eval',
    allow_abbrev=False,
    usage='mjxevo eval RUN_DIR [--json] [--record [--every K]]\n'
    '       mjxevo eval [OVERRIDES ...] [--json]',
    description="Re-evaluates a run's champions (each seed's, from RUN_DIR), or the "
    'controller that OVERRIDES configure (e.g. controller=hand), on the '
    'CPU or the accelerator; prints the fitness.',
  )
  p.add_argument(
    'args',
    nargs='*',
    metavar='RUN_DIR | OVERRIDES',
    help='a run folder, or KEY=VALUE overrides as for train',
  )
  p.add_argument('--json', action='store_true', help='one JSON object on stdout')
  p.add_argument(  # cmd_eval turns it into hydra.searchpath before parsing: listed for --help
    '-cd',
    '--config-dir',
    metavar='DIR',
    help='a folder of your own config files, e.g. DIR/robot/NAME.yaml for robot=NAME',
  )
  p.add_argument(
    '--record',
    action='store_true',
    help="also record each champion's episode (RUN_DIR/recordings/, what gait, "
    'render and report read)',
  )
  p.add_argument(
    '--every',
    nargs='?',
    const='',  # given bare: control_steps says what it wants
    type=control_steps,
    default=None,
    metavar='K',
    help='with --record: keep every K-th control step (default 1)',
  )
  return p


def cmd_eval(argv: list[str]):
  from mjxevo import evaluate
  from mjxevo.analysis import commands as analysis

  parsed = _eval_parser().parse_intermixed_args(config_dir_override(argv))
  as_json, record, args, every = parsed.json, parsed.record, parsed.args, parsed.every
  if every is not None and not record:
    fail('--every sets the sampling rate of --record; add --record')
  try:
    if args and '=' not in args[0]:
      if not Path(args[0]).is_dir():
        fail(f'{args[0]}: no such run folder')
      if len(args) > 1:
        fail('eval RUN_DIR takes no overrides; the run folder holds its config')
      if record:
        analysis.check_every(Path(args[0]), every)  # before the evaluation's compile
      result = evaluate.evaluate_run(Path(args[0]))
      if record:
        result['recordings'] = analysis.record_for_eval(Path(args[0]), every)
    else:
      if record:
        fail('--record saves the champions of a run folder: mjxevo eval RUN_DIR --record')
      result = evaluate.evaluate_config(compose(args))
  except _user_errors() as e:
    fail(str(e))
  _print(result, as_json)
  if record and not as_json:
    for path in result['recordings']:
      print(f'recorded {path}')


STUDY_DESCRIPTION = """\
Runs the paper's study (§4, Figure 6: every experiment × modular and non-modular × seeds,
plus the hand-designed baselines) in study.dir, breadth first, and stops at a checkpoint
within study.budget_s seconds; the same command continues it. study=figure6 (default) is
the paper's workload, study=toy a CPU-sized one. Other OVERRIDES (e.g. sim.linsolve=block4)
go to every job and are recorded with the study. Keys: mjxevo/study.py, StudyConfig."""


def _study_parser():
  import argparse

  from mjxevo.usage import Parser

  p = Parser(
    prog='mjxevo study',
    usage='mjxevo study [study=NAME] [study.KEY=VALUE ...] [OVERRIDES ...]',
    allow_abbrev=False,
    description=STUDY_DESCRIPTION,
    formatter_class=argparse.RawDescriptionHelpFormatter,
  )
  p.add_argument(
    'overrides',
    nargs='*',
    metavar='OVERRIDES',
    help="study=NAME, study.KEY=VALUE (the study's own), or KEY=VALUE for every job",
  )
  return p


def cmd_study(argv: list[str]):
  argv = _study_parser().parse_args(argv).overrides
  from hydra import compose as hydra_compose
  from hydra import initialize_config_dir
  from hydra.errors import HydraException
  from omegaconf import OmegaConf
  from omegaconf.errors import OmegaConfBaseException

  from mjxevo import study

  own = [a for a in argv if a.split('=', 1)[0].lstrip('+~').split('.')[0] == 'study']
  jobs_extra = [a for a in argv if a not in own]
  # A study's YAML holds only what differs from StudyConfig's defaults, so `study.KEY=V`
  # may name a key the YAML lacks: add or override it (study.from_dict refuses unknown keys).
  own = [f'++{a}' if a.startswith('study.') else a for a in own]
  try:
    with initialize_config_dir(config_dir=configs_dir(), version_base=None):
      node = hydra_compose('studies', overrides=own)
    raw = OmegaConf.to_container(node, resolve=True).get('study') or {}
  except (HydraException, OmegaConfBaseException) as e:
    fail(' '.join(str(e).split()).split(' Config search path')[0])
  try:
    s = study.from_dict({**raw, 'overrides': [*raw.get('overrides', []), *jobs_extra]})
  except _user_errors() as e:
    fail(str(e))
  jobs = {
    e: tuple(compose(study.job_overrides(s, e, c)) for c in study.CONTROLLERS)
    for e in s.experiments
  }
  hands = {e: compose(study.hand_overrides(s, e)) for e in s.experiments}
  import logging

  logging.raiseExceptions = False
  try:
    study.run(s, jobs, hands, Path(s.dir))
  except _user_errors() as e:
    fail(str(e))


# Commands of other topics live beside their code and are imported only when called.
COMMANDS = {
  'train': cmd_train,
  'resume': cmd_resume,
  'eval': cmd_eval,
  'gait': 'mjxevo.analysis.commands:cmd_gait',
  'render': 'mjxevo.analysis.commands:cmd_render',
  'report': 'mjxevo.analysis.commands:cmd_report',
  'study': cmd_study,
  'study-report': 'mjxevo.analysis.study_report:cmd_study_report',
  'bench': 'benchmarks.harness:cmd_bench',
}


def _resolve(cmd):
  if callable(cmd):
    return cmd
  import importlib

  module, func = cmd.split(':')
  return getattr(importlib.import_module(module), func)


def main(argv: list[str] | None = None):
  argv = sys.argv[1:] if argv is None else argv
  os.environ.setdefault('HYDRA_FULL_ERROR', '0')
  if argv[:1] == ['help'] and argv[1:2]:
    argv = [argv[1], '--help']  # `mjxevo help COMMAND`
  if not argv or argv[0] in ('-h', '--help', 'help'):
    print('usage:\n' + USAGE + '\n\n`mjxevo COMMAND --help` shows the usage of one command.')
    return
  name, rest = argv[0], argv[1:]
  if name not in COMMANDS:
    fail(f'unknown command {name!r}; commands: {", ".join(COMMANDS)}')
  _resolve(COMMANDS[name])(rest)


if __name__ == '__main__':
  main()
