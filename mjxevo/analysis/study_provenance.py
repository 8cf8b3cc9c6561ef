"""Where a study report's numbers come from, and what was checked behind them: section 6
(each job's reach, each piece's device, software, revision and host) and section 7 (the
study folder's hand-written checks.md, held to the verdicts). study_report writes them.
"""

from __future__ import annotations

import re

from mjxevo.analysis import study_data as sd
from mjxevo.analysis.study_claims import NAME, fmt
from mjxevo.analysis.study_tables import Doc

CHECKS = 'checks.md'  # the study folder's hand-written account of what was checked
CHECKED = re.compile(r'^### .*\(([0-9a-z, ]+)\)[ \t]*$', re.M)  # a heading's claim ids


def checks_section(doc: Doc, study: sd.Study, claims: list) -> str | None:
  """Section 7, where the study folder has CHECKS: what its developers checked to rule out
  a bug behind the claims that do not reproduce. Written by hand, not from the numbers, so
  the section says so; its blocks (split at blank lines) are paragraphs, '- ' bullet lists
  and '### ' headings, copied into REPORT.md as written and escaped in the page. A heading
  names the claims it covers in parentheses at its end ('### Gaits (8a, 10)'); the section
  ends by listing the claims not reproduced or reversed that no heading names, so that the
  hand-written text cannot silently fall behind the verdicts. Returns the text, or None
  without the file."""
  path = study.root / CHECKS
  if not path.is_file():
    return None
  text = path.read_text(encoding='utf-8').replace('\r\n', '\n')
  doc.section('checks', '7. What was checked')
  doc.p(
    f'Written by hand ({CHECKS} in the study folder), not computed from the numbers: what '
    'was checked to rule out a bug where a claim does not reproduce.'
  )
  for block in filter(None, (b.strip() for b in re.split(r'\n[ \t]*\n', text))):
    lines = [ln.strip() for ln in block.splitlines()]
    if lines[0].startswith('### '):
      doc.h3(lines[0][4:])
      lines = lines[1:]
    if lines and lines[0].startswith('- '):
      items = []
      for ln in lines:
        if ln.startswith('- '):
          items.append(ln[2:])
        else:  # a bullet's continuation line
          items[-1] += ' ' + ln
      doc.bullets(items)
    elif lines:
      doc.p(' '.join(lines))
  named = {i.strip() for ids in CHECKED.findall(text) for i in ids.split(',')}
  open_ids = [c['id'] for c in claims if c['verdict'] in ('not reproduced', 'reversed')]
  missing = [i for i in open_ids if i not in named]
  doc.p(
    f'Claims not reproduced or reversed in this report that no heading above names: '
    f'{", ".join(missing)}.'
    if missing
    else 'Every claim not reproduced or reversed in this report is named in a heading above.'
  )
  return text


def jobs_section(doc: Doc, study: sd.Study, jobs: list):
  """Section 6: how far each job got; each piece's device, software, revision."""
  doc.section('jobs', '6. Jobs and pieces')
  doc.table(
    [
      'experiment',
      'controller',
      'generations reached',
      'planned',
      'seeds',
      'robust generations',
      'pieces',
      'job seconds (pair)',
    ],
    [
      [
        j['experiment'],
        NAME.get(j['controller'], j['controller']),
        j['reached'],
        j['planned'],
        j['seeds'],
        ', '.join(map(str, j['robust'])) or '–',
        j['pieces'],
        fmt(j['seconds'], 0),
      ]
      for j in jobs
    ],
  )
  total = sum(float(p.get('wall_s') or 0) for p in study.pieces)
  devices = sorted({str(p.get('device', '?')) for p in study.pieces})
  doc.p(
    f'{len(study.pieces)} pieces, {total:.0f} s of wall-clock in all, on '
    f'{", ".join(devices) or "–"}.'
  )
  doc.table(
    [
      'piece',
      'started (UTC)',
      'ended',
      'wall s',
      'budget s',
      'device',
      'jax / mujoco / mjx',
      'revision',
      'host (CPU)',
      'jobs',
      'stopped',
    ],
    [_piece_row(i, p) for i, p in enumerate(study.pieces)],
  )
  if not study.pieces:
    doc.p('No pieces.jsonl: the study has not run yet.')
  return study.pieces


def _piece_row(i: int, p: dict) -> list:
  return [
    i + 1,
    p.get('started') or '–',
    p.get('ended') or '– (running or killed)',
    fmt(p.get('wall_s'), 0),
    fmt(p.get('budget_s'), 0),
    f'{p.get("device", "?")} ({p.get("backend", "?")})',
    f'{p.get("jax", "?")} / {p.get("mujoco", "?")} / {p.get("mujoco_mjx", "?")}',
    str(p.get('revision', 'unknown'))[:12],
    p.get('host', '?') + (f' ({p["cpu"]})' if p.get('cpu') else ''),
    '; '.join(_job_text(j) for j in p.get('jobs', [])),
    p.get('stopped', '?'),
  ]


def _job_text(j: dict) -> str:
  robust = f', robust {j["robust"]}' if j.get('robust') else ''
  return (
    f'{j.get("experiment", "?")} {j.get("from", "?")}→{j.get("to", "?")} '
    f'({fmt(j.get("seconds"), 0)} s, compile {fmt(j.get("compile_s"), 0)} s{robust})'
  )
