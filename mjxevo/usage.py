"""How the command line meets a user's mistake: one line on stderr, exit status 2.

A leaf module (it imports nothing of mjxevo at import time), so that the command modules,
``mjxevo.cli`` and ``mjxevo.analysis.commands``, share it without importing each other.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

EXIT_USER = 2


def fail(msg: str) -> NoReturn:
  """``mjxevo: error: MSG`` on stderr, then exit status 2."""
  print(f'mjxevo: error: {msg}', file=sys.stderr)
  sys.exit(EXIT_USER)


def user_errors() -> tuple[type[Exception], ...]:
  """The exceptions that mean the user asked for something wrong (a bad config value, an
  unreadable run folder, no OpenGL backend): their message is the one line ``fail``
  prints. Imported when asked for, so that importing this module stays cheap."""
  from mjxevo.analysis.render import GLUnavailable
  from mjxevo.config import ConfigError
  from mjxevo.runio import RunError

  return (ConfigError, RunError, GLUnavailable)


class Parser(argparse.ArgumentParser):
  """argparse whose mistakes are one line and exit status 2, like the rest of the CLI.

  `-h`/`--help` prints the usage and exits 0, as argparse does.
  """

  def error(self, message):
    fail(f'{self.prog.split()[-1]}: {message}')
