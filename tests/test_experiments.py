"""The four experiments of §4 as configs: composition, genome sizes, symmetry of the modular
networks, and the hand-designed controllers (§3.2, §4.3–4.5) that calibrate them.

The 60 s hand-designed episodes run on CPU MuJoCo (``sim.backend=mujoco``), a few seconds
each; the MJX path is checked on short episodes here and at full length under ``slow``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxevo import cli, config, controllers, evaluate, symmetry, train
from mjxevo.config import CellSystemConfig, ConfigError
from mjxevo.robots import table
from mjxevo.sim import mjx_rollout, mujoco_cpu

EXPERIMENTS = ('flat', 'bumps', 'hexapod', 'universal')
# experiment → (legs, hip, terrain, cell system, hand pattern, hand period)
EXPECTED = {
  'flat': (4, 'hinge', 'flat', 'quadruped', 'trot', 1.5),
  'bumps': (4, 'hinge', 'bumps', 'quadruped', 'trot', 1.5),
  'hexapod': (6, 'hinge', 'flat', 'hexapod', 'tripod', 1.5),
  'universal': (4, 'universal', 'flat', 'quadruped', 'trot', 1.0),
}
# Modular / non-modular genome sizes: per output 2 hidden × (inputs + bias + slope) + 2
# out-weights + bias + slope (Figure 5), one output per joint; non-modular has C modules.
GENOME_SIZES = {
  'flat': (16, 64),  # 4 inputs
  'bumps': (16, 64),
  'hexapod': (20, 120),  # 6 inputs, 6 cells (§4.4)
  'universal': (48, 192),  # 8 inputs, 2 outputs per module (§4.5)
}


def compose(*overrides):
  return cli.compose(list(overrides))


def spec_of(cfg):
  return table.build(cfg.robot, cfg.terrain)


# ---------------------------------------------------------------------------- configs


@pytest.mark.parametrize('experiment', EXPERIMENTS)
@pytest.mark.parametrize('kind', ['modular', 'nonmodular', 'hand'])
def test_experiment_composes(experiment, kind):
  cfg = compose(f'experiment={experiment}', f'controller={kind}', 'preset=quick')
  assert cfg.experiment == experiment and cfg.controller.kind == kind
  got = (
    cfg.robot.legs,
    cfg.robot.hip,
    cfg.terrain.kind,
    cfg.cell_system.name,
    cfg.controller.hand_pattern,
    cfg.controller.hand_period,
  )
  assert got == EXPECTED[experiment]
  assert cfg.evolution.population == 64  # the preset still applies on top


def test_bumps_height_is_the_calibrated_one():
  t = compose('experiment=bumps').terrain
  assert (t.bump_first, t.bump_spacing, t.bump_count, t.bump_height, t.bump_width) == (
    10.0,
    5.0,
    5,
    0.05,
    0.2,
  )


def test_command_line_overrides_beat_the_experiment():
  cfg = compose('experiment=universal', 'controller=hand', 'controller.hand_period=2.0')
  assert cfg.controller.hand_period == 2.0
  assert compose('experiment=hexapod', 'terrain=bumps').terrain.kind == 'bumps'


@pytest.mark.parametrize('experiment', EXPERIMENTS)
def test_genome_sizes(experiment):
  sizes = []
  for kind in ('modular', 'nonmodular'):
    cfg = compose(f'experiment={experiment}', f'controller={kind}')
    ctrl = controllers.make_controller(cfg, spec_of(cfg))
    assert ctrl.param_types.shape == (ctrl.genome_size,)
    sizes.append(ctrl.genome_size)
  assert tuple(sizes) == GENOME_SIZES[experiment]
  assert sizes[1] == sizes[0] * (6 if experiment == 'hexapod' else 4)  # §3.4: 1/C


def test_hand_controller_has_no_genome():
  cfg = compose('experiment=hexapod', 'controller=hand')
  assert controllers.make_controller(cfg, spec_of(cfg)).genome_size == 0


# ---------------------------------------------------------------------------- equivariance


def relabelled_quadruped() -> CellSystemConfig:
  """Figure 2's system with cells listed in another order than the robot's legs."""
  return CellSystemConfig(
    'relabelled',
    ('RR', 'LR', 'RF', 'LF'),
    (
      ('lateral', ('LR', 'RR', 'LF', 'RF')),
      ('longitudinal', ('RF', 'LF', 'RR', 'LR')),
      ('diagonal', ('LF', 'RF', 'LR', 'RR')),
    ),
    ('RR', 'LR', 'RF', 'LF'),
    (('trot', (0.0, 0.5, 0.5, 0.0)),),
  )


def systems():
  for e in EXPERIMENTS:
    yield e, None
  yield 'flat', relabelled_quadruped()
  yield 'universal', relabelled_quadruped()


@pytest.mark.parametrize(
  'experiment,system_cfg', list(systems()), ids=lambda x: x if isinstance(x, str) else 'relabelled'
)
def test_modular_network_is_equivariant_under_every_symmetry(experiment, system_cfg):
  """For γ in the group: moving each cell's leg state to γ(cell)'s leg moves the commands
  the same way (§2.2, §3.4) — through the controller the rollout uses, cells → legs."""
  cfg = compose(f'experiment={experiment}', 'controller=modular')
  if system_cfg is not None:
    cfg = cfg.replace(cell_system=system_cfg)
  spec = spec_of(cfg)
  ctrl = controllers.make_controller(cfg, spec)
  system = symmetry.from_config(cfg.cell_system, spec.leg_names)
  leg = system.leg_order(spec.leg_names)  # cell → robot leg
  group = system.symmetry_group()
  assert len(group) == (6 if experiment == 'hexapod' else 4)
  act = jax.jit(lambda g, x: ctrl.act(ctrl.prepare(g), 0.0, x))
  key = jax.random.PRNGKey(0)
  worst = 0.0
  for trial in range(6):
    k_g, k_x, key = jax.random.split(key, 3)
    # Random genomes across weights, biases and slopes, not only the initial ones.
    genome = 2.0 * jax.random.normal(k_g, (ctrl.genome_size,))
    x = jax.random.uniform(k_x, (spec.n_legs, spec.n_joints), minval=-4.0, maxval=4.0)
    u = np.asarray(act(genome, x)).reshape(spec.n_legs, spec.n_joints)
    for g in group:
      pi = np.empty(spec.n_legs, int)
      pi[leg] = leg[np.asarray(g)]  # the leg permutation γ induces: leg(c) → leg(γ(c))
      y = jnp.zeros_like(x).at[pi].set(x)
      v = np.asarray(act(genome, y)).reshape(spec.n_legs, spec.n_joints)
      expected = np.zeros_like(u)
      expected[pi] = u
      np.testing.assert_allclose(v, expected, rtol=1e-5, atol=1e-4)
      worst = max(worst, float(np.abs(u[pi] - u).max()))
  assert worst > 0.1  # the outputs do depend on the permutation: the check has teeth


def test_nonmodular_network_breaks_the_symmetry():
  cfg = compose('experiment=hexapod', 'controller=nonmodular')
  spec = spec_of(cfg)
  ctrl = controllers.make_controller(cfg, spec)
  genome = 2.0 * jax.random.normal(jax.random.PRNGKey(1), (ctrl.genome_size,))
  x = jax.random.uniform(jax.random.PRNGKey(2), (6, 1), minval=-3.0, maxval=3.0)
  swap = np.array([1, 0, 3, 2, 5, 4])
  u = np.asarray(ctrl.act(ctrl.prepare(genome), 0.0, x))
  v = np.asarray(ctrl.act(ctrl.prepare(genome), 0.0, jnp.zeros_like(x).at[swap].set(x)))
  assert np.abs(v[swap] - u).max() > 0.1


# ---------------------------------------------------------------------------- hand-designed


def hand_cpu(experiment, *overrides, steps=None):
  cfg = compose(f'experiment={experiment}', 'controller=hand', 'sim.backend=mujoco', *overrides)
  exp = train.make_experiment(cfg)
  return mujoco_cpu.evaluate(exp.sim, np.zeros((1, 0), np.float32), steps)


# experiment → least distance forward (+x) in 60 s on CPU MuJoCo; measured 18.2, 25.2, 34.0.
FORWARD = {'flat': 15.0, 'hexapod': 20.0, 'universal': 28.0}


@pytest.mark.parametrize('experiment', list(FORWARD))
def test_hand_controller_walks_forward_on_flat_ground(experiment):
  out = hand_cpu(experiment)
  x, y = out.final_xy[0]
  assert not out.diverged[0]
  assert x > FORWARD[experiment] and abs(y) < x / 3  # forward along the body axis (+x)
  assert out.fitness[0] == pytest.approx(max(abs(x), abs(y)), abs=1e-4)


def test_hand_trot_stalls_within_the_first_two_rings():
  # §4.3: the trot reaches the first wall (10 m, 18 m on flat in 60 s) and stops there.
  out = hand_cpu('bumps')
  assert not out.diverged[0]
  assert 9.5 < out.fitness[0] < 15.0


def test_the_bumps_can_be_crossed_by_a_better_gait():
  # The four-beat walk (legs a quarter period apart), always three feet down, clears the
  # walls the trot cannot: the calibration's "a better gait can cross" (bumps.yaml).
  out = hand_cpu('bumps', 'controller.hand_pattern=walk', 'controller.hand_period=1.25')
  assert out.fitness[0] > 20.0  # past the first three walls (10, 15, 20 m)


def test_trot_stalls_wherever_the_legs_meet_the_first_wall():
  # "depending on how the legs initially hit the bumps": shift the wall by ±0.2 m.
  for first in (9.8, 10.2):
    out = hand_cpu('bumps', f'terrain.bump_first={first}')
    assert first - 0.5 < out.fitness[0] < first + 5.0


# ---------------------------------------------------------------------------- MJX


# MJX on CPU: building a simulator takes 1–2 min (mjx_rollout.make_simulator runs
# mjx.forward un-jitted) and compiling the episode 15–20 s more, so these are slow.
@pytest.mark.slow
@pytest.mark.parametrize('experiment', ['hexapod', 'universal'])
def test_hand_controller_walks_forward_on_mjx(experiment):
  cfg = compose(f'experiment={experiment}', 'controller=hand', 'sim.episode_s=4.0')
  exp = train.make_experiment(cfg)
  out = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))(jnp.zeros((1, 0)))
  x, y = np.asarray(out.final_xy[0])
  assert not bool(out.diverged[0])
  assert x > 0.5 and abs(y) < x  # ~0.4 m/s (hexapod) and ~0.55 m/s (universal) once started


# Full-length MJX episodes: what `mjxevo eval experiment=X controller=hand --json` reports.
# MJX on CPU measured (contact-frame fix, 2026-12-12): flat 18.1, bumps 10.3, hexapod 24.5,
# universal 33.2 m.
MJX_HAND = {
  'flat': (14.0, 21.0),
  'bumps': (9.5, 15.0),
  'hexapod': (20.0, 32.0),
  'universal': (27.0, 40.0),
}


@pytest.mark.slow
@pytest.mark.parametrize('experiment', EXPERIMENTS)
def test_hand_fitness_on_mjx_at_full_length(experiment):
  res = evaluate.evaluate_config(compose(f'experiment={experiment}', 'controller=hand'))
  lo, hi = MJX_HAND[experiment]
  assert not res['diverged'][0]
  assert lo < res['fitness'][0] < hi


@pytest.mark.slow
@pytest.mark.parametrize('experiment', EXPERIMENTS)
@pytest.mark.parametrize('kind', ['modular', 'nonmodular'])
def test_experiment_trains_from_one_command(experiment, kind, tmp_path):
  from mjxevo import loop

  cfg = compose(
    f'experiment={experiment}',
    f'controller={kind}',
    'preset=quick',
    'evolution.population=4',
    'evolution.generations=2',
    'sim.episode_s=0.5',
    'run.generations_per_call=1',
    'run.progress=false',
  )
  summary = loop.run(cfg, tmp_path, log=lambda *a: None)
  assert summary['generations'] == 2
  assert all(np.isfinite(summary['champion_fitness']))


# ---------------------------------------------------------------------------- inputs


@pytest.mark.parametrize('experiment', ['flat', 'hexapod'])
def test_input_scale_leaves_the_hinge_networks_bit_for_bit(experiment):
  # A hinge's wrapped angle already spans (−π, π]: controller.input_scale has no effect.
  nets = []
  for scale in ('raw', 'range'):
    cfg = compose(f'experiment={experiment}', f'++controller.input_scale={scale}')
    ctl = controllers.make_controller(cfg, spec_of(cfg))
    assert ctl.layout.input_scale == ()
    nets.append(ctl.prepare(ctl.init(jax.random.PRNGKey(0), 1)[0]))
  for a, b in zip(*nets):
    np.testing.assert_array_equal(a, b)


def test_universal_networks_read_their_angles_on_the_hinges_chart():
  # Issue 18 item 4: §4.5's ranges (pitch ±30°, roll 0–45°) mapped onto (−π, π].
  cfg = compose('experiment=universal')
  assert cfg.controller.input_scale == 'range'
  lay = controllers.make_controller(cfg, spec_of(cfg)).layout
  np.testing.assert_allclose(lay.input_offset, np.radians([0.0, 22.5]))
  np.testing.assert_allclose(lay.input_scale, [6.0, 8.0])  # 2π / 60°, 2π / 45°
  assert compose('experiment=flat').controller.input_scale == 'raw'
  with pytest.raises(ConfigError, match=r"controller.input_scale='unit': allowed: 'range'"):
    config.from_dict({'controller': {'input_scale': 'unit'}})


def test_range_inputs_reach_both_backends_alike():
  # The map lives in the built Net, which MJX (controller.act) and CPU MuJoCo
  # (mujoco_cpu.numpy_network) both evaluate.
  for kind in ('modular', 'nonmodular'):
    cfg = compose('experiment=universal', f'controller={kind}', 'sim.backend=mujoco')
    exp = train.make_experiment(cfg)
    g = exp.controller.init(jax.random.PRNGKey(1), 8)
    angles = jax.random.uniform(jax.random.PRNGKey(2), (8, 4, 2), minval=-0.6, maxval=0.9)
    params = jax.vmap(exp.controller.prepare)(g)
    want = jax.vmap(exp.controller.act, in_axes=(0, None, 0))(params, 0.0, angles)
    got = exp.sim.policy(jax.tree.map(np.asarray, params), 0.0, np.asarray(angles))
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-5, atol=1e-5)


def rotation_module(layout, w=2.0):
  """A universal-hip module inside §4.1's initial range (|w| ≤ 2, biases 0, slopes 1) that
  turns its leg round a cycle, as the hand trot does: pitch pushes back while the roll's
  input is below 0, roll lifts while the pitch's is above 0 (benchmarks/universal_probe.py)."""
  H, I = layout.hidden, layout.n_inputs
  per_out = H * (I + 3) + 2
  g = np.zeros(layout.n_joints * per_out, np.float32)
  for j, (src, sign) in enumerate(((1, -1.0), (0, 1.0))):  # pitch ← −roll, roll ← +pitch
    o = j * per_out
    w1 = np.zeros((H, I), np.float32)
    w1[0, src], w1[1, src] = sign * w, -sign * w  # own leg: input block 0
    g[o : o + H * I] = w1.ravel()
    g[o + H * I + H : o + H * I + 2 * H] = 1.0
    g[o + H * I + 2 * H : o + H * I + 3 * H] = (w, -w)
    g[o + per_out - 1] = 1.0
  return g[None]


def test_a_leg_cycle_at_the_papers_initial_weights_needs_range_inputs():
  """Issue 18 item 4: on raw radians a limited joint's input spans under 0.8 rad, so a
  module of initial-size weights switches nowhere inside the range and the legs stay put;
  mapped onto (−π, π] like a hinge's, the same genome swings every joint through its range."""
  moved = {}
  for scale in ('raw', 'range'):
    cfg = compose(
      'experiment=universal',
      f'++controller.input_scale={scale}',
      'sim.backend=mujoco',
      'sim.episode_s=5.0',
      'sim.threads=1',
    )
    exp = train.make_experiment(cfg)
    traj = mujoco_cpu.record(exp.sim, rotation_module(exp.controller.layout), every=10)
    a = traj.angles[0, 25:]  # the last 2.5 s: (T, legs, joints)
    moved[scale] = np.ptp(a, axis=0) / np.radians([60.0, 45.0])  # share of each range swept
  assert moved['raw'].max() < 0.05
  assert moved['range'].min() > 0.8
