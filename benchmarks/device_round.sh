#!/usr/bin/env bash
# One GPU round (benchmarks/RESULTS.md): the harness, then training at the paper's settings.
# Everything lands in $OUT/r (tarred after each piece, so a cut-off round keeps what it did).
export PYTHONUNBUFFERED=1
R=/tmp/r; mkdir -p $R
pack() { tar czf $OUT/results.tgz -C /tmp r; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $R/gpu.txt
python3 -c "import jax, jaxlib, mujoco; print(jax.__version__, jaxlib.__version__, mujoco.__version__, jax.devices())" >> $R/gpu.txt 2>&1
pack
timeout ${T_BENCH:-200} python3 -m mjxevo.cli bench --steps 1000 --sizes 200,2000,4000 --cpu-sizes 200,2000 \
  --mjx-cpu-sizes 200 --json $R/bench.json 2>&1 | grep -v -i warp | tee $R/bench.log; pack
train() {  # name timeout overrides...
  local name=$1 t=$2; shift 2
  timeout $t python3 -m mjxevo.cli train "$@" run.generations_per_call=1 run.progress=false \
    hydra.run.dir=$R/$name 2>&1 | grep -v -i warp | tee $R/$name.log; pack
}
train mod1 ${T1:-80} experiment=flat controller=modular seeds=[0] generations=3
train mod10 ${T2:-90} experiment=flat controller=modular seeds=[0,1,2,3,4,5,6,7,8,9] generations=2
train non10 ${T2:-90} experiment=flat controller=nonmodular seeds=[0,1,2,3,4,5,6,7,8,9] generations=2
train non1 ${T1:-70} experiment=flat controller=nonmodular seeds=[0] generations=2
for e in ${EXPS:-bumps hexapod universal}; do train ${e}1 ${T3:-60} experiment=$e controller=modular seeds=[0] generations=1; done
