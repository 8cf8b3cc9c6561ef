"""The `mjxevo` command. Hydra lives here and only here.

    mjxevo train [OVERRIDES...] [--multirun]     evolve (Hydra: configs/, run folder)
    mjxevo eval RUN_DIR [--json]                 re-evaluate a run's champions
    mjxevo eval [OVERRIDES...] [--json]          evaluate a configured controller (hand)

A user's mistake ends with one line on stderr and exit status 2, never a traceback.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

USAGE = __doc__.split('\n\n')[1]
EXIT_USER = 2


def configs_dir() -> str:
  """The repository's configs/ in a checkout (editable install), else the packaged copy."""
  here = Path(__file__).resolve().parent
  repo = here.parent / 'configs'
  if (repo / 'config.yaml').is_file():
    return str(repo)
  return str(here / 'configs')


def fail(msg: str) -> 'NoReturn':  # noqa: F821
  print(f'mjxevo: error: {msg}', file=sys.stderr)
  sys.exit(EXIT_USER)


def _user_errors():
  from mjxevo.config import ConfigError
  from mjxevo.runio import RunError
  return (ConfigError, RunError)


def to_config(cfg_node):
  """OmegaConf (from Hydra) → validated frozen Config; nothing of OmegaConf goes further."""
  from omegaconf import OmegaConf
  from mjxevo import config
  return config.from_dict(OmegaConf.to_container(cfg_node, resolve=True))


def compose(overrides: list[str]):
  """Hydra's compose API, for commands that take overrides but are not Hydra apps."""
  from hydra import compose as hydra_compose, initialize_config_dir
  from hydra.errors import HydraException
  from omegaconf.errors import OmegaConfBaseException
  try:
    with initialize_config_dir(config_dir=configs_dir(), version_base=None):
      return to_config(hydra_compose('config', overrides=overrides))
  except (HydraException, OmegaConfBaseException) as e:
    fail(' '.join(str(e).split()).split(' Config search path')[0])
  except _user_errors() as e:
    fail(str(e))


def prevalidate(argv: list[str]):
  """Composes and validates every job of a (multi)run before Hydra launches any.

  Hydra's own errors (an unknown group option, a key not in the config) would otherwise
  print several lines and exit 1; and a sweep's bad value would surface only when its job
  starts. Each combination of swept values is composed here, at most `limit` of them.
  """
  import itertools
  from hydra.core.override_parser.overrides_parser import OverridesParser
  from hydra.errors import HydraException
  flags = [a for a in argv if a.startswith('-')]
  overrides = [a for a in argv if not a.startswith('-')]
  keep = [o for o in overrides if not o.startswith('hydra.') and not o.startswith('hydra/')]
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
  for combo in itertools.islice(itertools.product(*choices), 64):
    compose(list(combo))


def cmd_train(argv: list[str]):
  import hydra
  from hydra.core.hydra_config import HydraConfig

  prevalidate(argv)

  @hydra.main(config_path=configs_dir(), config_name='config', version_base=None)
  def app(node):
    from mjxevo import loop
    try:
      cfg = to_config(node)
      run_dir = Path(HydraConfig.get().runtime.output_dir)
      return loop.run(cfg, run_dir)
    except _user_errors() as e:
      fail(str(e))

  sys.argv = ['mjxevo train', *argv]
  app()


def _print(result: dict, as_json: bool):
  if as_json:
    print(json.dumps(result))
    return
  label = f"{result['experiment']} / {result['controller']}"
  fit = result['fitness']
  if 'seeds' in result:
    for s, saved, f, d in zip(result['seeds'], result['saved_fitness'], fit, result['diverged']):
      print(f'{label} seed {s}: fitness {f:.4f} (saved {saved:.4f})' + (' DIVERGED' if d else ''))
  elif len(fit) == 1:
    print(f'{label}: fitness {fit[0]:.4f}' + (' DIVERGED' if result['diverged'][0] else ''))
  else:
    import numpy as np
    print(f'{label}: {len(fit)} genomes, fitness mean {np.mean(fit):.4f}, max {np.max(fit):.4f}, '
          f'{int(np.sum(result["diverged"]))} diverged')


def cmd_eval(argv: list[str]):
  from mjxevo import evaluate
  as_json = '--json' in argv
  args = [a for a in argv if a != '--json']
  try:
    if args and '=' not in args[0]:
      if not Path(args[0]).is_dir():
        fail(f'{args[0]}: no such run folder')
      if len(args) > 1:
        fail('eval RUN_DIR takes no overrides; the run folder holds its config')
      result = evaluate.evaluate_run(Path(args[0]))
    else:
      result = evaluate.evaluate_config(compose(args))
  except _user_errors() as e:
    fail(str(e))
  _print(result, as_json)


# Commands of other topics live beside their code and are imported only when called.
COMMANDS = {
    'train': cmd_train,
    'eval': cmd_eval,
    'gait': 'mjxevo.analysis.commands:cmd_gait',
    'render': 'mjxevo.analysis.commands:cmd_render',
    'report': 'mjxevo.analysis.commands:cmd_report',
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
  if not argv or argv[0] in ('-h', '--help', 'help'):
    print('usage:\n' + USAGE)
    return
  name, rest = argv[0], argv[1:]
  if name not in COMMANDS:
    fail(f'unknown command {name!r}; commands: {", ".join(COMMANDS)}')
  _resolve(COMMANDS[name])(rest)


if __name__ == '__main__':
  main()
