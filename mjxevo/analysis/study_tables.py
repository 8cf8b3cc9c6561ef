"""The study report's tables as data, one dict a row (claims.json keeps them as they are), and
the document they are written into: Markdown and one self-contained HTML page (no JS, no CDN)
rendered from the same blocks.
"""

from __future__ import annotations

import html

import numpy as np

from mjxevo.analysis import study_claims as sc
from mjxevo.analysis import study_data as sd
from mjxevo.analysis import study_gaits as sg
from mjxevo.analysis import study_stats as ss

# ------------------------------------------------------------------------------ tables


def robust_table(study: sd.Study) -> list[dict]:
  """Section 2: saved score against robust figures, per experiment × controller × generation."""
  out = []
  for e in sd.paper_order(study.spec['experiments']):
    for g in sorted(study.robust.get(e, {})):
      for c in study.spec['controllers']:
        ch = ss.champions(study.robust[e][g], c)
        if ch.median.size:
          out.append(
            {
              'experiment': e,
              'controller': c,
              'generation': g,
              'seeds': int(ch.median.size),
              'saved_mean': float(np.mean(ch.saved)),
              'robust_mean': float(np.mean(ch.median)),
              'robust_median': float(np.median(ch.median)),
              'iqr_median': float(np.median(ch.iqr)),
              'diverged_share': float(np.mean(ch.diverged)),
            }
          )
    h = study.hand.get(e)
    if h is not None:
      f = np.asarray(h['fitness'], float)
      q25, q50, q75 = np.percentile(f, [25, 50, 75])
      out.append(
        {
          'experiment': e,
          'controller': 'hand',
          'generation': None,
          'seeds': int(f.size),
          'saved_mean': None,
          'robust_mean': float(f.mean()),
          'robust_median': float(q50),
          'iqr_median': float(q75 - q25),
          'diverged_share': float(np.mean(h['diverged'])),
        }
      )
  return out


def gap_table(study: sd.Study) -> list[dict]:
  """Section 2, its second table: at every robust generation, the modular median against the
  non-modular's (RULES['greater']: two-sided MWU) and against the hand's (signed rank), as
  claims 1, 2, 3a, 3b, 6, 9a and 9b compare them. Descriptive between the milestones: a claim
  is judged at the milestones alone (section 3), chosen before the data."""
  out = []
  for e in sd.paper_order(study.spec['experiments']):
    for g in sorted(study.robust.get(e, {})):
      m = sc.greater(study, e, g)
      if m.p is None:  # a controller without robust numbers there
        continue
      h = sc.greater(study, e, g, 'modular', 'hand')
      out.append(
        {
          'experiment': e,
          'generation': g,
          'milestone': g in study.spec['milestones'],
          'modular': m.values['modular'],
          'nonmodular': m.values['nonmodular'],
          'ratio': ss.ratio(m.values['modular'], m.values['nonmodular']),
          'p': m.p,
          'hand': h.values.get('hand'),
          'p_hand': h.p,
        }
      )
  return out


def census_table(study: sd.Study) -> list[dict]:
  """Section 4: gaits of the champions at each experiment's last robust generation with a
  recording (sd.last_recorded), and of the hand-designed controller's start 0."""
  out = []
  for e in sd.paper_order(study.spec['experiments']):
    g = sd.last_recorded(study, e)
    if g is not None:
      rows = sd.study_gaits(study, e, g)
      for c in study.spec['controllers']:
        out.append(
          {
            'experiment': e,
            'controller': c,
            'generation': g,
            **sg.census([r for r in rows if r.controller == c]),
          }
        )
    h = study.hand.get(e)
    if h is not None:
      r = sg.steady_gait(
        h['angles'][0], float(h['dt_record']), [str(n) for n in h['leg_names']], 'hand'
      )
      out.append({'experiment': e, 'controller': 'hand', 'generation': None, **sg.census([r])})
  return out


def jobs_table(study: sd.Study) -> list[dict]:
  """Section 6: how far each job got; its seconds summed over the pieces (both runs of a
  job are one batch and train in one program, so they share the experiment's seconds)."""
  out = []
  for e in study.spec['experiments']:
    runs = [j for p in study.pieces for j in p.get('jobs', []) if j.get('experiment') == e]
    seconds = sum(float(j.get('seconds') or 0) for j in runs)
    for c in study.spec['controllers']:
      out.append(
        {
          'experiment': e,
          'controller': c,
          'reached': sd.reached(study, e, c),
          'planned': int(study.spec['generations']),
          'seeds': int(study.champion[e, c].shape[0]),
          'robust': sorted(study.robust.get(e, {})),
          'seconds': seconds,
          'pieces': len(runs),
        }
      )
  return out


# ------------------------------------------------------------------------- the document


def _table_md(head, rows) -> list[str]:
  esc = lambda x: str(x).replace('|', '\\|').replace('\n', ' ')  # noqa: E731
  lines = ['| ' + ' | '.join(map(esc, head)) + ' |', '|' + '---|' * len(head)]
  return lines + ['| ' + ' | '.join(map(esc, r)) + ' |' for r in rows] + ['']


def _td(x) -> str:
  text = str(x)
  verdict = next((v for v in sc.VERDICTS if text.startswith(v)), None)
  cls = f' class="v-{verdict.replace(" ", "-")}"' if verdict else ''
  return f'<td{cls}>{html.escape(text)}</td>'


def _table_html(head, rows) -> str:
  th = ''.join(f'<th>{html.escape(str(h))}</th>' for h in head)
  body = ''.join('<tr>' + ''.join(map(_td, r)) + '</tr>' for r in rows)
  return f'<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>'


CSS = """body{font-family:sans-serif;max-width:1150px;margin:1em auto;color:#222;line-height:1.4}
table{border-collapse:collapse;margin:.6em 0;font-size:13px}td,th{border:1px solid #bbb;
padding:3px 6px;vertical-align:top}th{background:#eee}img{max-width:100%;border:1px solid #ddd}
.v-reproduced{background:#d7f5d7}.v-reversed{background:#f8d0d0}.v-not-reproduced{background:
#fbeec8}.v-not-measured{background:#eee;color:#777}section{margin-bottom:2em}"""


class Doc:
  """Blocks rendered both as Markdown and as HTML (sections become <section id=...>)."""

  def __init__(self, title: str):
    self.title, self.md, self.html = title, [f'# {title}', ''], []

  def section(self, sid: str, title: str):
    if self.html:
      self.html.append('</section>')
    self.md += [f'## {title}', '']
    self.html.append(f'<section id="{sid}"><h2>{html.escape(title)}</h2>')

  def p(self, text: str):
    self.md += [text, '']
    self.html.append(f'<p>{html.escape(text)}</p>')

  def bullets(self, items):
    self.md += [f'- {x}' for x in items] + ['']
    self.html.append('<ul>' + ''.join(f'<li>{html.escape(x)}</li>' for x in items) + '</ul>')

  def h3(self, title: str):
    self.md += [f'### {title}', '']
    self.html.append(f'<h3>{html.escape(title)}</h3>')

  def table(self, head, rows):
    self.md += _table_md(head, rows)
    self.html.append(_table_html(head, rows))

  def img(self, src: str, caption: str):
    self.md += [f'![{caption}]({src})', '', f'*{caption}*', '']
    self.html.append(
      f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}">'
      f'<figcaption>{html.escape(caption)}</figcaption></figure>'
    )

  def markdown(self) -> str:
    return '\n'.join(self.md)

  def page(self) -> str:
    body = '\n'.join(self.html + (['</section>'] if self.html else []))
    return (
      f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>'
      f'{html.escape(self.title)}</title><style>{CSS}</style></head><body><h1>'
      f'{html.escape(self.title)}</h1>\n{body}\n</body></html>\n'
    )
