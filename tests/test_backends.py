"""MJX against the C engine (mujoco.batch), and the CPU MuJoCo backend itself.

The reference is CPU MuJoCo at MuJoCo's default, converged solver settings (iterations 100,
ls_iterations 50); MJX runs at the project's settings (configs/sim/default.yaml). Issue 8's
criteria: the hand-designed controller's fitness within 5%, the mean fitness of 200 random
genomes within 5%, and a Spearman rank correlation above 0.9 over them. benchmarks/NOTES.md
holds the measured agreement at each setting tried.

The step is the C engine's (float64 MJX tracks mj_step to 1e-12 over 5 s episodes); what keeps
float32 MJX from the random-genome criteria is mirror symmetry. A modular genome drives a
left-right symmetric robot symmetrically, the C engine's float64 keeps that symmetry exactly,
and float32 rounding breaks it; a symmetry-broken robot travels farther. The C engine given
noise of float32 size misses the criteria against itself (test_c_engine_under_float32_noise).
"""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import mujoco.batch
import numpy as np
import pytest
from conftest import small_config
from mujoco import mjx

from mjxevo import evaluate, train
from mjxevo.robots import table
from mjxevo.sim import mjx_rollout, mjx_step, mujoco_cpu

REF_ITERATIONS, REF_LS_ITERATIONS = 100, 50


def spearman(a, b) -> float:
  """Rank correlation from numpy ranks (ties broken by order; scipy need not be present)."""

  def rank(x):
    r = np.empty(len(x))
    r[np.argsort(x, kind='stable')] = np.arange(len(x))
    return r

  return float(np.corrcoef(rank(np.asarray(a)), rank(np.asarray(b)))[0, 1])


def reference(exp) -> mujoco_cpu.CpuSimulator:
  """CPU MuJoCo on the same robot at MuJoCo's default solver settings."""
  m = table.compile_model(exp.spec)
  m.opt.iterations, m.opt.ls_iterations = REF_ITERATIONS, REF_LS_ITERATIONS
  return mujoco_cpu.make_simulator(exp.sim.episode, exp.spec, exp.controller, m)


def make_exp(kind='modular', episode_s=5.0, **sim):
  return train.make_experiment(
    small_config(controller={'kind': kind}, sim={'episode_s': episode_s, **sim})
  )


def mjx_fitness(exp, genomes):
  out = jax.jit(lambda g: mjx_rollout.evaluate(exp.sim, g))(jnp.asarray(genomes))
  return jax.tree.map(np.asarray, out)


# ----------------------------------------------------------------------------- one step


def _clamped_state():
  """A robot in the air (no contacts) with three of its four servos clamped."""
  exp = make_exp()
  m = table.compile_model(exp.spec)
  d = mujoco.MjData(m)
  d.qpos[2] = 2.0
  d.qvel[6:] = [0.5, -0.5, 0.0, 1.0]
  d.ctrl[:] = [6.0, -6.0, 0.5, 6.0]  # kv·(ctrl − qvel): 44, −44, 4, 40 N·m; limit 12
  mujoco.mj_forward(m, d)
  assert np.sum(np.abs(d.actuator_force) >= 12.0 - 1e-9) == 3
  return exp, m, d


def test_physics_step_matches_c_engine_with_clamped_servos():
  """implicitfast with saturated, force-limited servos: the corrected step is the C step."""
  exp, m, d = _clamped_state()
  ours = jax.jit(exp.sim.step)(mjx.put_model(m), mjx.put_data(m, d))
  mujoco.mj_step(m, d)
  np.testing.assert_allclose(np.asarray(ours.qvel), d.qvel, atol=2e-4)
  np.testing.assert_allclose(np.asarray(ours.qpos), d.qpos, atol=2e-6)


def test_fwd_velocity_is_mjx_s():
  """mjx_step.fwd_velocity only adds a barrier before rne: MJX's results, on a moving
  robot (body turning, legs swinging)."""
  from mujoco.mjx._src import forward as mjx_forward
  from mujoco.mjx._src import smooth

  exp, m, d = _clamped_state()
  d.qvel[:6] = [0.3, -0.2, 0.1, 0.7, -0.4, 0.5]
  mx, dx = mjx.put_model(m), mjx.put_data(m, d)
  dx = smooth.com_pos(mx, smooth.kinematics(mx, dx))
  dx = smooth.transmission(mx, smooth.crb(mx, dx))
  ours = jax.jit(mjx_step.fwd_velocity)(mx, dx)
  theirs = jax.jit(mjx_forward.fwd_velocity)(mx, dx)
  assert np.abs(np.asarray(theirs.qfrc_bias)).max() > 1.0  # Coriolis and gravity act
  for f in ('qfrc_bias', 'qfrc_passive', 'cvel', 'cdof_dot'):
    np.testing.assert_allclose(
      getattr(ours, f), getattr(theirs, f), rtol=1e-6, atol=1e-6, err_msg=f
    )


@pytest.mark.slow
def test_plain_mjx_step_differs_with_clamped_servos():
  """The bug physics_step corrects: mjx.step keeps −kv of clamped servos in the implicit
  solve (order 1 rad/s in one step). When this fails, MJX is fixed: drop physics_step."""
  exp, m, d = _clamped_state()
  plain = jax.jit(mjx.step)(mjx.put_model(m), mjx.put_data(m, d))
  mujoco.mj_step(m, d)
  assert np.max(np.abs(np.asarray(plain.qvel) - d.qvel)) > 0.1


def _sliding_state():
  """Four feet on the ground, legs 6–9° off vertical (MJX's own frame is the fixed one
  below 30°), the body sliding and turning so that friction acts; servos unclamped."""
  exp = make_exp()
  m = table.compile_model(exp.spec)
  m.opt.iterations, m.opt.ls_iterations = REF_ITERATIONS, REF_LS_ITERATIONS
  d = mujoco.MjData(m)
  d.qpos[7:] = [0.4, 0.4, -0.3, -0.3]
  for _ in range(150):  # settles on its feet
    mujoco.mj_step(m, d)
  d.qvel[0:2], d.qvel[5] = [0.3, 0.1], 0.5
  d.ctrl[:] = [0.5, -0.25, 0.25, -0.5]
  mujoco.mj_forward(m, d)
  assert d.ncon == 4 and np.all(np.abs(d.actuator_force) < 11.0)
  return exp, m, d


def test_contact_frames_are_the_c_engine_s():
  """Capsule–plane tangents along the capsule axis' projection, as mjc_PlaneCapsule."""
  exp, m, d = _sliding_state()
  ours = jax.jit(mjx_step.forward)(mjx.put_model(m), mjx.put_data(m, d))
  c = ours._impl.contact
  active = np.flatnonzero(np.asarray(c.dist) < 0)
  assert len(active) == d.ncon
  for i, k in enumerate(active):  # both list contacts in geom order
    assert tuple(np.asarray(c.geom[k])) == (d.contact.geom1[i], d.contact.geom2[i])
    np.testing.assert_allclose(np.asarray(c.frame[k]).ravel(), d.contact.frame[i], atol=1e-6)
  tangent = d.contact.frame[:, 3:6]  # 0.98 along x: MJX's fixed frame would be (0, 1, 0)
  assert np.all(np.abs(tangent[:, 0]) > 0.95)


def test_physics_step_matches_c_engine_in_contact():
  """Sliding feet: the corrected step is the C step to float32 round-off (measured 4e-7
  rad/s); mjx.step, whose pyramids are turned by 8–11° (mod 90°), is 0.03 rad/s off."""
  exp, m, d = _sliding_state()
  mx, dx = mjx.put_model(m), mjx.put_data(m, d)
  ours, plain = jax.jit(exp.sim.step)(mx, dx), jax.jit(mjx.step)(mx, dx)
  mujoco.mj_step(m, d)
  assert np.max(np.abs(np.asarray(ours.qvel) - d.qvel)) < 1e-5
  assert np.max(np.abs(np.asarray(plain.qvel) - d.qvel)) > 0.01


@pytest.mark.slow
def test_float64_step_tracks_c_engine_over_an_episode():
  """In float64 the step is the C step: 5 s of a random genome stay within 1e-9 of mj_step
  (measured 1e-12), where float32 parts at 1e-6 within a second."""
  exp = make_exp()
  cpu = mujoco_cpu.make_simulator(exp.sim.episode, exp.spec, exp.controller)
  genome = exp.controller.init(jax.random.PRNGKey(0), 1)
  params = jax.tree.map(np.asarray, jax.vmap(exp.controller.prepare)(genome))
  m = table.compile_model(exp.spec)
  m.opt.iterations, m.opt.ls_iterations = REF_ITERATIONS, REF_LS_ITERATIONS
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  with jax.enable_x64(True):
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    step = jax.jit(exp.sim.step)
    worst, touching = 0.0, 0
    for _ in range(500):
      d.ctrl[:] = cpu.policy(params, 0.0, d.qpos[cpu.qpos_adr][None].astype(np.float32))[0]
      mujoco.mj_step(m, d)
      touching += d.ncon > 0
      ctrl = cpu.policy(params, 0.0, np.asarray(dx.qpos)[cpu.qpos_adr][None].astype(np.float32))
      dx = step(mx, dx.replace(ctrl=jnp.asarray(ctrl[0], jnp.float64)))
      worst = max(worst, float(np.max(np.abs(np.asarray(dx.qpos) - d.qpos))))
  assert touching > 300  # most of the steps had feet on the ground
  assert worst < 1e-9, worst


# ----------------------------------------------------------------------------- episodes


@pytest.fixture(scope='module')
def random_agreement():
  """200 random genomes (§4.1 initial population), 5 s, MJX vs the converged C engine."""
  exp = make_exp(episode_s=5.0)
  g = np.asarray(exp.controller.init(jax.random.PRNGKey(0), 200))
  return mjx_fitness(exp, g), mujoco_cpu.evaluate(reference(exp), g)


def test_hand_controller_agrees():
  exp = make_exp('hand', episode_s=10.0)
  ours = mjx_fitness(exp, np.zeros((1, 0), np.float32)).fitness[0]
  ref = evaluate.evaluate_genomes(
    dataclasses.replace(exp, sim=reference(exp)), np.zeros((1, 0), np.float32)
  )
  ref = ref['fitness'][0]
  assert ref > 1.0  # it walks
  assert abs(ours / ref - 1) < 0.05, (ours, ref)


def test_random_genomes_no_divergence(random_agreement):
  ours, ref = random_agreement
  assert not ours.diverged.any() and not ref.diverged.any()


def test_random_genomes_distribution_close(random_agreement):
  """What holds at 5 s: measured mean ratio 1.17, Spearman 0.82 (benchmarks/NOTES.md §1)."""
  ours, ref = random_agreement
  assert 1.0 < ours.fitness.mean() / ref.fitness.mean() < 1.3
  assert spearman(ours.fitness, ref.fitness) > 0.75


@pytest.mark.xfail(
  strict=True,
  reason='float32 breaks the mirror symmetry that the C engine '
  'keeps in float64; symmetric random genomes then travel farther (measured '
  '5 s: ratio 1.17, Spearman 0.82). Float64 MJX passes: '
  'test_float64_mjx_meets_issue_criteria',
)
def test_random_genomes_agree_issue_criteria(random_agreement):
  ours, ref = random_agreement
  assert abs(ours.fitness.mean() / ref.fitness.mean() - 1) < 0.05
  assert spearman(ours.fitness, ref.fitness) > 0.9


@pytest.mark.slow
def test_float64_mjx_meets_issue_criteria():
  """The issue's criteria, 200 random genomes × 10 s, met by MJX in float64 at a converged
  solver (iterations 8, ls 16; measured ratio 0.995, Spearman 0.950; ~2 min on 2 cores).
  At 4/8 the solver is not converged, in float64 too (0.947, 0.80), as the C engine's."""
  with jax.enable_x64(True):
    exp = make_exp(episode_s=10.0, iterations=8, ls_iterations=16)
    g = np.asarray(exp.controller.init(jax.random.PRNGKey(0), 200))
    ours = mjx_fitness(exp, g)
  ref = mujoco_cpu.evaluate(reference(exp), g)
  assert not ours.diverged.any() and not ref.diverged.any()
  assert abs(ours.fitness.mean() / ref.fitness.mean() - 1) < 0.05
  assert spearman(ours.fitness, ref.fitness) > 0.9


def _noisy_c_fitness(sim: mujoco_cpu.CpuSimulator, genomes, eps: float):
  """mujoco_cpu.evaluate's episode (no divergence test) with relative noise of size eps
  added to every velocity every step, from a fixed seed."""
  n = len(genomes)
  params = jax.tree.map(np.asarray, jax.jit(jax.vmap(sim.controller.prepare))(genomes))
  b = mujoco.batch.Batch(sim.model, n, sim.threads)
  b.reset()
  qpos, qvel, ctrl = b.bind('qpos'), b.bind('qvel'), b.bind('ctrl')
  xy0 = qpos[:, :2].copy()
  rng = np.random.default_rng(0)
  for k in range(sim.episode.steps):
    qvel[:] += eps * rng.standard_normal(qvel.shape) * (1.0 + np.abs(qvel))
    ctrl[:] = sim.policy(params, k * sim.episode.dt, qpos[:, sim.qpos_adr].astype(np.float32))
    b.step()
  return np.abs(qpos[:, :2] - xy0).max(1)


def test_c_engine_under_float32_noise():
  """Why float32 cannot meet the random-genome criteria (issue 8: mean within 5 %, Spearman
  above 0.9): the C engine misses them against itself when its velocities get noise of
  float32 size (1e-7 relative, every step), and meets them when the noise is 1e-13, so it
  is the size of the perturbation that decides, not the harness. The modular genomes are
  symmetric; float32-size noise breaks the symmetry of many of them within 10 s, and a
  symmetry-broken robot travels farther. 1e-13 is not nothing: chaos grows it too, and which
  few genomes it moves depends on the engine's build and the CPU, so the control asserts
  the criteria and the count of genomes moved, not agreement to the last rank (a Spearman
  above 0.99 held on one machine, not on another). Margins on both mujoco releases:
  benchmarks/NOTES.md §3."""
  exp = make_exp(episode_s=10.0)
  sim = reference(exp)
  g = np.asarray(exp.controller.init(jax.random.PRNGKey(0), 200))
  clean = mujoco_cpu.evaluate(sim, g)
  assert not clean.diverged.any()

  def moved(f):  # genomes whose distance changed by more than 10 %
    return int(np.sum(np.abs(f / clean.fitness - 1) > 0.1))

  f32 = _noisy_c_fitness(sim, g, 1e-7)
  assert f32.mean() / clean.fitness.mean() > 1.05  # the mean criterion missed: farther
  assert spearman(f32, clean.fitness) < 0.9  # and the rank criterion
  assert moved(f32) > 40  # of 200: symmetry broken in many
  f64 = _noisy_c_fitness(sim, g, 1e-13)
  assert abs(f64.mean() / clean.fitness.mean() - 1) < 0.05  # both criteria met
  assert spearman(f64, clean.fitness) > 0.9
  assert moved(f64) <= 10


@pytest.mark.slow
def test_paper_episode_agreement():
  """The paper's 60 s episodes (slow: ~3 min on 2 cores). The hand trot agrees; random
  genomes travel 1.9× as far on MJX as on the C engine (measured 1.91), and 1.87× as far on
  the C engine given float32-size noise: at 60 s nearly every symmetric gait has broken on
  MJX, so float32 MJX agrees with the noisy C engine, not with the exactly symmetric one."""
  exp = make_exp(episode_s=60.0)
  g = np.asarray(exp.controller.init(jax.random.PRNGKey(1), 200))
  ours, ref = mjx_fitness(exp, g), mujoco_cpu.evaluate(reference(exp), g)
  noisy = _noisy_c_fitness(reference(exp), g, 1e-7)
  hand = make_exp('hand', episode_s=60.0)
  h_ours = mjx_fitness(hand, np.zeros((1, 0), np.float32)).fitness[0]
  h_ref = mujoco_cpu.evaluate(reference(hand), np.zeros((1, 0), np.float32)).fitness[0]
  assert abs(h_ours / h_ref - 1) < 0.05
  assert ours.diverged.mean() < 0.001
  assert 1.6 < ours.fitness.mean() / ref.fitness.mean() < 2.2
  assert abs(ours.fitness.mean() / noisy.mean() - 1) < 0.1


# ----------------------------------------------------------------------------- CPU backend


def test_numpy_network_is_the_jax_network():
  for kind in ('modular', 'nonmodular'):
    exp = make_exp(kind, backend='mujoco')
    g = exp.controller.init(jax.random.PRNGKey(1), 16)
    angles = jax.random.uniform(
      jax.random.PRNGKey(2), (16, exp.spec.n_legs, exp.spec.n_joints), minval=-7, maxval=7
    )
    params = jax.vmap(exp.controller.prepare)(g)
    want = jax.vmap(exp.controller.act, in_axes=(0, None, 0))(params, 0.0, angles)
    got = exp.sim.policy(jax.tree.map(np.asarray, params), 0.0, np.asarray(angles))
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-5, atol=1e-5)


def test_cpu_divergence_scored_zero():
  exp = make_exp(episode_s=1.0, backend='mujoco')
  g = np.array(exp.controller.init(jax.random.PRNGKey(0), 3))
  g[1] = np.nan
  out = mujoco_cpu.evaluate(exp.sim, g)
  assert out.diverged.tolist() == [False, True, False]
  assert out.fitness[1] == 0 and np.all(out.fitness[[0, 2]] > 0)
  again = mujoco_cpu.evaluate(exp.sim, g[[0, 2]])  # the batch is reused and reset
  np.testing.assert_array_equal(again.fitness, out.fitness[[0, 2]])


def test_cpu_perturbed_starts_add_to_the_start_s_velocities():
  """evaluate(..., dqvel): the robust figure's starts (mjx_rollout.from_starts) on CPU
  MuJoCo. A zero perturbation is the plain episode to the bit; a push of the body along +x
  carries the robot forward, by no more than the push's speed times the episode."""
  exp = make_exp(episode_s=0.5, backend='mujoco')
  g = np.array(exp.controller.init(jax.random.PRNGKey(3), 3))
  nv = exp.sim.model.nv
  plain = mujoco_cpu.evaluate(exp.sim, g)
  zero = mujoco_cpu.evaluate(exp.sim, g, dqvel=np.zeros((3, nv)))
  np.testing.assert_array_equal(zero.final_xy, plain.final_xy)
  np.testing.assert_array_equal(zero.fitness, plain.fitness)
  push = np.zeros((3, nv))
  push[:, 0] = 0.4  # m/s: the free joint's first velocity, the body's along x
  pushed = mujoco_cpu.evaluate(exp.sim, g, dqvel=push)
  dx = pushed.final_xy[:, 0] - plain.final_xy[:, 0]
  assert np.all(dx > 0.01) and np.all(dx < 0.4 * 0.5), dx
  again = mujoco_cpu.evaluate(exp.sim, g)  # the batch is reset: no push left over
  np.testing.assert_array_equal(again.final_xy, plain.final_xy)


def test_train_on_cpu_mujoco():
  """backend=mujoco: the loop's interface (compile_step, run_call, EvoState) unchanged."""
  cfg = small_config(
    sim={'backend': 'mujoco', 'episode_s': 1.0}, evolution={'population': 8, 'generations': 3}
  )
  exp = train.make_experiment(cfg)
  assert isinstance(exp.sim, mujoco_cpu.CpuSimulator)
  results = []
  for _ in range(2):
    state = train.init_states(exp)
    compiled, secs = train.compile_step(exp, state, 3)
    results.append(train.run_call(compiled, state))
  res = results[0]
  assert secs >= 0 and res.seconds > 0
  assert set(res.metrics) == {'best', 'mean', 'std', 'diverged', 'champion_fitness'}
  for v in res.metrics.values():
    assert v.shape == (2, 3)
  assert np.all(np.diff(res.metrics['champion_fitness'], axis=1) >= 0)
  assert np.all(res.metrics['best'] > 0)
  assert res.state.generation.tolist() == [3, 3]
  assert res.state.population.shape == (2, 8, exp.controller.genome_size)
  for k in res.metrics:  # deterministic
    np.testing.assert_array_equal(res.metrics[k], results[1].metrics[k])


def test_eval_on_cpu_mujoco():
  cfg = small_config(controller={'kind': 'hand'}, sim={'backend': 'mujoco', 'episode_s': 3.0})
  out = evaluate.evaluate_config(cfg)
  assert out['backend'] == 'mujoco' and out['fitness'][0] > 0.3 and not out['diverged'][0]


# ----------------------------------------------------------------------------- versions


def test_one_supported_release_and_a_one_line_error_for_others(monkeypatch):
  """mjxevo.sim imports only with the mujoco / mujoco-mjx minor release that its private MJX
  code was checked against (benchmarks/NOTES.md §3), pyproject.toml's bounds; another gets
  one line naming what is installed, what is supported and the pip command."""
  import importlib.metadata as md
  import tomllib
  from pathlib import Path

  from mjxevo import sim

  monkeypatch.delenv('MJXEVO_ANY_MUJOCO', raising=False)
  sim.check_versions()  # the installed ones
  sim.check_versions({'mujoco': '4.1.2', 'mujoco-mjx': '4.1.0.dev3'})
  with pytest.raises(sim.UnsupportedVersion) as e:
    sim.check_versions({'mujoco': '4.0.1', 'mujoco-mjx': '3.17.0'})
  msg = str(e.value)
  assert '\n' not in msg and 'mujoco 4.0.1, mujoco-mjx 3.17.0' in msg
  assert msg.endswith("pip install 'mujoco>=4.1,<4.2' 'mujoco-mjx>=4.1,<4.2'")
  with pytest.raises(sim.UnsupportedVersion, match='installed: mujoco-mjx none'):
    sim.check_versions({'mujoco': '4.1.0'})
  with pytest.raises(ImportError):  # what an import guard catches
    sim.check_versions({'mujoco': '4.2.0', 'mujoco-mjx': '4.2.0'})
  pyproject = Path(__file__).parents[1] / 'pyproject.toml'
  deps = tomllib.loads(pyproject.read_text())['project']['dependencies']
  for dist, (lo, hi) in sim.SUPPORTED:
    assert f'{dist}>={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}' in deps
    assert lo <= sim._minor(md.version(dist)) < hi
