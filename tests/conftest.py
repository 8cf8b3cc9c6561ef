"""Shared test set-up: the JAX CPU backend, and small configs reused across modules.

MJX compiles take 10–20 s each on a 2-core CPU, so tests share compiled functions through
module- or session-scoped fixtures and keep sizes small (population 8, a few hundred steps).
"""

import os

os.environ.setdefault('JAX_PLATFORMS', 'cpu')
os.environ.setdefault('MUJOCO_GL', 'osmesa')

import atexit  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402


def _session_compilation_cache() -> None:
  """One JAX persistent compilation cache for the whole test session, fresh each session,
  inherited by every subprocess the tests start (the CLI, resumes, a second process): a
  program that one process compiled another one loads instead of compiling it again. The
  cache holds XLA's executables keyed by their whole program and options, so results do not
  change (tests/test_resume.py resumes in new processes through it). A cache directory the
  caller set is kept; the session's own is removed at exit."""
  if 'JAX_COMPILATION_CACHE_DIR' not in os.environ:
    path = tempfile.mkdtemp(prefix='mjxevo-jaxcache-')
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    os.environ['JAX_COMPILATION_CACHE_DIR'] = path
  os.environ.setdefault('JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS', '0')
  os.environ.setdefault('JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES', '0')


_session_compilation_cache()

import pytest  # noqa: E402

from mjxevo import config  # noqa: E402

# absl (a dependency of brax, which the viewer imports) makes its handler on whatever
# sys.stderr is at import, under pytest a capture file; Hydra's logging set-up
# (logging.config.dictConfig) later closes every handler, and absl's close() closes its
# stream unless that is the current or original sys.stderr/stdout. In a test under capsys it
# is neither, so pytest's own capture file was closed ("I/O operation on closed file" after
# the render tests). The original stderr is never closed; before absl's flags are parsed
# (never, here) it writes each record to the current sys.stderr anyway, so capture is kept.
try:
  import absl.logging  # noqa: E402
except ImportError:  # without absl there is no such handler
  pass
else:
  absl.logging.get_absl_handler().python_handler.stream = sys.__stderr__


@pytest.fixture(autouse=True)
def _root_logging_restored():
  """The root logger's handlers and level as they were before each test. An in-process
  Hydra command (test_cli) sets up logging with a handler on that test's capture file, which
  pytest closes after it; a later test in the same worker whose code logs to the root logger
  (mujoco.mjx's put_model, at INFO) then got '--- Logging error ---' on its stderr."""
  import logging

  root = logging.getLogger()
  handlers, level = list(root.handlers), root.level
  yield
  root.handlers[:] = handlers
  root.setLevel(level)  # clears the loggers' cached isEnabledFor, as an assignment does not


# The default run spreads whole files over pytest-xdist's workers (pyproject: -n auto --dist
# loadfile), handing each worker the next file when it is free, in collection order. The
# files that take longest go first, so that none of them starts last and leaves the other
# workers idle at the end; the rest keep their order. Longest first, as measured (a stale
# entry costs balance only, never a result): benchmarks/NOTES.md, "The default test run".
LONGEST_FIRST = (
  'test_study.py',  # its one test is the suite's longest: it goes first
  'test_distributed.py',
  'test_backends.py',
  'test_pair.py',
  'test_walls.py',
  'test_evosax.py',
  'test_train.py',
  'test_cli.py',
  'test_record.py',
  'test_resume.py',
  'test_batch.py',
  'test_solver.py',
  'test_determinism.py',
)


def pytest_collection_modifyitems(config, items):
  rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
  items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: order kept


# Tests that render (test_render, test_report) take the `gl` fixture.
OSMESA_MISSING = 'MuJoCo rendering needs OSMesa: apt-get install libosmesa6'


def _osmesa_loadable() -> bool:
  """Whether the OSMesa library loads, by the names PyOpenGL's osmesa platform tries."""
  import ctypes
  import ctypes.util

  for name in (
    ctypes.util.find_library('OSMesa'),
    'libOSMesa.so',
    'libOSMesa.so.8',
    'libOSMesa.so.6',
  ):
    if name:
      try:
        ctypes.CDLL(name)
        return True
      except OSError:
        pass
  return False


@pytest.fixture(scope='session')
def gl():
  """Skips a test that renders when, and only when, MuJoCo's GL backend is OSMesa (this
  file's default) and its library is not installed: a missing system package, not a fault.
  Any other failure to render fails the test (.ci/run installs libosmesa6, so CI renders)."""
  if os.environ.get('MUJOCO_GL', '').strip().lower() == 'osmesa' and not _osmesa_loadable():
    pytest.skip(OSMESA_MISSING)


def small_config(**sections) -> config.Config:
  """Population 8, 2 s episodes, two seeds, three generations: a test-sized run."""
  base = {
    'evolution': {'population': 8, 'generations': 3},
    'sim': {'episode_s': 2.0},
    'run': {'seeds': [0, 1], 'progress': False},
  }
  for k, v in sections.items():
    base[k] = {**base.get(k, {}), **v}
  return config.from_dict(base)


@pytest.fixture(scope='session')
def study(tmp_path_factory):
  """The synthetic study folder of tests/planted_study.py, loaded (study_data.Study): the
  study report's tests read it, none changes it."""
  from planted_study import make_study

  from mjxevo.analysis import study_data

  return study_data.load_study(make_study(tmp_path_factory.mktemp('planted') / 'study'))


@pytest.fixture(scope='module')
def shared():
  """One compile per program for the module that asks for it (memoise_compiles)."""
  with pytest.MonkeyPatch.context() as mp:
    yield memoise_compiles(mp)


def memoise_compiles(mp: pytest.MonkeyPatch) -> dict:
  """Patches (through ``mp``) train.make_experiment and train.compile_step to memoise: one
  experiment per program (its resume hash: not generations or logging), one compile per
  batch of experiments (a run alone: of one) and generations per call. Returns the steps."""
  from mjxevo import train

  experiments, steps = {}, {}
  real_make, real_compile = train.make_experiment, train.compile_step

  def make_experiment(cfg):
    key = cfg.resume_hash()
    if key not in experiments:
      experiments[key] = real_make(cfg)
    return experiments[key]

  def compile_step(exps, states, n, host=None):
    key = (tuple(map(id, exps)) if isinstance(exps, tuple) else id(exps), id(host), n)
    if key not in steps:
      steps[key] = real_compile(exps, states, n, host)
    return steps[key]

  mp.setattr(train, 'make_experiment', make_experiment)
  mp.setattr(train, 'compile_step', compile_step)
  return steps
