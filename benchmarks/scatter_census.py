"""Where the MJX step's scatters come from: a census of the lowered program by source line.

    python -m benchmarks.scatter_census [OVERRIDES...] [--robots 8] [--compiled]

Issue 21: a float scatter-add is the one reduction a GPU runs with atomic adds, whose order
is not fixed, so a program holding one need not give the same bits twice. This lowers one
compiled evaluation (``mjx_rollout.evaluate``, the training workload without selection) on
the current backend, reads every ``stablehlo.scatter`` of the lowered text with its combiner
(add, mul, or an overwrite), element type and source chain (MLIR ``loc`` records), and
prints them grouped by source line, float adds first. ``--compiled`` also counts the
scatters left in the backend's optimised HLO (the CPU's passes turn most into other ops;
a GPU's passes differ, so the lowered census is the one that holds on every backend).

:func:`scatters` is what tests/test_determinism.py asserts on: the lowered step of
``sim.deterministic=true`` holds no float add-scatter.
"""

from __future__ import annotations

import argparse
import collections
import re
from typing import NamedTuple


class Scatter(NamedTuple):
  combiner: str  # 'add', 'mul', 'max', 'min', 'set' (overwrite) or the op's name
  dtype: str  # element type of the result, e.g. 'f32', 'i32', 'i1'
  shape: str  # the result's tensor type, e.g. '8x4x6xf32'
  where: tuple[str, ...]  # 'file.py:line function' frames, innermost first (from the locs)

  @property
  def float_add(self) -> bool:
    return self.combiner == 'add' and self.dtype.startswith(('f', 'bf'))


_LOC = re.compile(r'^#(loc\d+) = loc\((.*)\)\s*$')
_FILE = re.compile(r'^"([^"]+)":(\d+):\d+')
_CALLSITE = re.compile(r'^callsite\((#loc\d+|.+?) at (#loc\d+|.+)\)$')
_NAMED = re.compile(r'^"([^"]*)"\((#loc\d+)\)$')


def _frames(locs: dict[str, str], ref: str, depth: int = 0) -> list[str]:
  """'file.py:line' frames of the loc ``ref`` ('#locN' or an inline loc body)."""
  if depth > 200:
    return []
  body = locs.get(ref[1:], '') if ref.startswith('#loc') else ref
  if m := _FILE.match(body):
    return [f'{m.group(1).rsplit("/", 1)[-1]}:{m.group(2)}']
  if m := _CALLSITE.match(body):
    return _frames(locs, m.group(1), depth + 1) + _frames(locs, m.group(2), depth + 1)
  if m := _NAMED.match(body):
    return _frames(locs, m.group(2), depth + 1)
  if body.startswith('fused['):
    inner = re.findall(r'#loc\d+', body)
    return _frames(locs, inner[0], depth + 1) if inner else []
  return []


def scatters(lowered_text: str) -> list[Scatter]:
  """Every scatter of a lowered module's text (``jax.jit(f).lower(...).as_text(
  debug_info=True)``; without debug info ``where`` is empty)."""
  lines = lowered_text.splitlines()
  locs = {m.group(1): m.group(2) for line in lines if (m := _LOC.match(line))}
  out, i = [], 0
  while i < len(lines):
    if '"stablehlo.scatter"(' not in lines[i]:
      i += 1
      continue
    j, body = i + 1, []
    while j < len(lines) and not lines[j].lstrip().startswith('})'):
      body.append(lines[j])
      j += 1
    end = lines[j] if j < len(lines) else ''
    ops = [m.group(1) for b in body if (m := re.search(r'= stablehlo\.(\w+)', b))]
    combiner = {'add': 'add', 'multiply': 'mul', 'maximum': 'max', 'minimum': 'min'}.get(
      ops[-1] if ops else '', ops[-1] if ops else 'set'
    )
    result = re.search(r'-> tensor<([^>]*)>', end)
    shape = result.group(1) if result else '?'
    dtype = shape.rsplit('x', 1)[-1]
    ref = re.search(r'loc\((#loc\d+)\)\s*$', end)
    where = tuple(_frames(locs, ref.group(1))) if ref else ()
    out.append(Scatter(combiner, dtype, shape, where))
    i = j + 1
  return out


def _source_names(frames: tuple[str, ...], depth: int) -> str:
  """The first ``depth`` frames outside jax itself, each with its source line's text."""
  keep = [f for f in frames if not re.match(r'(api|pjit|traceback_util|linear_util)\.py', f)]
  return ' <- '.join(keep[:depth]) or '?'


def census(found: list[Scatter], depth: int = 3) -> list[tuple[int, Scatter, str]]:
  """(count, an example, its source chain) per distinct (combiner, dtype, source chain),
  float adds first, then by count."""
  groups = collections.Counter()
  example = {}
  for s in found:
    key = (s.combiner, s.dtype, _source_names(s.where, depth))
    groups[key] += 1
    example.setdefault(key, s)
  rows = [(n, example[k], k[2]) for k, n in groups.items()]
  return sorted(rows, key=lambda r: (not r[1].float_add, -r[0], r[2]))


def lower_evaluate(overrides: list[str], robots: int = 8):
  """The lowered evaluation (``jax.jit(...).lower``) of ``robots`` random genomes for the
  composed config, and the Experiment it was built from."""
  import jax

  from mjxevo import cli, train
  from mjxevo.sim import mjx_rollout

  cfg = cli.compose(overrides)
  exp = train.make_experiment(cfg)
  g = exp.controller.init(jax.random.PRNGKey(0), robots)
  return jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g)).lower(g), exp


def main(argv=None):
  p = argparse.ArgumentParser(prog='python -m benchmarks.scatter_census')
  p.add_argument('overrides', nargs='*')
  p.add_argument('--robots', type=int, default=8)
  p.add_argument('--depth', type=int, default=3, help='source frames shown per row')
  p.add_argument('--compiled', action='store_true', help="also count the optimised HLO's")
  a = p.parse_args(argv)
  overrides = ['sim.episode_s=0.03', *a.overrides]
  lowered, exp = lower_evaluate(overrides, a.robots)
  found = scatters(lowered.as_text(debug_info=True))
  fl = sum(s.float_add for s in found)
  print(f'{len(found)} scatters lowered ({fl} float add-scatters); overrides: {overrides}')
  for n, s, where in census(found, a.depth):
    print(f'{n:3d}  {s.combiner:4} {s.dtype:4} {s.shape:16} {where}')
  if a.compiled:
    text = lowered.compile().as_text()
    ops = re.findall(r'= (\w+)\[[^\]]*\][^ ]* scatter\(', text)
    print(f'{len(ops)} scatters in the compiled HLO:', collections.Counter(ops))


if __name__ == '__main__':
  main()
