# §4.1: 60 s episodes at 0.01 s; MJX solver settings (see benchmarks/NOTES.md).
backend: mjx
dt: 0.01
episode_s: 60.0
solver: newton
iterations: 4
ls_iterations: 4  # linesearch=mjx only: a cap; the search stops at its tolerance first (NOTES.md §2b)
linesearch: exact  # exact: sim/solver.py, 3× as fast on the GPU; mjx: MJX's zoom search (NOTES.md §2c)
linsolve: auto  # linesearch=exact: the step's SPD solves; auto: block4 on a GPU, elimination on a CPU (NOTES.md §2e)
broadphase: walls  # bumps: each geom's candidate wall segments by arithmetic (sim/walls.py); mjx: MJX's sort
integrator: implicitfast
cone: pyramidal
fitness: final
diverge_speed: 100.0
diverge_height: 10.0
unroll: 1
threads: 0
