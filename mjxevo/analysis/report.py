"""One folder that shows a set of runs: learning curves, every champion's gait, plots, videos.

    OUT/index.html          the report (also OUT/index.md, the same as Markdown)
    OUT/gaits.json          the gait table, for machines
    OUT/learning_curves.png Fig. 6: champion fitness, mean ± std over seeds, per controller
    OUT/angles/*.png        Fig. 4 / 8: leg angles of each champion (and the hand-designed gait)
    OUT/videos/*.mp4        the champions walking; *.html the same rollout in brax's 3D viewer

The paper's claims that a reader should be able to check here: modular controllers beat
non-modular and hand-designed ones (§4.2–4.5, Fig. 6), and produce named gaits (pronk, pace,
bound, trot; §4.2) and gait switches on bumps (§4.3, Fig. 8), where non-modular champions
have locked or uncoordinated legs (§4.2, §4.5).
"""

from __future__ import annotations

import html
import json
import math
import re
import sys
from pathlib import Path
from typing import NamedTuple, Sequence

from mjxevo import runio
from mjxevo.analysis import files, gait, plots, record

VIDEO_CHOICES = ('best', 'all', 'none')


class ChampionGait(NamedTuple):
  """A champion (or the hand-designed controller) with the gait of its recording."""

  run: str  # short run name (plots.run_names), or 'hand-designed'
  run_dir: str
  experiment: str
  controller: str
  generation: int
  seed: int
  fitness: float
  diverged: bool
  report: gait.GaitReport | None
  note: str  # why there is no report, or ''

  @property
  def label(self) -> str:
    return gait_label(self.report) if self.report else gait.IRREGULAR

  def summary(self) -> str:
    text = self.report.summary() if self.report else f'{gait.IRREGULAR} ({self.note})'
    return text + (' DIVERGED' if self.diverged else '')

  def to_dict(self) -> dict:
    d = self._asdict()
    d['report'] = self.report.to_dict() if self.report else None
    d['label'] = self.label
    d['fitness'] = self.fitness if math.isfinite(self.fitness) else None
    return d


# The columns of the report's table of runs, in REPORT.md and index.html alike.
RUN_COLUMNS = [
  'run',
  'path',
  'experiment',
  'controller',
  'strategy',
  'seeds',
  'generations',
  'episode (s)',
  'hand-designed fitness',
]


def gait_label(rep: gait.GaitReport) -> str:
  """The gait, or its sequence where it switches ('bound→trot', §4.3 Fig. 8).

  Over a whole series with a switch the phases fit no one pattern (gait.analyze says
  'irregular'); the sequence of the windows' gaits is what the paper reports.
  """
  if not rep.changes:
    return rep.label
  return '→'.join([rep.changes[0].from_label] + [c.to_label for c in rep.changes])


def analyze(rec: record.Recording, from_s: float = 0.0):
  """(GaitReport or None, note) of a recording from ``from_s`` seconds on (its times on the
  episode's clock); a leg too slow to analyse is not an error.

  gait.analyze refuses a series in which no leg completes two cycles, rightly for a short
  input; an evolved champion whose legs barely turn is a result (a 'crippled' gait, §4.2).
  A ``from_s`` past the start-up reads the gait the controller keeps (the study's census
  reads the second half, study_gaits.steady_gait).
  """
  if not from_s >= 0:
    raise ValueError(f'from_s must be a number of seconds, 0 or more; got {from_s!r}')
  i0 = int(round(from_s / rec.dt))  # the first sample read; times count from it
  angles = rec.angles[i0:]
  seconds = len(angles) * rec.dt
  try:
    return gait.offset(gait.analyze(angles, rec.dt, rec.leg_names), i0 * rec.dt), ''
  except gait.TooShort:
    return None, f'no leg completes {gait.MIN_CYCLES:g} cycles in {seconds:g} s'
  except ValueError as e:
    return None, str(e)


def gaits_of(
  recs: dict[int, record.Recording], name: str, run_dir: Path, from_s: float = 0.0
) -> list[ChampionGait]:
  """The gait of each recording (`analyze` from ``from_s`` seconds on)."""
  out = []
  for seed, rec in recs.items():
    rep, note = analyze(rec, from_s)
    out.append(
      ChampionGait(
        name,
        str(run_dir),
        rec.experiment,
        rec.controller,
        rec.generation,
        seed,
        rec.fitness,
        rec.diverged,
        rep,
        note,
      )
    )
  return out


def champion_gaits(
  run_dir: Path,
  name: str | None = None,
  seeds: Sequence[int] | None = None,
  every: int | None = None,
  progress: bool = True,
  from_s: float = 0.0,
) -> list[ChampionGait]:
  """The gait of each champion of a run from ``from_s`` seconds of its episode on, recording
  first what is missing or stale."""
  run_dir = Path(run_dir)
  recs = record.run_recordings(run_dir, seeds, every, progress)
  return gaits_of(recs, name or run_dir.name, run_dir, from_s)


def hand_designed(cfg, from_s: float = 0.0) -> tuple[ChampionGait, record.Recording]:
  """The hand-designed controller (§3.2) on a run's config: its fitness line and its gait
  (`analyze` from ``from_s`` seconds on)."""
  rec = record.record_config(record.hand_config(cfg))
  rep, note = analyze(rec, from_s)
  return ChampionGait(
    'hand-designed', '', cfg.experiment, 'hand', -1, -1, rec.fitness, rec.diverged, rep, note
  ), rec


def _angles_png(rec, champ, cfg, path: Path, title: str) -> None:
  """A champion's leg-angle plot (its recording ``rec``, gait report and note) at ``path``."""
  plots.leg_angles(
    rec.time,
    rec.angles,
    path,
    rec.leg_names,
    rec.joint_names,
    champ.report,
    title=title,
    wrap=_wraps(cfg),
    note=champ.note,
  )


def _wraps(cfg) -> bool:
  """Whether leg angles are drawn mod 2π: the table robot's hinge turns full circles (§3.1);
  the universal hip's joints are limited (§4.5)."""
  return cfg.robot.hip == 'hinge'


def _slug(name: str) -> str:
  return re.sub(r'[^A-Za-z0-9._-]+', '_', name).strip('_') or 'run'


def _fmt(x, digits=3) -> str:
  return '–' if x is None or not math.isfinite(x) else f'{x:.{digits}f}'


class _Entry(NamedTuple):
  champ: ChampionGait
  angles: str  # relative path of the leg-angle plot
  video: str  # relative path of the mp4, or ''
  viewer: str  # relative path of the HTML viewer page, or ''


def _warn(msg: str):
  print(f'mjxevo: warning: {msg}', file=sys.stderr)


def build(
  run_dirs: Sequence[Path],
  out: Path,
  hand: float | str | None = 'auto',
  videos: str = 'best',
  video_seconds: float | None = None,
  fps: float = 30,
  progress: bool = True,
  from_s: float = 0.0,
) -> Path:
  """Writes the report of `run_dirs` into folder `out`; returns the path of index.html.

  `hand`: 'auto' records the hand-designed controller on each experiment's config (one
  episode each) for the Fig. 6 line and a Fig. 4 plot; a number is used as its fitness for
  every experiment; None leaves it out. `videos`: 'best' (the best champion of each run),
  'all' or 'none'; if no OpenGL is available the videos are left out with a warning.
  `from_s`: every gait is read from that time of its episode on (`analyze`), past the
  start-up; the leg-angle plots still show the whole episode.
  """
  from mjxevo.analysis import render, viewer
  from mjxevo.progress import bar as progress_bar

  if videos not in VIDEO_CHOICES:
    raise ValueError(f'videos={videos!r}: allowed: {", ".join(VIDEO_CHOICES)}')
  run_dirs = [Path(d) for d in run_dirs]
  if not run_dirs:
    raise runio.RunError('no run folders given')
  configs = [runio.read_config(d) for d in run_dirs]  # fail early, before any work
  for d in run_dirs:
    runio.load_champions(d)
  names = plots.run_names(run_dirs)
  out = Path(out)
  for sub in ('angles', 'videos'):
    (out / sub).mkdir(parents=True, exist_ok=True)

  # Hand-designed controller, once per experiment (its config minus the network).
  hand_rows, hand_fit = [], {}
  if hand == 'auto':
    for cfg in configs:
      if cfg.experiment in hand_fit:
        continue  # the first run's config stands for its experiment
      champ, rec = hand_designed(cfg, from_s)
      hand_fit[cfg.experiment] = champ.fitness
      rel = f'angles/hand-{_slug(cfg.experiment)}.png'
      _angles_png(rec, champ, cfg, out / rel, f'hand-designed ({cfg.experiment})')
      hand_rows.append(_Entry(champ, rel, '', ''))
  elif hand is not None:
    hand_fit = {cfg.experiment: float(hand) for cfg in configs}

  plots.learning_curves(run_dirs, out / 'learning_curves.png', hand_fit or None, names)

  entries: list[_Entry] = []
  gl_note = ''
  for run_dir, name, cfg in zip(run_dirs, names, configs):
    recs = record.run_recordings(run_dir, progress=progress)
    champs = gaits_of(recs, name, run_dir, from_s)
    xml = (run_dir / 'model.xml').read_text()
    best = max(champs, key=lambda c: c.fitness).seed
    for c in progress_bar(champs, desc=f'plot {name}', unit='champion', enabled=progress):
      rec = recs[c.seed]
      stem = f'{_slug(name)}-seed{c.seed}'
      rel = f'angles/{stem}.png'
      title = f'{name} seed {c.seed} ({c.controller}, fitness {c.fitness:.2f})'
      _angles_png(rec, c, cfg, out / rel, title)
      video = view = ''
      if videos == 'all' or (videos == 'best' and c.seed == best):
        if not gl_note:
          try:
            render.render_recording(
              xml,
              rec,
              out / 'videos' / f'{stem}.mp4',
              fps,
              video_seconds,
              progress=progress,
              desc=f'render {stem}',
            )
            video = f'videos/{stem}.mp4'
          except render.GLUnavailable as e:  # the rest of the report is still worth having
            gl_note = str(e)
            _warn(f'videos left out: {gl_note}')
        viewer.save_page(
          out / 'videos' / f'{stem}.html',
          xml,
          rec,
          fps,
          video_seconds,
          title=f'{name} seed {c.seed}',
        )
        view = f'videos/{stem}.html'
      entries.append(_Entry(c, rel, video, view))

  table = [e.champ.to_dict() for e in hand_rows + entries]
  files.write_text(out / 'gaits.json', json.dumps(table, indent=1))
  meta = _runs_table(run_dirs, names, configs, hand_fit)
  read = _reading(from_s)
  files.write_text(out / 'index.md', _markdown(names, meta, hand_rows, entries, gl_note, read))
  files.write_text(out / 'index.html', _html(names, meta, hand_rows, entries, gl_note, read))
  return out / 'index.html'


def _runs_table(run_dirs, names, configs, hand_fit) -> list[dict]:
  rows = []
  for d, name, cfg in zip(run_dirs, names, configs):
    champs = runio.load_champions(d)
    rows.append(
      {
        'run': name,
        'path': str(d),
        'experiment': cfg.experiment,
        'controller': cfg.controller.kind,
        'strategy': cfg.evolution.strategy,
        'seeds': len(champs['seeds']),
        'generations': int(champs['generation']),
        'episode_s': cfg.sim.episode_s,
        'hand': hand_fit.get(cfg.experiment),
      }
    )
  return rows


_GAIT_HEAD = (
  'run',
  'seed',
  'controller',
  'fitness',
  'gait',
  'period (s)',
  'regularity',
  'gait changes',
  'locked legs',
)


def _gait_cells(c: ChampionGait) -> list[str]:
  r = c.report
  changes = '; '.join(
    f'{x.from_label}→{x.to_label} at {x.time:.1f} s' for x in (r.changes if r else ())
  )
  label = (
    c.label + (' (diverged)' if c.diverged else '') + (f' ({c.note})' if c.note and not r else '')
  )
  return [
    c.run,
    '–' if c.seed < 0 else str(c.seed),
    c.controller,
    _fmt(c.fitness),
    label,
    _fmt(r.period if r else None, 2),
    _fmt(r.regularity if r else None, 2),
    changes,
    ', '.join(r.locked) if r else '',
  ]


def _title(names) -> str:
  return f'mjxevo report: {", ".join(names)}'


def _run_cells(m: dict, path: str) -> list:
  """The cells of RUN_COLUMNS for one run's meta (``path`` as the page shows it)."""
  return [
    m['run'],
    path,
    m['experiment'],
    m['controller'],
    m['strategy'],
    m['seeds'],
    m['generations'],
    f'{m["episode_s"]:g}',
    _fmt(m['hand']),
  ]


def _md_row(cells) -> str:
  return '| ' + ' | '.join(str(c).replace('|', '\\|') for c in cells) + ' |'


def _reading(from_s: float) -> str:
  """What part of each episode the gait table reads."""
  if not from_s:
    return 'Gaits read over the whole episode.'
  return f'Gaits read from {from_s:g} s of each episode on, past the start-up.'


def _markdown(names, meta, hand_rows, entries, gl_note, reading='') -> str:
  lines = [
    f'# {_title(names)}',
    '',
    '## Runs',
    '',
    _md_row(RUN_COLUMNS),
    _md_row(['---'] * 9),
  ]
  for m in meta:
    lines.append(_md_row(_run_cells(m, f'`{m["path"]}`')))
  lines += [
    '',
    '## Learning curves (Fig. 6)',
    '',
    '![champion fitness per generation](learning_curves.png)',
    '',
    '## Gaits of the champions',
    '',
    reading,
    '',
    _md_row(_GAIT_HEAD),
    _md_row(['---'] * 9),
  ]
  lines += [_md_row(_gait_cells(e.champ)) for e in hand_rows + entries]
  lines += ['', '## Leg angles and videos (Fig. 4, 8)', '']
  if gl_note:
    lines += [f'Videos left out: {gl_note}', '']
  for e in hand_rows + entries:
    c = e.champ
    head = c.run if c.seed < 0 else f'{c.run} seed {c.seed}'
    lines += [
      f'### {head}',
      '',
      f'{c.summary()}; fitness {_fmt(c.fitness)}',
      '',
      f'![leg angles of {head}]({e.angles})',
      '',
    ]
    if e.video:
      lines += [f'<video controls muted loop width="640" src="{e.video}"></video>', '']
    if e.viewer:
      lines += [f'[interactive 3D view]({e.viewer})', '']
  return '\n'.join(lines)


_CSS = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:.25em .6em;
text-align:left}th{background:#f0f0f0}img{max-width:100%}video{display:block;margin:.5em 0}
code{font-size:90%}"""


def _html(names, meta, hand_rows, entries, gl_note, reading='') -> str:
  """The report as HTML that is also well-formed XML (void elements closed), for checking."""
  esc = lambda s: html.escape(str(s), quote=True)  # noqa: E731

  def table(head, rows):
    out = ['<table>', '<tr>' + ''.join(f'<th>{esc(h)}</th>' for h in head) + '</tr>']
    out += ['<tr>' + ''.join(f'<td>{esc(c)}</td>' for c in r) + '</tr>' for r in rows]
    return '\n'.join(out + ['</table>'])

  title = _title(names)
  parts = [
    '<!DOCTYPE html>',
    '<html lang="en">',
    '<head>',
    '<meta charset="utf-8"/>',
    f'<title>{esc(title)}</title>',
    f'<style>{_CSS}</style>',
    '</head>',
    '<body>',
    f'<h1>{esc(title)}</h1>',
    '<h2>Runs</h2>',
    table(RUN_COLUMNS, [_run_cells(m, m['path']) for m in meta]),
    '<h2>Learning curves (Fig. 6)</h2>',
    '<img src="learning_curves.png" alt="champion fitness per generation"/>',
    '<h2>Gaits of the champions</h2>',
    f'<p>{esc(reading)}</p>',
    table(_GAIT_HEAD, [_gait_cells(e.champ) for e in hand_rows + entries]),
    '<h2>Leg angles and videos (Fig. 4, 8)</h2>',
  ]
  if gl_note:
    parts.append(f'<p>Videos left out: {esc(gl_note)}</p>')
  for e in hand_rows + entries:
    c = e.champ
    head = c.run if c.seed < 0 else f'{c.run} seed {c.seed}'
    parts += [
      f'<h3>{esc(head)}</h3>',
      f'<p>{esc(c.summary())}; fitness {_fmt(c.fitness)}</p>',
      f'<img src="{esc(e.angles)}" alt="leg angles of {esc(head)}"/>',
    ]
    if e.video:
      parts.append(
        f'<video controls="controls" muted="muted" loop="loop" width="640" '
        f'src="{esc(e.video)}"></video>'
      )
    if e.viewer:
      parts.append(
        f'<p><a href="{esc(e.viewer)}">interactive 3D view</a> (brax viewer, '
        f'self-contained: works offline)</p>'
      )
  parts += ['</body>', '</html>', '']
  return '\n'.join(parts)
