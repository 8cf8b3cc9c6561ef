"""Evolution strategies: the init/ask/tell protocol (base.py), the paper's GA (paper_ga.py),
evosax's OpenES, SNES, CMA-ES and PGPE (evosax.py: imported on use, it loads evosax) and the
champion tracking every strategy shares (champion.py)."""

from mjxevo.strategies import base, champion, paper_ga
from mjxevo.strategies.base import Strategy

__all__ = ['Strategy', 'base', 'champion', 'paper_ga']
