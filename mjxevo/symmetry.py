"""Coupled cell systems as data (§2.2, eq. 1, Figure 2; §3.4).

A system has cells, typed arrows and an assignment of cells to legs. Arrow type k gives,
for every cell i, the cell whose state is argument k+2 of F in ``ẋ_i = F(x_i, …)``; the
first argument is always the cell itself. From that one table the package derives each
module's input permutation (§3.4), the symmetry group (permutations of cells preserving
every arrow type) and the gaits its phase shifts allow (Table 1).

Everything here is plain numpy at trace time: permutations are static data baked into
the compiled network, never traced values.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from mjxevo.config import CellSystemConfig, ConfigError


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

  def symmetry_group(self) -> list[tuple[int, ...]]:
    """All cell permutations γ with γ(source_k(i)) = source_k(γ(i)) for every arrow type k.

    Brute force over n! permutations: cheap for the 4–12 cells of legged robots.
    """
    n = self.n_cells
    if n > 12:
      raise ValueError(f'symmetry_group: {n} cells is too many to enumerate')
    out = []
    for g in itertools.permutations(range(n)):
      g = np.asarray(g)
      if np.array_equal(g[self.source], self.source[g]):
        out.append(tuple(int(v) for v in g))
    return out

  def pattern(self, name: str) -> np.ndarray:
    """Phases (fractions of a period) of each cell in the named gait pattern."""
    for k, v in self.patterns:
      if k == name:
        return np.asarray(v, np.float64)
    raise ConfigError(
        f'controller.hand_pattern={name!r}: not a pattern of cell system {self.name!r}; '
        f'allowed: {", ".join(k for k, _ in self.patterns)}')

  def leg_order(self, robot_legs: tuple[str, ...]) -> np.ndarray:
    """Index of each cell's leg in the robot's leg order."""
    return np.asarray([robot_legs.index(leg) for leg in self.legs])


def from_config(cfg: CellSystemConfig, robot_legs: tuple[str, ...] | None = None) -> CellSystem:
  """Builds and checks a system; a malformed one raises a one-line ConfigError."""
  cells = tuple(cfg.cells)
  where = f'cell_system {cfg.name!r}'
  if len(cells) < 2:
    raise ConfigError(f'{where}: needs at least two cells, got {len(cells)}')
  if len(set(cells)) != len(cells):
    raise ConfigError(f'{where}: cell names repeat: {list(cells)}')
  if not cfg.arrows:
    raise ConfigError(f'{where}: has no arrow types; each cell needs one input of each type')
  index = {c: i for i, c in enumerate(cells)}
  source = np.zeros((len(cells), len(cfg.arrows)), np.int32)
  for k, (kind, srcs) in enumerate(cfg.arrows):
    if len(srcs) != len(cells):
      raise ConfigError(
          f'{where}: arrow type {kind!r} gives {len(srcs)} sources for {len(cells)} cells; '
          'each cell needs exactly one input of each type')
    for i, s in enumerate(srcs):
      if s not in index:
        raise ConfigError(f'{where}: arrow {kind!r} into cell {cells[i]!r} comes from '
                          f'{s!r}, which is not a cell (cells: {", ".join(cells)})')
      source[i, k] = index[s]
  legs = tuple(cfg.legs)
  if len(legs) != len(cells):
    raise ConfigError(f'{where}: assigns {len(legs)} legs to {len(cells)} cells; '
                      'every cell needs its leg')
  if len(set(legs)) != len(legs):
    raise ConfigError(f'{where}: two cells control the same leg: {list(legs)}')
  if robot_legs is not None:
    missing = [leg for leg in robot_legs if leg not in legs]
    extra = [leg for leg in legs if leg not in robot_legs]
    if extra or missing:
      raise ConfigError(
          f'{where} does not fit the robot: robot legs {", ".join(robot_legs)}; '
          f'system legs {", ".join(legs)}' + (f' (no cell for {", ".join(missing)})'
                                              if missing else ''))
  for name, phases in cfg.patterns:
    if len(phases) != len(cells):
      raise ConfigError(f'{where}: pattern {name!r} has {len(phases)} phases for '
                        f'{len(cells)} cells')
  return CellSystem(cfg.name, cells, tuple(k for k, _ in cfg.arrows), source, legs,
                    tuple(cfg.patterns))
