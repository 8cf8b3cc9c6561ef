"""The user's-mistake error, in a leaf module so that layers below the config (symmetry.py)
can raise it without importing mjxevo.config; ``config.ConfigError`` is the same class."""


class ConfigError(ValueError):
  """A user's configuration mistake; its message is one line meant for the user."""
