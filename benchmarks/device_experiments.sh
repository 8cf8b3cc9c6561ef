#!/usr/bin/env bash
# GPU round for issue 3 and issue 8 (benchmarks/RESULTS.md): pieces named in $PIECES run in
# order; everything lands in $OUT/results.tgz, re-packed after each piece so a cut-off round
# keeps what it did. Run through the device tool after the wheels' install line, e.g.
#   PIECES="info train1 profile flags" bash benchmarks/device_experiments.sh
export PYTHONUNBUFFERED=1
R=/tmp/r; mkdir -p $R
pack() { tar czf $OUT/results.tgz -C /tmp r; }
quiet() { grep -v -i -e warp -e 'UserWarning' -e 'warnings.warn'; }

train() {  # name timeout overrides...: compile apart, then one generation per call
  local name=$1 t=$2; shift 2
  echo "== train $name ($*)" | tee -a $R/summary.log; local t0=$SECONDS
  timeout $t python3 -m mjxevo.cli train "$@" \
    run.generations_per_call=1 run.progress=false hydra.run.dir=$R/$name 2>&1 | quiet \
    | tee $R/$name.log | tail -4 | tee -a $R/summary.log
  echo "$name: $((SECONDS - t0)) s wall" | tee -a $R/summary.log; pack
}
bench() {  # name timeout "XLA_FLAGS" bench-args...
  local name=$1 t=$2 flags=$3; shift 3
  echo "== bench $name XLA_FLAGS=$flags ($*)" | tee -a $R/summary.log
  XLA_FLAGS="$flags" timeout $t python3 -m mjxevo.cli bench "$@" --no-cpu --no-mjx-cpu \
    --json $R/bench-$name.json 2>&1 | quiet | tee $R/bench-$name.log | tail -4 | tee -a $R/summary.log
  pack
}
CB_WHILE=--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE

for piece in ${PIECES:-info train1}; do case $piece in
info)
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee $R/gpu.txt
  python3 -c "import jax, jaxlib, mujoco; print(jax.__version__, jaxlib.__version__, mujoco.__version__, jax.devices())" 2>&1 | tee -a $R/gpu.txt
  date -u | tee -a $R/gpu.txt; pack ;;
train1)  # issue 3: one seed at the paper's settings (population 200, 60 s, 6,000 steps)
  for e in ${EXPS:-hexapod universal bumps}; do
    train ${e}-mod1 ${T1:-150} experiment=$e controller=modular seeds=[0] generations=2 ${TOVR:-}
  done ;;
train10)  # Figure 6's unit: 10 seeds in one call
  for c in ${CTRLS:-modular nonmodular}; do for e in ${EXPS:-hexapod universal bumps}; do
    train ${e}-${c}10 ${T10:-150} experiment=$e controller=$c seeds=[0,1,2,3,4,5,6,7,8,9] generations=2 ${TOVR:-}
  done; done ;;
pair)  # Figure 6's unit with both evolved controllers in one call (controller=pair): 2 × 10 seeds
  for e in ${EXPS:-flat bumps hexapod universal}; do
    train ${e}-pair10 ${T10:-150} experiment=$e controller=pair seeds=[0,1,2,3,4,5,6,7,8,9] generations=2 ${TOVR:-}
  done ;;
profile)  # issue 8: kernels per step, busy against wall time, by stage and source line
  for e in ${PEXPS:-flat}; do
    echo "== profile $e" | tee -a $R/summary.log
    timeout ${TP:-120} python3 -m benchmarks.profile_step experiment=$e ${POVR:-} --robots ${PROBOTS:-200,2000} \
      --steps 200 --json $R/profile-$e.json --hlo $R/hlo-$e 2>&1 | quiet | tee $R/profile-$e.log \
      | head -60 | tee -a $R/summary.log
    pack
  done ;;
flags)  # issue 8: XLA's command buffers (CUDA graphs) around the while loops
  bench base ${TB:-90} "" --steps 1000 --sizes 200,2000
  bench cbwhile ${TB:-90} "$CB_WHILE" --steps 1000 --sizes 200,2000
  bench nocb ${TB:-90} "--xla_gpu_enable_command_buffer=" --steps 1000 --sizes 200,2000
  bench ls4 ${TB:-90} "" sim.linesearch=mjx sim.ls_iterations=4 --steps 1000 --sizes 200,2000
  bench ls4cb ${TB:-90} "$CB_WHILE" sim.linesearch=mjx sim.ls_iterations=4 --steps 1000 --sizes 200,2000 ;;
ls8)  # the step as of the H100 round (MJX's line search, cap 8), on this machine
  bench ls8 ${TB:-90} "" sim.linesearch=mjx sim.ls_iterations=8 --steps 1000 --sizes 200,2000 ;;
exact)  # issue 8: sim.linesearch=exact (sim/solver.py) against MJX's line search, same machine
  bench ls4 ${TB:-90} "" sim.linesearch=mjx --steps 1000 --sizes 200,2000,4000
  bench exact ${TB:-90} "" sim.linesearch=exact --steps 1000 --sizes 200,2000,4000
  bench exact-sphere ${TB:-90} "" sim.linesearch=exact robot.foot=sphere --steps 1000 --sizes 200,2000,4000 ;;
linsolve)  # issue 8: how the step's SPD systems are solved, with linesearch=exact (NOTES §2c, §2e)
  for ls in ${LINSOLVES:-elimination block2 block3 block4}; do
    bench exact-$ls ${TB:-90} "" sim.linesearch=exact sim.linsolve=$ls --steps 1000 --sizes 200,2000,4000
  done ;;
bumps)  # issue 8: the bumps' collision (sim/walls.py) and contact slots (NOTES §2e)
  bench bumps-old ${TB:-90} "" experiment=bumps sim.broadphase=mjx terrain.contacts_per_leg=6 --steps 1000 --sizes 200,2000
  bench bumps-walls6 ${TB:-90} "" experiment=bumps terrain.contacts_per_leg=6 --steps 1000 --sizes 200,2000
  bench bumps-default ${TB:-90} "" experiment=bumps --steps 1000 --sizes 200,2000 ;;
wide)  # issue 8: each experiment at 2,000 and 4,000 robots (both controllers of Figure 6 in one call)
  for e in ${WEXPS:-bumps hexapod universal}; do
    bench wide-$e ${TB:-90} "" experiment=$e ${WOVR:-} --steps 1000 --sizes 2000,4000
  done ;;
peer)  # the CPU MuJoCo peer on all host cores, same work as the MJX rows
  echo "== peer" | tee -a $R/summary.log
  timeout ${TB:-90} python3 -m mjxevo.cli bench ${PEEROVR:-} --steps 1000 --sizes 200,2000,4000 \
    --no-mjx-cpu --json $R/bench-peer.json 2>&1 | quiet | tee $R/bench-peer.log \
    | tail -6 | tee -a $R/summary.log; pack ;;
determinism)  # NOTES.md §2g: the same program twice, without and with deterministic ops
  for run in plain-a plain-b det-a det-b; do  # deterministic ops may be slow: longer limit
    case $run in det*) bench $run ${TDET:-180} --xla_gpu_deterministic_ops=true --steps ${DSTEPS:-1000} --sizes ${DSIZES:-200,2000} ;;
      *) bench $run ${TB:-90} "" --steps ${DSTEPS:-1000} --sizes ${DSIZES:-200,2000} ;; esac
  done
  for run in plain-a plain-b det-a det-b; do  # fitness digest (across processes), repeats
    python3 -c "import json, sys; rows = json.load(open(sys.argv[1]))['rows']; print(sys.argv[2], [(x['robots'], x['fitness_sha1'], x['repeats_identical'], round(x['mean_fitness'], 5), round(x['robot_steps_per_s'] / 1e6, 3)) for x in rows])" \
      $R/bench-$run.json $run 2>/dev/null || echo "$run: no result"
  done | tee -a $R/summary.log; pack ;;
diverge)  # issue 8: 10,000 random genomes × 6,000 steps, divergence count
  for e in ${DEXPS:-flat hexapod universal bumps}; do
    bench diverge-$e ${TD:-120} "${DFLAGS:-}" experiment=$e ${DOVR:-} --steps 6000 --sizes 10000 --repeats 1
  done ;;
esac; done
pack
