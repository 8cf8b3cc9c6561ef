"""What physics needs to know of an episode (§4.1): its length, control step, the MJX step's
solver choices, the divergence rule and the fitness. Both simulators (mjx_rollout,
mujoco_cpu) take an :class:`EpisodeSpec` and nothing of the application's config; the one
place a config becomes a spec is :meth:`EpisodeSpec.from_config`.

The robot's own physics (masses, solver iterations, integrator, cone, timestep) is in the
MuJoCo model (robots/table.py compiles it), which the simulators read.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from mjxevo import fitness as fitness_lib


@dataclass(frozen=True)
class EpisodeSpec:
  """One episode of every robot of a batch; static (a constant of the compiled step)."""

  steps: int  # control steps (§4.1: 60 s at 0.01 s)
  dt: float  # s per control step, one physics step each (the model's timestep)
  fitness: fitness_lib.Fitness  # what the episode scores (fitness.py; §3.5)
  diverge_speed: float  # a robot with |qvel| beyond this anywhere has diverged
  diverge_height: float  # a robot whose body is beyond this |z| has diverged
  linesearch: str  # MJX's constraint solve: 'exact' (sim/solver.py) or 'mjx'
  linsolve: str  # sim/solver.spd_solve's method, or 'auto' (mjx_step.solvers)
  broadphase: str  # the bumps' collision: 'walls' (sim/walls.py) or 'mjx'
  unroll: int  # lax.scan unroll of the MJX step loop (speed only)
  threads: int  # CPU MuJoCo's worker threads (0: all cores)
  # The MJX step's tree sums in a fixed order ('on', 'off'; 'auto': on a GPU), so that a GPU
  # repeats it bit for bit (sim/deterministic.py).
  deterministic: str = 'off'
  impl: str = 'jax'  # the MJX step: 'jax' (MJX's, corrected) or 'warp' (MuJoCo Warp's)

  @classmethod
  def from_config(cls, cfg) -> EpisodeSpec:
    """The spec of a validated Config's ``sim`` section: its settings of the same names, the
    fitness of ``sim.fitness`` (fitness.get) and the step of ``sim.backend``."""
    s = cfg.sim
    same = {f.name: getattr(s, f.name) for f in fields(cls) if f.name not in ('fitness', 'impl')}
    impl = 'warp' if s.backend == 'warp' else 'jax'
    return cls(**same, fitness=fitness_lib.get(s.fitness), impl=impl)

  def healthy(self, qpos, qvel):
    """The divergence rule, the one both simulators apply after every step: a state is
    healthy if it is finite, no |qvel| reaches ``diverge_speed`` and the body's |z| stays
    below ``diverge_height``. Over the last axis of numpy or jax arrays: (nq,), (nv,) → ()
    under MJX's vmap, (N, nq), (N, nv) → (N,) on CPU MuJoCo. MJX never checks for
    divergence itself; a diverged robot is frozen and scores 0 (fitness.scored)."""
    xp = fitness_lib.namespace(qpos, qvel)
    with np.errstate(invalid='ignore'):  # NaN compares false: unhealthy, as it should
      finite = xp.all(xp.isfinite(qpos), axis=-1) & xp.all(xp.isfinite(qvel), axis=-1)
      sane = (xp.max(xp.abs(qvel), axis=-1) < self.diverge_speed) & (
        xp.abs(qpos[..., 2]) < self.diverge_height
      )
    return finite & sane
