"""Progress bars: tqdm on a terminal, a few whole lines in a log.

Every progress bar of mjxevo is made by `bar`. On a terminal it is tqdm's bar, redrawn in
place. Written to a file (a log, a SLURM job's output, a pipe) tqdm's redraws pile up, one
per update, so there the same calls write tqdm's line (ASCII) as a whole line at most every
LOG_INTERVAL_S seconds, and once more when the bar closes.
"""

from __future__ import annotations

import sys
import time
from typing import Iterable, TextIO

LOG_INTERVAL_S = 10.0


def bar(
  iterable: Iterable | None = None,
  *,
  total: int | None = None,
  desc: str | None = None,
  unit: str = 'it',
  initial: int = 0,
  enabled: bool = True,
  stream: TextIO | None = None,
  interval_s: float = LOG_INTERVAL_S,
):
  """A progress bar over `iterable` (or advanced by `.update(n)`), on `stream` (stderr).

  The result takes tqdm's calls that mjxevo makes: iteration, `update`, `set_postfix`,
  `set_postfix_str`, `close`, and use as a context manager. `enabled=False` draws nothing.
  Which kind is decided once, here, by whether `stream` is a terminal.
  """
  from tqdm import tqdm

  stream = sys.stderr if stream is None else stream
  if enabled and not _is_tty(stream):
    return LogBar(iterable, total, desc, unit, initial, stream, interval_s)
  return tqdm(
    iterable,
    total=total,
    desc=desc,
    unit=unit,
    initial=initial,
    file=stream,
    disable=not enabled,
    dynamic_ncols=True,
  )


def _is_tty(stream) -> bool:
  try:
    return bool(stream.isatty())
  except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
    return False


class LogBar:
  """tqdm's interface, written as whole lines: at most one per `interval_s`, one at the end.

  The first line comes `interval_s` after the start, so a bar that finishes sooner writes
  only its last line. A line that is due is written by the next call (`set_postfix` or
  `update`), so it shows the postfix set just after an update, as tqdm's redraw would.
  """

  def __init__(self, iterable, total, desc, unit, initial, stream, interval_s):
    if total is None and hasattr(iterable, '__len__'):
      total = len(iterable)
    self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
    self.n = self._initial = initial
    self._stream, self._interval = stream, interval_s
    self._postfix = ''
    self._start = self._last = time.monotonic()
    self._printed = None  # (n, postfix) of the last line written
    self._due = self._closed = False

  def __iter__(self):
    try:
      for x in self.iterable:
        yield x
        self.update(1)
    finally:
      self.close()

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.close()

  def update(self, n: int = 1):
    self.n += n
    if self._due:
      self._write()
    elif time.monotonic() - self._last >= self._interval:
      self._due = True

  def set_postfix(self, ordered_dict=None, refresh: bool = True, **kwargs):
    from tqdm import tqdm

    items = {**(ordered_dict or {}), **kwargs}
    self._postfix = ', '.join(
      f'{k}={tqdm.format_num(v) if isinstance(v, (int, float)) else v}' for k, v in items.items()
    )
    if self._due:
      self._write()

  def set_postfix_str(self, s: str = '', refresh: bool = True):
    self._postfix = str(s)
    if self._due:
      self._write()

  def close(self):
    if self._closed:
      return
    self._closed = True
    if self._printed != (self.n, self._postfix):
      self._write()

  def _write(self):
    from tqdm import tqdm

    now = time.monotonic()
    line = tqdm.format_meter(
      self.n,
      self.total,
      now - self._start,
      prefix=self.desc or '',
      ascii=True,
      unit=self.unit,
      postfix=self._postfix or None,
      initial=self._initial,
    )
    self._stream.write(line.rstrip() + '\n')
    self._stream.flush()
    self._last, self._printed, self._due = now, (self.n, self._postfix), False
