"""The paper's claims (§4, §5) as the study judges them: each claim's words, the rule of
study_claims it is judged by, and its verdict over the study's milestones.

A claim is tested at every milestone (study.json 'milestones'; claim 7, on the
hand-designed controller alone, once) by its cell, a function of study_claims that applies
its rule; overall turns the cells into one verdict: 'through all generations' claims must
hold at every measured milestone, the others are judged at the latest measured one.
evaluate_claims gives the rows that the report's claims table and claims.json are made of.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

from mjxevo.analysis.study_claims import (
  RULES,
  TYPICAL,
  approx,
  four_times,
  gait_share,
  greater,
  slightly_above,
  stall,
  switch_claim,
  typical,
  widens,
)
from mjxevo.analysis.study_data import Study

WAVES = ('wave', 'wave-antiphase', 'wave-reverse', 'wave-antiphase-reverse')


class Claim(NamedTuple):
  """One of the paper's claims: where it is made, on which experiments, its words, the
  key of RULES it is judged by, its cell at one generation and how its cells are judged."""

  id: str
  section: str
  experiments: tuple[str, ...]
  statement: str  # the paper's words
  rule: str  # a key of RULES
  cell: Callable  # (study, generation) -> Cell
  judge: str = 'last'  # 'all': through all generations; 'last': at the latest measured; 'once'


CLAIMS = (
  Claim(
    '1',
    '§4.2',
    ('flat',),
    'The modular networks performed significantly better than '
    'the non-modular networks through all generations (Fig. 6a).',
    'greater',
    lambda s, g: greater(s, 'flat', g),
    'all',
  ),
  Claim(
    '2',
    '§4.2',
    ('flat',),
    'The modular controllers have higher fitness than the hand-designed controller (Fig. 6a).',
    'greater',
    lambda s, g: greater(s, 'flat', g, 'modular', 'hand'),
  ),
  Claim(
    '3a',
    '§4.3',
    ('bumps',),
    'The modular controllers have a clear advantage over non-modular ... controllers (Fig. 6b).',
    'greater',
    lambda s, g: greater(s, 'bumps', g),
  ),
  Claim(
    '3b',
    '§4.3',
    ('bumps',),
    '... and hand-designed controllers (Fig. 6b).',
    'greater',
    lambda s, g: greater(s, 'bumps', g, 'modular', 'hand'),
  ),
  Claim(
    '4b',
    '§4.3, §5',
    ('flat', 'bumps'),
    'The performance gap between modular controllers and hand-designed controllers increases '
    'significantly when obstacles are added (Fig. 6b; §5: particularly on an obstacle terrain).',
    'widens',
    lambda s, g: widens(s, g, 'bumps', 'hand'),
  ),
  Claim(
    '4c',
    '§4.4, §5',
    ('flat', 'hexapod'),
    'The modular controllers outperform the non-modular ones with a wider performance gap '
    'than in the quadruped case (Fig. 6c; §5: the gap widens with the number of legs).',
    'widens',
    lambda s, g: widens(s, g, 'hexapod'),
  ),
  Claim(
    '4d',
    '§4.5, §5',
    ('flat', 'universal'),
    'The performance gap between modular and non-modular evolution has widened '
    "significantly (Fig. 6d; §5: with the legs' angular degrees of freedom).",
    'widens',
    lambda s, g: widens(s, g, 'universal'),
  ),
  Claim(
    '5',
    '§4.4',
    ('hexapod',),
    'The non-modular controllers perform at the same level as the hand-designed controllers.',
    'approx',
    lambda s, g: approx(s, 'hexapod', g),
  ),
  Claim(
    '6',
    '§4.5, §5',
    ('universal',),
    'Modular evolution performs better than non-modular evolution with two-axis hips (Fig. 6d; '
    '§5: better fitness in all the experiments).',
    'greater',
    lambda s, g: greater(s, 'universal', g),
  ),
  Claim(
    '6a',
    '§4.5',
    ('universal',),
    'Modular evolution now performs nearly four times better than non-modular evolution.',
    'four times',
    lambda s, g: four_times(s, 'universal', g),
  ),
  Claim(
    '6b',
    '§4.5',
    ('universal',),
    '... and slightly better than the hand-designed controller.',
    'slightly above',
    lambda s, g: slightly_above(s, 'universal', g),
  ),
  Claim(
    '7',
    '§4.3',
    ('bumps',),
    'The hand-designed controller is unable to get past the first or second bump.',
    'stall',
    lambda s, g: stall(s),
    'once',
  ),
  Claim(
    '8a',
    '§4.2, §5',
    (),
    'Modular networks produce regular and symmetric gaits '
    '(pronk, pace, bound, trot) ... similar to those found in nature.',
    'named',
    lambda s, g: gait_share(s, g, 'named', 'modular', 'nonmodular'),
  ),
  Claim(
    '8b',
    '§4.2, §4.5',
    (),
    'Non-modular networks typically produce asymmetric gaits '
    'in which one or two legs have limited mobility (crippled).',
    'named',
    lambda s, g: gait_share(s, g, 'crippled', 'nonmodular', 'modular', TYPICAL),
  ),
  Claim(
    '9a',
    '§4.4',
    ('hexapod',),
    'The modular controllers now outperform the non-modular ... controllers (Fig. 6c).',
    'greater',
    lambda s, g: greater(s, 'hexapod', g),
  ),
  Claim(
    '9b',
    '§4.4',
    ('hexapod',),
    '... and hand-designed controllers (Fig. 6c).',
    'greater',
    lambda s, g: greater(s, 'hexapod', g, 'modular', 'hand'),
  ),
  Claim(
    '10',
    '§4.4',
    ('hexapod',),
    'The modular controllers typically produce a '
    'longitudinal wave with same-row legs in phase or half a period out of phase.',
    'typically',
    lambda s, g: typical(s, 'hexapod', g, WAVES),
  ),
  Claim(
    '11',
    '§4.5',
    ('universal',),
    'The modular controllers typically produce regular trot gaits.',
    'typically',
    lambda s, g: typical(s, 'universal', g, ('trot',)),
  ),
  Claim(
    '12',
    '§4.3, Fig. 8',
    ('bumps',),
    'Evolution often discovers controllers that change '
    'to a more favorable gait when bumps are encountered (bound to trot).',
    'often',
    lambda s, g: switch_claim(s, g),
  ),
)


def overall(claim: Claim, cells: dict) -> tuple[str, list]:
  """The claim's verdict from its cells, and the generations it was judged at."""
  measured = {g: c for g, c in cells.items() if c.verdict != 'not measured'}
  if not measured:
    return 'not measured', []
  if claim.judge == 'all':
    vs = [c.verdict for c in measured.values()]
    v = (
      'reversed'
      if 'reversed' in vs
      else 'reproduced'
      if set(vs) == {'reproduced'}
      else 'not reproduced'
    )
    return v, sorted(measured)
  last = max(measured)
  return measured[last].verdict, [last]


def evaluate_claims(study: Study) -> list[dict]:
  """Every claim at every milestone, and its verdict (RULES); ``complete`` where every
  milestone is measured, in every experiment of the study for the pooled gait claims."""
  out = []
  milestones = [int(g) for g in study.spec['milestones']]
  for claim in CLAIMS:
    if claim.judge == 'once':
      cells = {0: claim.cell(study, 0)}
    else:
      cells = {g: claim.cell(study, g) for g in milestones}
    verdict, at = overall(claim, cells)
    out.append(
      {
        'id': claim.id,
        'section': claim.section,
        'experiments': claim.experiments,
        'statement': claim.statement,
        'rule_name': claim.rule,
        'rule': RULES[claim.rule],
        'verdict': verdict,
        'judged_at': at,
        'complete': bool(at)
        and all(
          c.verdict != 'not measured' and not c.values.get('missing') for c in cells.values()
        ),
        'cells': {
          ('hand' if claim.judge == 'once' else str(g)): c._asdict() for g, c in cells.items()
        },
      }
    )
  return out
