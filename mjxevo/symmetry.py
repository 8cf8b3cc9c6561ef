"""Coupled cell systems as data (§2.2, eq. 1, Figure 2; §3.4, §4.4).

A system has cells, typed arrows and an assignment of cells to legs. Arrow type k gives,
for every cell i, the cell whose state is argument k+2 of F in ``ẋ_i = F(x_i, …)``; the
first argument is always the cell itself. From that one table the package derives each
module's input permutation (§3.4), the symmetry group (permutations of cells preserving
every arrow type) and the gaits its phase shifts allow (Table 1).

Permutations are tuples ``g`` with ``g[i]`` the image of cell i (0-based; the paper numbers
cells from 1, so its ρ = (1 2)(3 4) is ``(1, 0, 3, 2)`` here). A phase is a fraction of the
period, with the convention of the hand-designed controller and the gait analysis: cell i
follows ``x_i(t) = X(t + φ_i·T)``, so a larger phase is ahead in time.

Everything here is plain numpy at trace time: permutations are static data baked into
the compiled network, never traced values. The module knows nothing of the application's
config: :func:`from_config` reads any object shaped as :class:`SystemSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Iterable, Protocol, Sequence

import numpy as np

from mjxevo.errors import ConfigError

Perm = tuple[int, ...]
PHASE_TOL = 1e-6  # phases are exact fractions in the table; this only absorbs float input


@dataclass(frozen=True)
class CellSystem:
  name: str
  cells: tuple[str, ...]
  arrow_types: tuple[str, ...]
  source: np.ndarray  # (n_cells, n_types) int: source cell of each arrow into each cell
  legs: tuple[str, ...]  # leg controlled by each cell
  patterns: tuple[tuple[str, tuple[float, ...]], ...] = ()

  @property
  def n_cells(self) -> int:
    return len(self.cells)

  def input_permutation(self) -> np.ndarray:
    """(n_cells, 1 + n_types): row i lists the cells read by cell i's module, in F's order.

    §3.4: the modules are copies of the first with their inputs permuted so that the
    network is the system of eq. (1); the argument positions are the arrow types.
    """
    return np.concatenate([np.arange(self.n_cells)[:, None], self.source], axis=1)

  def arrow_map(self, arrow_type: str) -> Perm:
    """The map i ↦ source of arrow ``arrow_type`` into i (a permutation in Figure 2)."""
    k = self.arrow_types.index(arrow_type)
    return tuple(int(v) for v in self.source[:, k])

  def is_symmetry(self, g: Sequence[int]) -> bool:
    """γ preserves every arrow type: γ(source_k(i)) = source_k(γ(i)) for all i, k (§2.2)."""
    g = np.asarray(g)
    return bool(np.array_equal(g[self.source], self.source[g]))

  def symmetry_group(self) -> list[Perm]:
    """All cell permutations preserving every arrow type, sorted, identity first.

    Backtracking with propagation: once γ(i) is chosen, γ(source_k(i)) = source_k(γ(i))
    fixes γ on every cell reachable from i along arrows, so a connected system has at
    most n candidates (one per choice of γ(0)) instead of n! — 12-leg robots stay cheap.
    """
    n = self.n_cells
    src = self.source.tolist()
    out: list[Perm] = []

    def propagate(g: list[int]) -> bool:
      used = {v for v in g if v >= 0}
      stack = [i for i in range(n) if g[i] >= 0]
      while stack:
        i = stack.pop()
        for a, b in zip(src[i], src[g[i]]):
          if g[a] < 0:
            if b in used:
              return False
            g[a] = b
            used.add(b)
            stack.append(a)
          elif g[a] != b:
            return False
      return True

    def search(g: list[int]):
      if -1 not in g:
        out.append(tuple(g))
        return
      u = g.index(-1)
      for v in sorted(set(range(n)) - set(g)):
        h = list(g)
        h[u] = v
        if propagate(h):
          search(h)

    search([-1] * n)
    return sorted(out, key=lambda g: (g != tuple(range(n)), g))

  def generators(self) -> tuple[tuple[str, Perm], ...]:
    """Named generators of the symmetry group, for the phase-shift table (Table 1).

    The arrow types whose own map is a symmetry come first (quadruped: 'lateral' is ρ,
    'longitudinal' is τ; hexapod: 'lateral' swaps the columns, 'next' cycles the rows,
    §4.4), each kept only if the earlier ones do not generate it; any part of the group
    still missing is added as its cycle notation.
    """
    group = self.symmetry_group()
    gens: list[tuple[str, Perm]] = []
    span = {identity(self.n_cells)}
    for kind in self.arrow_types:
      g = self.arrow_map(kind)
      if self.is_symmetry(g) and g not in span:
        gens.append((kind, g))
        span = closure([h for _, h in gens], self.n_cells)
    for g in group:
      if g not in span:
        gens.append((cycle_notation(g, self.cells), g))
        span = closure([h for _, h in gens], self.n_cells)
    return tuple(gens)

  def pattern(self, name: str) -> np.ndarray:
    """Phases (fractions of a period) of each cell in the named gait pattern."""
    for k, v in self.patterns:
      if k == name:
        return np.asarray(v, np.float64)
    raise ConfigError(
      f'controller.hand_pattern={name!r}: not a pattern of cell system {self.name!r}; '
      f'allowed: {", ".join(k for k, _ in self.patterns) or "(the system names none)"}'
    )

  def leg_order(self, robot_legs: tuple[str, ...]) -> np.ndarray:
    """Index of each cell's leg in the robot's leg order."""
    return np.asarray([robot_legs.index(leg) for leg in self.legs])


# ---------------------------------------------------------------------------- permutations


def identity(n: int) -> Perm:
  return tuple(range(n))


def compose(a: Sequence[int], b: Sequence[int]) -> Perm:
  """(a ∘ b)(i) = a(b(i)): b first, then a — the paper's τρ is ``compose(tau, rho)``."""
  return tuple(int(a[i]) for i in b)


def inverse(g: Sequence[int]) -> Perm:
  out = [0] * len(g)
  for i, v in enumerate(g):
    out[v] = i
  return tuple(out)


def order(g: Sequence[int]) -> int:
  """Smallest k ≥ 1 with g^k = e: the lcm of its cycle lengths."""
  k = 1
  for c in cycles(g):
    k = k * len(c) // math.gcd(k, len(c))
  return k


def cycles(g: Sequence[int]) -> list[tuple[int, ...]]:
  """Non-trivial cycles of g, each starting at its smallest cell."""
  seen, out = set(), []
  for i in range(len(g)):
    if i in seen:
      continue
    c, j = [], i
    while j not in seen:
      seen.add(j)
      c.append(j)
      j = g[j]
    if len(c) > 1:
      out.append(tuple(c))
  return out


def cycle_notation(g: Sequence[int], names: Sequence[str] | None = None) -> str:
  """'(LF RF)(LR RR)', or with 1-based numbers as the paper writes: '(1 2)(3 4)'; 'e'."""
  label = (lambda i: names[i]) if names is not None else (lambda i: str(i + 1))
  return ''.join('(' + ' '.join(label(i) for i in c) + ')' for c in cycles(g)) or 'e'


def closure(gens: Iterable[Sequence[int]], n: int) -> set[Perm]:
  """The group generated by ``gens`` (the identity alone for none)."""
  gens = [tuple(g) for g in gens]
  group, frontier = {identity(n)}, [identity(n)]
  while frontier:
    new = []
    for h in frontier:
      for g in gens:
        x = compose(g, h)
        if x not in group:
          group.add(x)
          new.append(x)
    frontier = new
  return group


# ---------------------------------------------------------------------------- phase patterns


def implied_phases(
  n_cells: int, shifts: Sequence[tuple[Sequence[int], float]]
) -> np.ndarray | None:
  """The phases forced by spatio-temporal symmetries, cell 0 at phase 0 (§2.2).

  Each ``(γ, θ)`` demands ``x_γ(i)(t) = x_i(t + θ·T)`` for every cell i (the paper's
  ``γx(t) = x(t + θ)``), i.e. φ_γ(i) = φ_i + θ (mod 1). Walking these equations from
  cell 0 gives one phase per cell of its orbit; cells outside the orbit are not
  determined and come back as NaN. Returns None when the demands contradict each other
  (some cell would need two phases: no T-periodic solution has that pattern).
  """
  phase: list[Fraction | None] = [None] * n_cells
  phase[0] = Fraction(0)
  eqs = [(tuple(g), Fraction(theta).limit_denominator(10_000)) for g, theta in shifts]
  stack = [0]
  while stack:
    i = stack.pop()
    for g, theta in eqs:
      for j, value in ((g[i], phase[i] + theta), (inverse(g)[i], phase[i] - theta)):
        value %= 1
        if phase[j] is None:
          phase[j] = value
          stack.append(j)
        elif phase[j] != value:
          return None
  return np.asarray([math.nan if p is None else float(p) for p in phase])


def circular_distance(a, b) -> np.ndarray:
  """|a − b| on the circle of phases (fractions of a period), in [0, 0.5]."""
  d = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) % 1.0
  return np.minimum(d, 1.0 - d)


def match_pattern(
  system: CellSystem, phases: Sequence[float], tol: float = PHASE_TOL
) -> str | None:
  """The name of the system's pattern with these phases (up to a common shift), or None."""
  phases = np.asarray(phases, np.float64)
  if phases.shape != (system.n_cells,) or not np.all(np.isfinite(phases)):
    return None
  for name, pattern in system.patterns:
    p = np.asarray(pattern, np.float64)
    if np.all(circular_distance(phases - phases[0], p - p[0]) < tol):
      return name
  return None


@dataclass(frozen=True)
class PhaseRow:
  """One column of Table 1: a phase shift for each generator and the gait it implies."""

  shifts: tuple[float, ...]  # θ of each generator, fractions of the period
  phases: tuple[float, ...] | None  # implied phase of each cell; None if contradictory
  pattern: str | None  # the system's name for those phases; None if it names none


def phase_table(
  system: CellSystem, generators: Sequence[tuple[str, Sequence[int]]] | None = None
) -> tuple[PhaseRow, ...]:
  """Every combination of admissible phase shifts of the generators and its gait.

  §2.2: a generator γ of order k (γ^k = e) can only carry a shift θ with k·θ ≡ 0, i.e.
  θ ∈ {0, 1/k, …, (k−1)/k}; for ρ and τ (order 2) that is {0, T/2}, as in Table 1. Rows
  are in lexicographic order of the shifts, the first generator varying slowest.
  """
  gens = system.generators() if generators is None else tuple(generators)
  for name, g in gens:
    if not system.is_symmetry(g):
      raise ValueError(
        f'{name} = {cycle_notation(g, system.cells)} is not a symmetry of '
        f'cell system {system.name!r}'
      )
  grids = [[Fraction(j, order(g)) for j in range(order(g))] for _, g in gens]
  rows = []
  for combo in _product(grids):
    phases = implied_phases(system.n_cells, [(g, th) for (_, g), th in zip(gens, combo)])
    rows.append(
      PhaseRow(
        tuple(float(t) for t in combo),
        None if phases is None else tuple(float(p) for p in phases),
        None if phases is None else match_pattern(system, phases),
      )
    )
  return tuple(rows)


def _product(grids):
  if not grids:
    yield ()
    return
  for head in grids[0]:
    for rest in _product(grids[1:]):
      yield (head, *rest)


def table1(system: CellSystem) -> dict[tuple[float, float], str | None]:
  """Table 1 of the paper from the quadruped system: (θ_ρ, θ_τ) → gait.

  ρ is the left–right swap (1 2)(3 4) and τ the front–rear swap (1 3)(2 4); with Figure
  2's system these are the maps of its 'lateral' and 'longitudinal' arrows, which
  ``CellSystem.generators`` picks in that order.
  """
  gens = system.generators()
  if len(gens) != 2 or any(order(g) != 2 for _, g in gens):
    raise ValueError(
      f'table1: cell system {system.name!r} is not generated by two '
      f'involutions like ρ and τ: {[cycle_notation(g) for _, g in gens]}'
    )
  return {row.shifts: row.pattern for row in phase_table(system, gens)}


def format_table(system: CellSystem, rows: Sequence[PhaseRow] | None = None) -> str:
  """The phase table as text, one gait per line, shifts as fractions of T."""
  gens = system.generators()
  rows = phase_table(system, gens) if rows is None else rows
  lines = []
  for r in rows:
    shifts = ', '.join(f'θ[{n}]={_frac(t)}' for (n, _), t in zip(gens, r.shifts))
    phases = (
      '—'
      if r.phases is None
      else ' '.join(f'{c}:{_frac(p)}' for c, p in zip(system.cells, r.phases))
    )
    lines.append(f'{shifts}: {r.pattern or "(unnamed)"}  [{phases}]')
  return '\n'.join(lines)


def describe(system: CellSystem) -> str:
  """The system's group (cycle notation, cells numbered from 1 as in §2.2) and phase table."""
  group = system.symmetry_group()
  gens = ', '.join(f'{n} = {cycle_notation(g, system.cells)}' for n, g in system.generators())
  return '\n'.join(
    [
      f'cell system {system.name!r}: cells {", ".join(system.cells)}; '
      f'arrow types {", ".join(system.arrow_types)}',
      f'symmetry group, order {len(group)}: {", ".join(cycle_notation(g) for g in group)}',
      f'generators: {gens}',
      format_table(system),
    ]
  )


def _frac(x: float) -> str:
  if math.isnan(x):
    return '?'
  f = Fraction(x).limit_denominator(1000)
  if f == 0:
    return '0'
  num = 'T' if f.numerator == 1 else f'{f.numerator}T'
  return num if f.denominator == 1 else f'{num}/{f.denominator}'


# ---------------------------------------------------------------------------- from config


class SystemSpec(Protocol):
  """A system as plain data (config.CellSystemConfig is one): names, then for each arrow type
  and each pattern a (name, one entry per cell) pair."""

  name: str
  cells: Sequence[str]
  arrows: Sequence[tuple[str, Sequence[str]]]
  legs: Sequence[str]
  patterns: Sequence[tuple[str, Sequence[float]]]


def from_config(cfg: SystemSpec, robot_legs: tuple[str, ...] | None = None) -> CellSystem:
  """Builds and checks a system; a malformed one raises a one-line ConfigError.

  Checked: at least two distinct cells; at least one arrow type, no type given twice;
  each type gives exactly one source per cell (eq. 1: every cell has one input of each
  type), and every source is a cell; each cell controls one leg, no leg twice; with
  ``robot_legs``, the system's legs are exactly the robot's (every leg has a cell);
  patterns have one finite phase per cell and distinct names.
  """
  cells = tuple(cfg.cells)
  where = f'cell_system {cfg.name!r}'
  if len(cells) < 2:
    raise ConfigError(f'{where}: needs at least two cells, got {len(cells)}')
  if len(set(cells)) != len(cells):
    raise ConfigError(f'{where}: cell names repeat: {_dupes(cells)} (cells: {", ".join(cells)})')
  if not cfg.arrows:
    raise ConfigError(f'{where}: has no arrow types; each cell needs one input of each type')
  kinds = tuple(k for k, _ in cfg.arrows)
  if len(set(kinds)) != len(kinds):
    raise ConfigError(f'{where}: arrow type {_dupes(kinds)} is given twice')
  index = {c: i for i, c in enumerate(cells)}
  source = np.zeros((len(cells), len(cfg.arrows)), np.int32)
  for k, (kind, srcs) in enumerate(cfg.arrows):
    if len(srcs) != len(cells):
      raise ConfigError(
        f'{where}: arrow type {kind!r} gives {len(srcs)} sources for {len(cells)} cells '
        f'({", ".join(cells)}); each cell needs exactly one input of each type'
      )
    for i, s in enumerate(srcs):
      if s not in index:
        raise ConfigError(
          f'{where}: arrow {kind!r} into cell {cells[i]!r} comes from '
          f'{s!r}, which is not a cell (cells: {", ".join(cells)})'
        )
      source[i, k] = index[s]
  legs = tuple(cfg.legs)
  if len(legs) != len(cells):
    raise ConfigError(
      f'{where}: assigns {len(legs)} legs ({", ".join(legs)}) to '
      f'{len(cells)} cells ({", ".join(cells)}); every cell needs its leg'
    )
  if len(set(legs)) != len(legs):
    raise ConfigError(f'{where}: two cells control leg {_dupes(legs)}: legs {", ".join(legs)}')
  if robot_legs is not None:
    missing = [leg for leg in robot_legs if leg not in legs]
    extra = [leg for leg in legs if leg not in robot_legs]
    if extra or missing:
      why = '; '.join(
        ([f'no cell for leg {", ".join(missing)}'] if missing else [])
        + ([f'the robot has no leg {", ".join(extra)}'] if extra else [])
      )
      raise ConfigError(
        f'{where} does not fit the robot ({why}): robot legs {", ".join(robot_legs)}, '
        f'system legs {", ".join(legs)}; pick a cell_system made for it'
      )
  names = tuple(n for n, _ in cfg.patterns)
  if len(set(names)) != len(names):
    raise ConfigError(f'{where}: pattern {_dupes(names)} is given twice')
  for name, phases in cfg.patterns:
    if len(phases) != len(cells):
      raise ConfigError(
        f'{where}: pattern {name!r} has {len(phases)} phases for '
        f'{len(cells)} cells ({", ".join(cells)})'
      )
    if not all(math.isfinite(p) for p in phases):
      raise ConfigError(
        f'{where}: pattern {name!r} has a phase that is not a finite number: {list(phases)}'
      )
  return CellSystem(cfg.name, cells, kinds, source, legs, tuple(cfg.patterns))


def _dupes(xs: Sequence[str]) -> str:
  seen, out = set(), []
  for x in xs:
    if x in seen and x not in out:
      out.append(x)
    seen.add(x)
  return ', '.join(repr(x) for x in out)
