"""The study report: Figure 6, the claims table, the gait census, the gait switch, the jobs.

    mjxevo study-report STUDY_DIR --out DIR

writes, from a study folder of `mjxevo study` (read by study_data, judged by study_claims),
without simulating anything:

    DIR/REPORT.md         the report as Markdown
    DIR/index.html        the same page: one file plus the PNGs beside it, no JS, no CDN
    DIR/claims.json       the claims' numbers and verdicts, the tables below, for machines
    DIR/figure6.png       Fig. 6 (a)-(d) in the paper's layout
    DIR/gaps.png          the modular lead and its p at every robust generation (section 2)
    DIR/census.png        the gait census as bars (section 4)
    DIR/switch_<exp>.png  leg angles of the clearest gait switch at the first wall (Fig. 8)

Sections: 1 Figure 6; 2 robust against saved fitness, and the gaps at every robust generation;
3 the claims of §4 and §5 with their verdicts; 4 the gait census; 5 gait switching on the bumps
(§4.3); 6 jobs and pieces; 7 what was checked (the study folder's checks.md). The numbers come
from study_data, study_stats, study_claims and study_verdicts (and study_gaits), the tables
and the page's blocks from study_tables, the figures from study_figures; this module writes
the sections and the files (sections 6 and 7, where the numbers come from and what was
checked: study_provenance). A user's mistake (no such folder, not a study folder, a corrupt
file) is one line, exit 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mjxevo import runio
from mjxevo.analysis import files, gait, study_provenance
from mjxevo.analysis import study_claims as sc
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_verdicts as sv
from mjxevo.analysis.study_claims import NAME, fmt, pfmt
from mjxevo.analysis.study_figures import census_figure, figure6, gaps_figure, switch_figure
from mjxevo.analysis.study_tables import Doc, census_table, gap_table, jobs_table, robust_table

PAPER_GAITS = {  # what §4 says the champions' gaits are, for the census
  'flat': 'modular: pronk, pace, bound, trot; non-modular: one or two legs of limited '
  'mobility (§4.2)',
  'bumps': 'modular: switch to a more favourable gait at the bumps, e.g. bound→trot (§4.3)',
  'hexapod': 'modular: longitudinal wave, same-row legs in phase or half a period apart (§4.4)',
  'universal': 'modular: regular trot; non-modular: severely crippled, joints locked (§4.5)',
}


def _share(k: int, n: int) -> str:
  return f'{k}/{n} ({k / n:.0%})' if n else '–'


def _dt(study) -> str:
  if 'dt' in study.spec:
    return str(study.spec['dt'])
  dts = {c.get('sim', {}).get('dt') for c in study.configs.values()} - {None}
  return ', '.join(map(str, sorted(dts))) or '?'


def _status(study, jobs) -> str:
  short = [j for j in jobs if j['reached'] < j['planned']]
  if not short:
    return f'Complete: every job reached generation {study.spec["generations"]}.'
  got = ', '.join(
    f'{j["experiment"]}/{NAME.get(j["controller"], j["controller"])} {j["reached"]}' for j in jobs
  )
  return (
    f'INCOMPLETE: generations reached of {study.spec["generations"]} planned: {got}. '
    'Claims at generations not reached are marked not measured.'
  )


def _claim_rows(claims, milestones):
  rows = []
  for c in claims:
    if 'hand' in c['cells']:
      cell = c['cells']['hand']
      cells = [f'{cell["verdict"]}: {cell["text"]}'] + ['(hand-designed: no generations)'] * (
        len(milestones) - 1
      )
    else:
      cells = [f'{x["verdict"]}: {x["text"]}' for x in (c['cells'][str(g)] for g in milestones)]
    verdict = c['verdict']
    if c['judged_at'] and 'hand' not in c['cells']:
      at = c['judged_at']  # several: a claim "through all generations", judged over them all
      verdict += f' at {at[0]}' if len(at) == 1 else f' over {", ".join(map(str, at))}'
      verdict += '' if c['complete'] else ' (provisional: not every milestone measured)'
    rows.append([c['id'], c['section'], c['statement'], c['rule_name'], *cells, verdict])
  return rows


def build_doc(study: sd.Study, claims, out: Path) -> tuple[Doc, dict]:
  """The page and the machine-readable data; writes the figures into `out`."""
  spec = study.spec
  jobs = jobs_table(study)
  doc = Doc(
    f'Reproduction of Valsalam & Miikkulainen (GECCO 2008): study '
    f'{spec.get("name", study.root.name)}'
  )
  counts = {v: sum(c['verdict'] == v for c in claims) for v in sc.VERDICTS}
  doc.p(
    f'{len(spec["experiments"])} experiments ({", ".join(spec["experiments"])}) × '
    f'{", ".join(NAME.get(c, c) for c in spec["controllers"])} × {len(spec["seeds"])} '
    f'seeds, {spec["generations"]} generations, population {spec.get("population", "?")}, '
    f'{spec.get("episode_s", "?")} s episodes at dt {_dt(study)} s; robust '
    f're-evaluation on {spec.get("robust_starts", "?")} starts perturbed by '
    f'{spec.get("robust_eps", "?")}. {_status(study, jobs)}'
  )
  doc.p(
    'Verdicts: '
    + '; '.join(
      f'{v} {n} ({", ".join(c["id"] for c in claims if c["verdict"] == v)})'
      for v, n in counts.items()
      if n
    )
    + '. Every claim is judged on the robust figure (per champion, the median over its '
    'starts), never on the saved score.'
  )

  sections = (
    _figure6_section(doc, study, out),
    _robust_section(doc, study),
    _gaps_block(doc, study, out),
    _claims_section(doc, study, claims),
    _census_section(doc, study, out),
    _switch_section(doc, study, out),
    study_provenance.jobs_section(doc, study, jobs),
    study_provenance.checks_section(doc, study, claims),
  )
  keys = (
    'figure6',
    'robust_vs_saved',
    'gaps',
    'claims',
    'census',
    'switching',
    'pieces',
    'checks',
  )
  data = {
    'study': spec.get('name'),
    'spec': spec,
    'rules': sc.RULES,
    'alpha': sc.ALPHA,
    'jobs': jobs,
    **dict(zip(keys, sections)),
  }
  return doc, data


def _figure6_section(doc: Doc, study: sd.Study, out: Path):
  """Section 1: Fig. 6 (a)-(d)."""
  doc.section('figure6', '1. Figure 6')
  fig6 = figure6(study, out / 'figure6.png')
  doc.img(
    fig6.name,
    'Champion fitness against generations completed, mean ± std over seeds: '
    "lines and bands are the saved scores (metrics.jsonl 'champion', the lucky lane); "
    "markers are the robust figures (mean over seeds of each champion's median over "
    "its perturbed starts, ± std); black: the hand-designed controller's median over "
    'its starts, its interquartile range shaded.',
  )
  return fig6.name


def _job_cells(r: dict) -> list:
  """A table row's first cells: the experiment, the controller's name, the generation."""
  return [
    r['experiment'],
    NAME.get(r['controller'], r['controller']),
    r['generation'] if r['generation'] is not None else '–',
  ]


def _robust_section(doc: Doc, study: sd.Study):
  """Section 2: saved scores against the robust figures."""
  doc.section('robust', '2. Robust against saved fitness')
  rt = robust_table(study)
  doc.table(
    [
      'experiment',
      'controller',
      'generation',
      'seeds (hand: starts)',
      'saved, mean',
      'robust: mean of medians',
      'robust: median of medians',
      'median IQR',
      'diverged starts',
    ],
    [
      [
        *_job_cells(r),
        r['seeds'],
        fmt(r['saved_mean']),
        fmt(r['robust_mean']),
        fmt(r['robust_median']),
        fmt(r['iqr_median']),
        f'{r["diverged_share"]:.0%}',
      ]
      for r in rt
    ],
  )
  return rt


def _gaps_block(doc: Doc, study: sd.Study, out: Path):
  """Section 2, continued: gap_table, drawn and tabled."""
  gt = gap_table(study)
  if not gt:
    return gt
  doc.p(
    'Modular against non-modular and against the hand-designed controller at every robust '
    'generation (medians over seeds of the per-champion robust medians, m; p two-sided, as the '
    "rule 'greater' of section 3 computes it, the medians giving the direction). Between "
    'the milestones this is a description: the claims are judged at the milestones alone.'
  )
  path = gaps_figure(gt, out / 'gaps.png', sc.ALPHA)
  doc.img(
    path.name,
    'The modular lead at every robust generation: the ratio of the medians over seeds of '
    "the per-champion robust medians (left) and the two-sided Mann–Whitney U's p between "
    f'the seeds (right; dashed: p = {sc.ALPHA:g}); filled markers at the milestones, where '
    'the claims are judged; the table below gives the numbers.',
  )
  doc.table(
    [
      'experiment',
      'generation',
      'modular',
      'non-modular',
      'ratio',
      'p (MWU)',
      'hand-designed',
      'modular vs hand: p (signed rank)',
    ],
    [
      [
        r['experiment'],
        f'{r["generation"]} (milestone)' if r['milestone'] else r['generation'],
        fmt(r['modular']),
        fmt(r['nonmodular']),
        fmt(r['ratio']),
        pfmt(r['p']),
        '–' if r['hand'] is None else fmt(r['hand']),
        '–' if r['p_hand'] is None else pfmt(r['p_hand']),
      ]
      for r in gt
    ],
  )
  return gt


def _claims_section(doc: Doc, study: sd.Study, claims: list):
  """Section 3: the claims table and its rules."""
  doc.section('claims', '3. The claims of §4 and §5')
  milestones = [int(g) for g in study.spec['milestones']]
  doc.table(
    ['#', '§', 'the paper says', 'rule', *[f'generation {g}' for g in milestones], 'verdict'],
    _claim_rows(claims, milestones),
  )
  doc.p(
    "Numbers are medians over seeds of the per-champion robust medians (m); the hand's "
    'are over its starts; p: two-sided, the test the rule names. The rules, applied by '
    'code (mjxevo/analysis/study_claims.py), never by hand:'
  )
  doc.bullets([f'{k}: {v}' for k, v in sc.RULES.items()])
  return claims


def _census_section(doc: Doc, study: sd.Study, out: Path):
  """Section 4: the gait census against what the paper says, as a figure and a table."""
  doc.section('census', '4. Gait census')
  ct = census_table(study)
  if any(r['n'] for r in ct):
    path = census_figure(ct, out / 'census.png')
    doc.img(
      path.name,
      "Share of each experiment's champions in each gait of the table below (locked legs "
      'beside the bar)',
    )
  present = [k for k in sg.CENSUS_ORDER if any(r['gaits'].get(k) for r in ct)] or ['irregular']
  doc.table(
    [
      'experiment',
      'controller',
      'generation',
      *present,
      'locked leg',
      'fixed joint',
      'crippled',
      'not analysed',
      'the paper says',
    ],
    [
      [
        *_job_cells(r),
        *[_share(r['gaits'].get(k, 0), r['n']) for k in present],
        _share(r['locked_leg'], r['n']),
        _share(r['fixed_joint'], r['n']),
        _share(r['crippled'], r['n']),
        f'{r["unanalysed"]} ({"; ".join(r["notes"])})' if r['unanalysed'] else '0',
        PAPER_GAITS.get(r['experiment'], '') if r['controller'] == 'modular' else '',
      ]
      for r in ct
    ],
  )
  doc.p(
    "From gait.analyze on each champion's unperturbed start (start 0) from "
    f'{sg.CENSUS_FROM:.0%} of its episode on (its steady state: every leg starts alike, so a '
    'replicated module starts in step, a pronk, and takes seconds to settle; on the bumps '
    'this part holds the walls, and section 5 reads the change at the first) at the last '
    'robust generation that keeps its recording (robust files keep it at the milestones and '
    'the last generation; joint 0, the longitudinal angle). switch: a sequence of named gaits '
    '(e.g. bound→trot) within that part; locked leg: a leg that oscillates neither over it '
    'nor in any window; fixed joint: a joint whose range over that part is below '
    f'{math.degrees(gait.MIN_AMPLITUDE):.1f}° (gait.MIN_AMPLITUDE); crippled: irregular or a '
    'locked leg (claim 8b); not analysed: a recording with NaN or too few samples, left out '
    'of the shares.'
  )
  return ct


def _read(label, window) -> str:
  """A gait the wall rule read, with its window: 'trot (14.0–19.0 s)'."""
  return '–' if label is None else f'{label} ({window[0]:.1f}–{window[1]:.1f} s)'


def _switch_section(doc: Doc, study: sd.Study, out: Path):
  """Section 5: each champion at the first wall, and the clearest switch."""
  doc.section('switch', '5. Gait switching on the bumps (§4.3, Figure 8)')
  switch_data = {
    e: sw for e in sd.paper_order(study.spec['experiments']) if (sw := sd.last_switching(study, e))
  }
  if not switch_data:
    doc.p('not measured: no bumps experiment with a robust recording in this study.')
  for e, sw in switch_data.items():
    cs = study.spec['controllers']
    n = {c: sum(r['controller'] == c for r in sw['rows']) for c in cs}
    seen = {c: sc.seen_at_wall(sw, c) for c in cs}
    doc.p(
      f'{e}, generation {sw["generation"]}: '
      + '; '.join(
        f'{sw["switches"][c]} of the {seen[c]} {NAME.get(c, c)} champions seen at the first '
        f'wall (of {n[c]}) switch between named gaits there'
        for c in cs
      )
      + f'. Rule: {sc.RULES["wall"]} '
      f'(bump_first {sw["bump_first"]:g} m, threshold {sw["threshold"]:.2f} m).'
    )
    rob = study.robust[e][sw['generation']]
    doc.table(
      [
        'controller',
        'seed',
        'robust median',
        'reaches the wall at',
        'gait before (its window)',
        'gait after (its window)',
        'at the wall',
      ],
      [
        [
          NAME.get(r['controller'], r['controller']),
          r['seed'],
          fmt(float(np.median(rob['fitness'][r['index']]))),
          '–' if r['t_wall'] is None else f'{r["t_wall"]:.1f} s',
          _read(r['before'], r['before_window']),
          _read(r['after'], r['after_window']),
          r['status'],
        ]
        for r in sw['rows']
      ],
    )
    path, caption = switch_figure(study, sw, out / f'switch_{e}.png')
    doc.img(path.name, caption)
  return switch_data


def _plain(x):
  """JSON-ready: numpy scalars and arrays to Python, NaN and inf to None, tuples to lists."""
  if isinstance(x, dict):
    return {str(k): _plain(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_plain(v) for v in x]
  if isinstance(x, np.ndarray):
    return _plain(x.tolist())
  if isinstance(x, (np.bool_, bool)):
    return bool(x)
  if isinstance(x, (np.integer, int)):
    return int(x)
  if isinstance(x, (np.floating, float)):
    return float(x) if math.isfinite(x) else None
  return x


def build(study_dir: Path, out: Path) -> Path:
  """Writes the report of the study folder `study_dir` into `out`; returns index.html."""
  out = Path(out)
  if out.exists() and not out.is_dir():
    raise sd.StudyError(f'--out {out}: is a file, not a folder')
  return write_report(sd.load_study(Path(study_dir)), out)


def write_report(study: sd.Study, out: Path) -> Path:
  """The report of a study read by study_data.load_study, into folder `out`."""
  out = Path(out)
  claims = sv.evaluate_claims(study)
  out.mkdir(parents=True, exist_ok=True)
  doc, data = build_doc(study, claims, out)
  files.write_text(out / 'claims.json', json.dumps(_plain(data), indent=1, ensure_ascii=False))
  files.write_text(out / 'REPORT.md', doc.markdown())
  return files.write_text(out / 'index.html', doc.page())


def cmd_study_report(argv: list[str]):
  """`mjxevo study-report STUDY_DIR --out DIR`: the report; prints the path of index.html."""
  from mjxevo.usage import Parser as _Parser  # the CLI's one-line errors, exit 2
  from mjxevo.usage import fail as _fail

  p = _Parser(
    prog='mjxevo study-report',
    description='Figure 6, the claims table with verdicts, the gait census and '
    'the gait switch of a `mjxevo study` folder (REPORT.md, index.html).',
  )
  p.add_argument('study_dir', metavar='STUDY_DIR', help='the folder `mjxevo study` wrote')
  p.add_argument(
    '--out',
    type=Path,
    required=True,
    metavar='DIR',
    help='where REPORT.md, index.html, claims.json and the PNGs go',
  )
  args = p.parse_args(argv)
  try:
    index = build(Path(args.study_dir), args.out)
  except runio.RunError as e:  # StudyError, and a corrupt file read through runio
    _fail(str(e))
  print(index)


if __name__ == '__main__':  # python -m mjxevo.analysis.study_report STUDY_DIR --out DIR
  import sys

  cmd_study_report(sys.argv[1:])
