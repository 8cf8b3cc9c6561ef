"""Variants of the MJX step and of the compiled generation, timed one against another.

    python -m benchmarks.lean [--robots 64] [--steps 500] [--gens 5] [--only a,b] [--json PATH]

Each variant evaluates the same random genomes (quadruped, modular controller) and reports
compile seconds and robot-steps/s; `benchmarks/NOTES.md` holds the measured tables. A
variant is a function (cfg, robots, steps, gens) → (jitted fn, its argument, robot-steps).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjxevo import config, train
from mjxevo.sim import mjx_rollout


def _exp(steps, **sim):
  cfg = config.Config()
  cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, episode_s=steps * cfg.sim.dt, **sim))
  return train.make_experiment(cfg)


def _genomes(exp, n):
  return exp.controller.init(jax.random.PRNGKey(0), n)


def plain(mjx_step=False, **sim):
  """jit(vmap(episode)) of n genomes: the evaluation alone (mjx_step: uncorrected step)."""

  def make(n, steps, gens):
    exp = _exp(steps, **sim)
    s = exp.sim._replace(step=mjx.step) if mjx_step else exp.sim
    f = jax.jit(lambda g: mjx_rollout.evaluate(s, g))
    return f, _genomes(exp, n), n * steps

  return make


def trainstep(gens_per_call=None, donate=True, **sim):
  """train.make_step: vmap over 1 seed of scan over generations of (evaluate, advance)."""

  def make(n, steps, gens):
    g = gens_per_call or gens
    cfg = config.Config()
    cfg = cfg.replace(
      sim=dataclasses.replace(cfg.sim, episode_s=steps * cfg.sim.dt, **sim),
      evolution=dataclasses.replace(cfg.evolution, population=n),
    )
    exp = train.make_experiment(cfg)
    gen_fn = train.make_advance(exp)

    def one(state):
      out = mjx_rollout.evaluate(exp.sim, state.population)
      return gen_fn(state, out.fitness, out.diverged)

    def many(state):
      return jax.lax.scan(lambda s, _: one(s), state, None, length=g)

    f = jax.jit(jax.vmap(many), donate_argnums=0 if donate else ())
    state = train.init_states(exp)
    return f, state, n * steps * g

  return make


def makestep(gens_per_call):
  """train.make_step as it is now (one seed)."""

  def make(n, steps, gens):
    cfg = config.Config()
    cfg = cfg.replace(
      sim=dataclasses.replace(cfg.sim, episode_s=steps * cfg.sim.dt),
      evolution=dataclasses.replace(cfg.evolution, population=n),
    )
    exp = train.make_experiment(cfg)
    return (
      train.make_step([exp], exp, gens_per_call),
      (train.init_states(exp),),
      n * steps * gens_per_call,
    )  # a batch of one run

  return make


VARIANTS = {
  'make_step_1gen': makestep(1),
  'make_step_5gen': makestep(5),
  'plain': plain(),
  'plain_unroll2': plain(unroll=2),
  'plain_unroll4': plain(unroll=4),
  'train_1gen': trainstep(1),
  'train_5gen': trainstep(5),
  'train_5gen_nodonate': trainstep(5, donate=False),
  'plain_iter2_ls4': plain(iterations=2, ls_iterations=4),
  'plain_iter1': plain(iterations=1),
  'plain_cg': plain(solver='cg', linesearch='mjx'),
  'plain_mjx_step': plain(mjx_step=True),
  'plain_elliptic': plain(cone='elliptic', linesearch='mjx'),
  'plain_elliptic_16': plain(cone='elliptic', iterations=16, ls_iterations=16, linesearch='mjx'),
  'plain_unroll8': plain(unroll=8),
}


def measure(name, n, steps, gens, repeats=2):
  f, arg, work = VARIANTS[name](n, steps, gens)
  t = time.perf_counter()
  c = f.lower(arg).compile()
  compile_s = time.perf_counter() - t
  times = []
  for _ in range(repeats):
    a = jax.tree.map(jnp.copy, arg)  # donated variants consume their argument
    jax.block_until_ready(a)
    t = time.perf_counter()
    jax.block_until_ready(c(a))
    times.append(time.perf_counter() - t)
  return {
    'variant': name,
    'robots': n,
    'steps': steps,
    'robot_steps': work,
    'compile_s': compile_s,
    'run_s': min(times),
    'robot_steps_per_s': work / min(times),
    'device': jax.devices()[0].device_kind,
  }


def main(argv=None):
  p = argparse.ArgumentParser()
  p.add_argument('--robots', type=int, default=64)
  p.add_argument('--steps', type=int, default=500)
  p.add_argument('--gens', type=int, default=5)
  p.add_argument('--only', default='')
  p.add_argument('--repeats', type=int, default=2)
  p.add_argument('--json')
  a = p.parse_args(argv)
  names = [x for x in a.only.split(',') if x] or list(VARIANTS)
  rows = []
  for name in names:
    r = measure(name, a.robots, a.steps, a.gens, a.repeats)
    rows.append(r)
    print(
      f'{name:28} compile {r["compile_s"]:6.1f} s  {r["robot_steps_per_s"]:10.4g} robot-steps/s',
      flush=True,
    )
    if a.json:
      with open(a.json, 'w') as f:
        json.dump(rows, f, indent=1)
  return rows


if __name__ == '__main__':
  main(sys.argv[1:])
