"""The analysis commands of `mjxevo` (wired lazily in mjxevo.cli.COMMANDS).

    mjxevo gait RUN_DIR... [--seed S] [--every K] [--json]
    mjxevo render RUN_DIR [--seed S] [--out PATH] [--seconds T] [--fps F] [--no-html]
    mjxevo report RUN_DIR... --out DIR [--hand FITNESS | --no-hand] [--videos best|all|none]
                  [--video-seconds T] [--fps F]
    mjxevo eval RUN_DIR --record [--every K]     (parsed in mjxevo.cli; --every's type here)

Each records the champions first where no recording (RUN_DIR/recordings/) of the current
champions exists. `Parser` is the argparse of every subcommand: `--help` prints its usage
and exits 0; a user's mistake ends with one line `mjxevo: error: ...` and exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from mjxevo.usage import Parser
from mjxevo.usage import fail as _fail
from mjxevo.usage import user_errors as _user_errors


def _positive_int(text: str) -> int:
  try:
    value = int(text)
  except ValueError:
    raise argparse.ArgumentTypeError(f'{text!r}: expected a positive integer') from None
  if value < 1:
    raise argparse.ArgumentTypeError(f'{text!r}: expected a positive integer')
  return value


def _finite_float(text: str, expected: str, ok) -> float:
  """`text` as a finite float for which ``ok(value)`` holds, or argparse's one-line error
  that says what was ``expected``."""
  try:
    value = float(text)
  except ValueError:
    value = math.nan
  if not (math.isfinite(value) and ok(value)):
    raise argparse.ArgumentTypeError(f'{text!r}: expected {expected}')
  return value


def _positive_float(text: str) -> float:
  return _finite_float(text, 'a positive number', lambda v: v > 0)


def _seconds(text: str) -> float:
  """A time in the episode (an argparse type): a finite number of seconds, 0 or more."""
  return _finite_float(text, 'a number of seconds, 0 or more', lambda v: v >= 0)


def _run_dir(text: str) -> Path:
  path = Path(text)
  if not path.is_dir():
    _fail(f'{text}: no such run folder')
  return path


def _run_dirs(texts: list[str]) -> list[Path]:
  """RUN_DIR arguments; a batch's root folder (a sweep's, controller=pair's) stands for its
  runs (batch.py)."""
  from mjxevo import runio

  try:
    return runio.run_folders([_run_dir(t) for t in texts])
  except runio.RunError as e:  # a run of a batch that cannot be read
    _fail(str(e))


def check_every(run_dir: Path, every: int | None) -> int | None:
  """`--every` checked against the run's episode length (RunError without a config)."""
  if every is None:
    return None
  from mjxevo import runio

  steps = runio.read_config(run_dir).sim.steps
  if every > steps:
    _fail(f"--every {every}: more than the episode's {steps} control steps")
  return every


def _from_option(p: argparse.ArgumentParser):
  """`--from SECONDS` of gait and report."""
  p.add_argument(
    '--from',
    dest='from_s',
    type=_seconds,
    default=0.0,
    metavar='SECONDS',
    help='read the gaits from this time of the episode on, past the start-up (default 0: '
    "the whole episode; the study's census reads the second half)",
  )


def check_from(run_dir: Path, from_s: float) -> None:
  """`--from` checked against the run's episode length (RunError without a config)."""
  from mjxevo import runio

  episode_s = runio.read_config(run_dir).sim.episode_s
  if from_s >= episode_s:
    _fail(f'--from {from_s:g}: the episode of {run_dir} lasts {episode_s:g} s')


# ------------------------------------------------------------------------------------ eval


def control_steps(text: str) -> int:
  """`mjxevo eval`'s `--every K` (an argparse type; ``''`` where given bare): a positive
  number of control steps, or the one-line mistake that says what it wants."""
  if not text:
    raise argparse.ArgumentTypeError('expected a number of control steps, e.g. --every 2')
  return _positive_int(text)


def record_for_eval(run_dir: Path, every: int | None) -> list[str]:
  """`mjxevo eval RUN_DIR --record`: records every champion; the paths, by seed."""
  from mjxevo.analysis import record

  every = check_every(Path(run_dir), every) or 1
  recs = record.record_run(Path(run_dir), every)
  return [str(record.path_for(run_dir, s)) for s in recs]


# ------------------------------------------------------------------------------------ gait


def cmd_gait(argv: list[str]):
  p = Parser(prog='mjxevo gait', description="Gait summary of each run's champions.")
  p.add_argument('run_dirs', nargs='+', metavar='RUN_DIR')
  p.add_argument('--seed', type=int, action='append', help='only this seed (repeatable)')
  p.add_argument(
    '--every',
    type=_positive_int,
    default=None,
    help='sampling rate (control steps) for champions that must be recorded',
  )
  _from_option(p)
  p.add_argument('--json', action='store_true', help='one JSON list on stdout')
  args = p.parse_args(argv)
  from mjxevo.analysis import plots, report

  run_dirs = _run_dirs(args.run_dirs)
  try:
    for run_dir in run_dirs:  # every run's options before any is recorded
      check_from(run_dir, args.from_s)
    everies = [check_every(run_dir, args.every) for run_dir in run_dirs]
    rows = []
    for run_dir, name, every in zip(run_dirs, plots.run_names(run_dirs), everies):
      rows += report.champion_gaits(run_dir, name, args.seed, every, from_s=args.from_s)
  except _user_errors() as e:
    _fail(str(e))
  if args.json:
    print(json.dumps([r.to_dict() for r in rows]))
    return
  since = f', from {args.from_s:g} s' if args.from_s else ''
  current = None
  for r in rows:
    if r.run_dir != current:
      current = r.run_dir
      print(f'{r.run} ({r.experiment} / {r.controller}, generation {r.generation}{since})')
    print(f'  seed {r.seed}: fitness {r.fitness:.4f}  {r.summary()}')


# ---------------------------------------------------------------------------------- render


def _video_options(p: argparse.ArgumentParser, seconds: str, help: str):
  """A video's length (``seconds``, the flag's name) and frame rate, for render and report."""
  p.add_argument(seconds, type=_positive_float, default=None, help=help)
  p.add_argument('--fps', type=_positive_float, default=30.0)


def cmd_render(argv: list[str]):
  p = Parser(
    prog='mjxevo render', description="mp4 and interactive 3D page of a champion's episode."
  )
  p.add_argument('run_dir', metavar='RUN_DIR')
  p.add_argument('--seed', type=int, default=None, help='default: the best champion')
  p.add_argument(
    '--out',
    type=Path,
    default=None,
    help='mp4 path (default RUN_DIR/videos/seed{S}.mp4); the page goes beside it',
  )
  _video_options(p, '--seconds', 'render the first T seconds (default: the whole episode)')
  p.add_argument('--no-html', action='store_true', help='skip the 3D viewer page')
  args = p.parse_args(argv)
  from mjxevo.analysis import render

  render.setup_gl()  # before anything imports mujoco
  from mjxevo import runio
  from mjxevo.analysis import record, viewer

  run_dir = _run_dir(args.run_dir)
  try:
    champs = runio.load_champions(run_dir)
    seed = args.seed
    if seed is None:
      seed = int(champs['seeds'][int(champs['fitness'].argmax())])
    rec = record.run_recordings(run_dir, [seed])[seed]
    out = args.out or run_dir / 'videos' / f'seed{seed}.mp4'
    if out.suffix.lower() != '.mp4':
      _fail(f'--out {out}: expected a path ending in .mp4')
    xml = (run_dir / 'model.xml').read_text()
    render.render_recording(xml, rec, out, args.fps, args.seconds, desc=f'render seed {seed}')
    print(out)
    if not args.no_html:
      page = viewer.save_page(
        out.with_suffix('.html'),
        xml,
        rec,
        args.fps,
        args.seconds,
        title=f'{run_dir.name} seed {seed}',
      )
      print(page)
  except _user_errors() as e:
    _fail(str(e))


# ---------------------------------------------------------------------------------- report


def cmd_report(argv: list[str]):
  from mjxevo.analysis.report import VIDEO_CHOICES

  p = Parser(
    prog='mjxevo report', description='One folder (index.html, index.md) showing a set of runs.'
  )
  p.add_argument('run_dirs', nargs='+', metavar='RUN_DIR')
  p.add_argument('--out', type=Path, required=True, metavar='DIR')
  hand = p.add_mutually_exclusive_group()
  hand.add_argument(
    '--hand',
    type=float,
    default=None,
    metavar='FITNESS',
    help="hand-designed fitness line (default: evaluate it on each experiment's config)",
  )
  hand.add_argument('--no-hand', action='store_true', help='no hand-designed line')
  p.add_argument(
    '--videos',
    choices=VIDEO_CHOICES,
    default='best',
    help='champions to film: best of each run (default), all, none',
  )
  _video_options(p, '--video-seconds', 'length of each video (default: the whole episode)')
  _from_option(p)
  args = p.parse_args(argv)
  from mjxevo.analysis import render

  render.setup_gl()
  from mjxevo.analysis import report

  run_dirs = _run_dirs(args.run_dirs)
  hand_arg = None if args.no_hand else ('auto' if args.hand is None else args.hand)
  try:
    for run_dir in run_dirs:
      check_from(run_dir, args.from_s)
    index = report.build(
      run_dirs,
      args.out,
      hand_arg,
      args.videos,
      args.video_seconds,
      args.fps,
      from_s=args.from_s,
    )
  except _user_errors() as e:
    _fail(str(e))
  print(index)


if __name__ == '__main__':  # python -m mjxevo.analysis.commands gait RUN_DIR
  {'gait': cmd_gait, 'render': cmd_render, 'report': cmd_report}[sys.argv[1]](sys.argv[2:])
