"""What the joints of random (or given) networks do: issue 18 item 4, universal hips (§4.5).

Evaluates N random genomes (§4.1 initialisation) on CPU MuJoCo and reports, per joint kind,
the fitness distribution and what the joints actually do over the episode: how far they
move (the spread of each angle as a share of its range, 2π for a hinge), the share of time
at a limit, the mean |joint velocity|, the share of steps with a saturated command, and
the spread of the hidden units' pre-activations (how much the sigmoid units see of their
inputs). Findings: benchmarks/NOTES.md §5. Usage (overrides as on the command line):

  python benchmarks/universal_probe.py experiment=universal controller.input_scale=raw
  python benchmarks/universal_probe.py experiment=universal --n 1024 --seconds 6 --seed 2
  python benchmarks/universal_probe.py experiment=flat --n 64 --seconds 20
  python benchmarks/universal_probe.py experiment=universal --champions RUN_DIR
  python benchmarks/universal_probe.py experiment=universal --rotation  # rotation_genome
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def probe(overrides: list[str], n: int, seconds: float, seed: int = 0, genomes=None) -> dict:
  import jax

  from mjxevo import cli, networks, train
  from mjxevo.sim import mujoco_cpu

  cfg = cli.compose(['sim.backend=mujoco', f'sim.episode_s={seconds}', 'sim.threads=2'] + overrides)
  exp = train.make_experiment(cfg)
  ctl, spec, r = exp.controller, exp.spec, cfg.robot
  if genomes is None:
    genomes = np.asarray(ctl.init(jax.random.PRNGKey(seed), n))
  t0 = time.time()
  traj = mujoco_cpu.record(exp.sim, genomes, every=1)
  wall = time.time() - t0
  ang = traj.angles  # (N, T, L, J)
  dt = cfg.sim.dt
  out = {
    'overrides': overrides,
    'n': int(genomes.shape[0]),
    'seconds': seconds,
    'wall_s': round(wall, 1),
  }
  fit = np.asarray(traj.outcome.fitness)
  out['fitness'] = {
    'median': float(np.median(fit)),
    'p90': float(np.quantile(fit, 0.9)),
    'max': float(fit.max()),
    'mean': float(fit.mean()),
    'diverged': int(traj.outcome.diverged.sum()),
  }
  vel = np.diff(ang, axis=1) / dt
  ctrl = traj.ctrl.reshape(ang.shape)
  half = ang.shape[1] // 2  # the second half: past the start-up transient
  joints = {}
  for j, name in enumerate(spec.joint_names):
    a = ang[:, half:, :, j]
    if name == 'hip':
      lo, hi = -np.inf, np.inf
      span = 2 * np.pi
      spread = np.minimum(np.ptp(a, axis=1), span) / span  # qpos is unwrapped
      revs = np.abs(ang[:, -1, :, j] - ang[:, half, :, j]) / (2 * np.pi)
      extra = {
        'revolutions_2nd_half_median': float(np.median(revs)),
        'legs_with_1rev_share': float((revs >= 1).mean()),
      }
    else:
      if name == 'pitch':
        lo, hi = -np.radians(r.pitch_range_deg), np.radians(r.pitch_range_deg)
      else:
        lo, hi = 0.0, np.radians(r.roll_range_deg)
      span = hi - lo
      spread = np.ptp(a, axis=1) / span
      tol = np.radians(1.0)
      at_lim = (a < lo + tol) | (a > hi - tol)
      extra = {
        'at_limit_share': float(at_lim.mean()),
        'at_low_share': float((a < lo + tol).mean()),
        'at_high_share': float((a > hi - tol).mean()),
        'overshoot_deg_max': float(np.degrees(max(lo - a.min(), a.max() - hi, 0))),
      }
    sat = np.abs(ctrl[:, half:, :, j]) > 0.95 * r.max_speed
    joints[name] = {
      # (robot, leg) pairs whose joint sweeps at least half its range in the second half
      'moving_share': float((spread >= 0.5).mean()),
      'robots_all_legs_moving_share': float((spread >= 0.5).all(axis=1).mean()),
      'range_used_median': float(np.median(spread)),  # ptp of the angle / its range
      'range_used_p90': float(np.quantile(spread, 0.9)),
      'mean_abs_vel': float(np.abs(vel[:, half:, :, j]).mean()),
      'cmd_saturated_share': float(sat.mean()),
      'cmd_mean_abs': float(np.abs(ctrl[:, half:, :, j]).mean()),
      **extra,
    }
  out['joints'] = joints
  # Hidden units: spread over time of w·x (pre-activation before bias and slope).
  params = jax.jit(jax.vmap(ctl.prepare))(genomes)
  lay = ctl.layout
  x = np.asarray(networks.wrap_angle(ang))[:, :, np.asarray(lay.cell_leg)]  # (N, T, C, J)
  inputs = x[:, :, np.asarray(lay.perm)].reshape(x.shape[0], x.shape[1], lay.n_cells, -1)
  pre = np.einsum('ncjhi,ntci->ntcjh', np.asarray(params.w1), inputs)
  h = 1 / (1 + np.exp(-pre))
  out['hidden'] = {
    'pre_std_over_time_median': float(np.median(pre.std(axis=1))),
    'h_std_over_time_median': float(np.median(h.std(axis=1))),
    'input_std_over_time_median': float(np.median(inputs.std(axis=1))),
  }
  return out


def rotation_genome(layout, w: float = 2.0) -> np.ndarray:
  """A modular genome (paper's init: |weights| <= 2, biases 0, slopes 1) whose module turns
  its own leg's (pitch, roll) around a cycle, as the hand trot does (§4.5): the pitch
  pushes back (+) while the roll is in the lower half of its input, and the roll lifts
  while the pitch is in the back half. Each output reads two hidden units of opposite
  sign on one input: pre = w·(σ(±w·x) − σ(∓w·x)), which changes sign where x = 0."""
  J, H, I = layout.n_joints, layout.hidden, layout.n_inputs
  assert (J, H) == (2, 2) and layout.modular
  per_out = H * (I + 3) + 2
  g = np.zeros(J * per_out, np.float32)
  for j, (src, sign) in enumerate(((1, -1.0), (0, 1.0))):  # pitch ← −roll, roll ← +pitch
    o = j * per_out
    w1 = np.zeros((H, I), np.float32)
    w1[0, src], w1[1, src] = sign * w, -sign * w  # own leg is input block a = 0
    g[o : o + H * I] = w1.ravel()
    g[o + H * I + H : o + H * I + 2 * H] = 1.0  # hidden slopes
    g[o + H * I + 2 * H : o + H * I + 3 * H] = (w, -w)  # out-weights
    g[o + per_out - 1] = 1.0  # output slope
  return g[None]


def main():
  p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  p.add_argument('overrides', nargs='*')
  p.add_argument('--n', type=int, default=64)
  p.add_argument('--seconds', type=float, default=20.0)
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--champions', help='a run folder: probe its champions, not random genomes')
  p.add_argument(
    '--rotation', action='store_true', help='probe rotation_genome (universal hip, modular) instead'
  )
  a = p.parse_args()
  genomes = None
  if a.rotation:
    from mjxevo import cli, train

    cfg = cli.compose(['sim.backend=mujoco'] + a.overrides)
    genomes = rotation_genome(train.make_experiment(cfg).controller.layout)
  if a.champions:
    from pathlib import Path

    from mjxevo import runio

    genomes = runio.load_champions(Path(a.champions))['genomes']
  print(json.dumps(probe(a.overrides, a.n, a.seconds, a.seed, genomes), indent=1))


if __name__ == '__main__':
  main()
