"""Genome layout and the symmetry-tied builder (§3.3–3.4, Figure 5, eq. 1)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxevo import networks, symmetry
from mjxevo.config import CellSystemConfig
from mjxevo.robots.table import leg_names

LEGS = leg_names(4)
SYSTEM = symmetry.from_config(CellSystemConfig(), LEGS)
RHO = (1, 0, 3, 2)  # (1 2)(3 4), 0-based
TAU = (2, 3, 0, 1)  # (1 3)(2 4)


def layout(modular, joints=1):
  return networks.make_layout(SYSTEM, LEGS, joints, 2, modular)


def test_genome_sizes():
  # Per output: 2 hidden × (4 weights + bias + slope) + 2 weights + bias + slope = 16.
  assert layout(True).genome_size == 16
  assert layout(False).genome_size == 64
  assert layout(False).genome_size == 4 * layout(True).genome_size
  # Two-axis hips: 8 inputs, two outputs per module.
  assert layout(True, joints=2).genome_size == 2 * (2 * (8 + 3) + 2) == 48


def test_param_types_count():
  types = layout(True).param_types()
  assert np.bincount(types).tolist() == [8 + 2, 2 + 1, 2 + 1]  # weights, biases, slopes


def test_init_genomes_follow_the_paper():
  lay = layout(False)
  g = np.asarray(networks.init_genomes(jax.random.PRNGKey(0), lay, 500, 2.0))
  types = lay.param_types()
  w = g[:, types == networks.WEIGHT]
  assert w.min() >= -2 and w.max() <= 2 and abs(w.mean()) < 0.05 and w.std() > 1.1
  assert np.all(g[:, types == networks.BIAS] == 0)
  assert np.all(g[:, types == networks.SLOPE] == 1)


def act(lay, genome, angles):
  return networks.apply(lay, networks.build(lay, genome), angles)


def permute_legs(x, g):
  """(γ·x)_{γ(i)} = x_i: the state of leg i moves to leg γ(i)."""
  out = jnp.zeros_like(x)
  return out.at[np.asarray(g)].set(x)


@pytest.mark.parametrize('g', [RHO, TAU, tuple(np.asarray(RHO)[list(TAU)])])
def test_modular_network_is_equivariant(g):
  lay = layout(True)
  f = jax.jit(lambda gen, x: act(lay, gen, x))
  key = jax.random.PRNGKey(1)
  for i in range(20):
    k1, k2, key = jax.random.split(key, 3)
    genome = jax.random.normal(k1, (lay.genome_size,)) * 2
    x = jax.random.uniform(k2, (4, 1), minval=-np.pi, maxval=np.pi)
    np.testing.assert_allclose(
      f(genome, permute_legs(x, g)), permute_legs(f(genome, x), g), rtol=1e-6, atol=1e-6
    )


def test_nonmodular_network_is_not_equivariant_in_general():
  lay = layout(False)
  key = jax.random.PRNGKey(2)
  k1, k2 = jax.random.split(key)
  genome = jax.random.normal(k1, (lay.genome_size,)) * 2
  x = jax.random.uniform(k2, (4, 1), minval=-np.pi, maxval=np.pi)
  gap = jnp.abs(act(lay, genome, permute_legs(x, RHO)) - permute_legs(act(lay, genome, x), RHO))
  assert float(gap.max()) > 1e-2


def test_tiled_nonmodular_genome_is_the_modular_network():
  mod, non = layout(True), layout(False)
  genome = jax.random.normal(jax.random.PRNGKey(3), (mod.genome_size,))
  x = jax.random.uniform(jax.random.PRNGKey(4), (4, 1), minval=-3, maxval=3)
  np.testing.assert_allclose(act(mod, genome, x), act(non, jnp.tile(genome, 4), x), rtol=1e-6)


@pytest.mark.parametrize('joints', [1, 2])
def test_as_nonmodular_gives_the_same_network_value_for_value(joints):
  """A batch of modular and non-modular runs evaluates the modular genomes in the non-modular
  space (train.to_host)."""
  mod, non = layout(True, joints), layout(False, joints)
  genomes = jax.random.normal(jax.random.PRNGKey(5), (3, 2, mod.genome_size))
  wide = networks.as_nonmodular(mod, genomes)
  assert wide.shape == (3, 2, non.genome_size)
  for a, b in zip(networks.build(mod, genomes[1, 0]), networks.build(non, wide[1, 0])):
    np.testing.assert_array_equal(a, b)
  assert networks.as_nonmodular(non, wide) is wide


def test_module_is_a_two_layer_sigmoid_network():
  """Hand-computed first module of Figure 5b against the builder."""
  lay = layout(True)
  genome = np.asarray(jax.random.normal(jax.random.PRNGKey(5), (16,)))
  x = np.array([0.3, -1.2, 2.0, 0.7], np.float32)[:, None]
  W, b1, s1, w2, b2, s2 = (
    genome[:8].reshape(2, 4),
    genome[8:10],
    genome[10:12],
    genome[12:14],
    genome[14],
    genome[15],
  )
  sig = lambda z: 1 / (1 + np.exp(-z))  # noqa: E731
  h = sig(s1 * (W @ x[:, 0] + b1))  # cell 1 reads (x1, x2, x3, x4) in order
  expected = sig(s2 * (w2 @ h + b2))
  np.testing.assert_allclose(np.asarray(act(lay, genome, x))[0, 0], expected, rtol=1e-5)


def test_wrapped_inputs_make_full_turns_invisible():
  lay = layout(True)
  genome = jax.random.normal(jax.random.PRNGKey(6), (16,))
  x = jnp.array([[0.5], [1.0], [-2.0], [3.0]])
  np.testing.assert_allclose(act(lay, genome, x), act(lay, genome, x + 2 * np.pi * 3), atol=1e-5)


def test_build_rejects_wrong_genome_size():
  with pytest.raises(ValueError, match=r'expected \(16,\)'):
    networks.build(layout(True), jnp.zeros(15))


# Universal hips (§4.5): pitch ±30°, roll 0–45°, in radians.
RANGES = ((-np.radians(30), np.radians(30)), (0.0, np.radians(45)))


def test_joint_ranges_map_onto_the_hinges_input_chart():
  lay = networks.make_layout(SYSTEM, LEGS, 2, 2, True, RANGES)
  np.testing.assert_allclose(lay.input_offset, [0.0, np.radians(22.5)])
  np.testing.assert_allclose(
    lay.input_scale, [2 * np.pi / np.radians(60), 2 * np.pi / np.radians(45)]
  )
  # Each range's ends go to ∓π: a limited joint's input spans what a hinge's does.
  for (lo, hi), c, k in zip(RANGES, lay.input_offset, lay.input_scale):
    np.testing.assert_allclose(k * (np.array([lo, hi]) - c), [-np.pi, np.pi], rtol=1e-12)
  # No limited joint (the hinge robots), or no ranges: no map at all.
  assert networks.make_layout(SYSTEM, LEGS, 1, 2, True, (None,)).input_scale == ()
  assert networks.make_layout(SYSTEM, LEGS, 2, 2, True).input_scale == ()


@pytest.mark.parametrize('modular', [True, False])
def test_input_map_folded_into_the_first_layer_is_the_mapped_network(modular):
  """build folds k·(x − c) into w1 and b1: the same outputs as the raw network fed the
  mapped angles, for every cell (so both backends, which evaluate the Net, get it)."""
  raw = networks.make_layout(SYSTEM, LEGS, 2, 2, modular)
  mapped = networks.make_layout(SYSTEM, LEGS, 2, 2, modular, RANGES)
  key_g, key_x = jax.random.split(jax.random.PRNGKey(7))
  genome = jax.random.normal(key_g, (raw.genome_size,))
  u = jax.random.uniform(key_x, (4, 2))
  lo, hi = np.array(RANGES).T
  angles = lo + (hi - lo) * u
  fed = np.asarray(mapped.input_scale) * (angles - np.asarray(mapped.input_offset))
  np.testing.assert_allclose(act(mapped, genome, angles), act(raw, genome, fed), atol=2e-6)
  assert np.abs(fed).max() <= np.pi + 1e-6
