#!/usr/bin/env bash
# Issue 21 on one GPU, in one call of at most ~9 minutes: is the step repeatable with the
# fixed-order tree sums (sim.deterministic, sim/deterministic.py), what do they cost, and
# how does MuJoCo Warp (sim.backend=warp) compare. Through the device tool, after the
# wheels' install line (shared/tools/device-wheels), e.g.
#   bash benchmarks/device_step21.sh                    # flat, 1,000 steps
#   EXP=bumps STEPS=500 bash benchmarks/device_step21.sh
# and on a CPU at toy size (a check of the script, not a measurement):
#   JAX_PLATFORMS=cpu SIZES=8 SIZES_B=8 STEPS=20 bash benchmarks/device_step21.sh
# Each piece is one process (python -m benchmarks.step21) under its own timeout; every row
# is appended to $OUT/step21/rows.jsonl as it is measured, the table (table.md) is rewritten
# and everything re-tarred after each piece, and a piece that would end past $BUDGET seconds
# is skipped, so a cut-off call keeps what it did. No JAX compilation cache unless a piece
# asks for one: two processes must compile (and autotune) for themselves.
#   plain-a, det-a: sim.deterministic=off / on at $SIZES robots (speed, compile, digest)
#   plain-b, det-b: a second process of each at $SIZES_B (digests across processes)
#   warp, warp-b:   sim.backend=warp (fixed sums: MuJoCo Warp's opt.deterministic), when
#                   warp-lang imports; its solver at the model's caps (sim.iterations)
#   det-cache-a/b:  det in two processes sharing a compilation cache (the study's resumes)
#   det-tune0-a/b:  det with XLA's autotuning off (--xla_gpu_autotune_level=0)
set -u
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/device_step21}
R=$OUT/step21; mkdir -p "$R"
EXP=${EXP:-flat}
STEPS=${STEPS:-1000}
SIZES=${SIZES:-200,2000,4000}
SIZES_B=${SIZES_B:-200,2000}
BUDGET=${BUDGET:-520}  # seconds of this script; the device tool's limit is 600
ROWS=$R/rows.jsonl
unset JAX_COMPILATION_CACHE_DIR
(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null \
  || echo "no GPU: $(uname -m)") > "$R/device.txt"
python3 -c "import jax, jaxlib, mujoco, importlib.metadata as m; print('jax', jax.__version__, \
'jaxlib', jaxlib.__version__, 'mujoco', mujoco.__version__, 'mujoco-mjx', m.version('mujoco-mjx'), \
jax.devices())" >> "$R/device.txt" 2>&1
WARP=$(python3 -c "import warp; print('warp-lang', warp.__version__)" 2>/dev/null | tail -1)
echo "${WARP:-warp-lang: not importable (sim.backend=warp skipped)}" >> "$R/device.txt"
date -u >> "$R/device.txt"
cat "$R/device.txt"
pack() {
  python3 -m benchmarks.step21 --table "$ROWS" > "$R/table.md" 2>/dev/null
  tar czf "$OUT/results.tgz" -C "$OUT" step21
}
quiet() { grep -v -i -e 'cuda_dnn' -e absl -e UserWarning -e warnings.warn -e 'iterations limit'; }

piece() {  # name timeout sizes [ENV=VALUE ...] -- overrides...
  local name=$1 t=$2 sizes=$3; shift 3
  local envs=()
  while [[ $# -gt 0 && $1 != -- ]]; do envs+=("$1"); shift; done
  [[ ${1:-} == -- ]] && shift
  if (( SECONDS + t > BUDGET )); then
    echo "== $name: skipped ($SECONDS s gone, it may take $t s of the $BUDGET)" | tee -a "$R/summary.log"
    return
  fi
  echo "== $name ($SECONDS s): ${envs[*]:-} $*" | tee -a "$R/summary.log"
  env ${envs[@]+"${envs[@]}"} timeout "$t" python3 -m benchmarks.step21 --label "$name" \
    --json "$ROWS" --sizes "$sizes" --steps "$STEPS" experiment="$EXP" "$@" 2>&1 | quiet \
    > "$R/$name.log"
  local rc=${PIPESTATUS[0]}
  (( rc == 124 )) && echo "$name: timed out after $t s (rows measured before are kept)" >> "$R/$name.log"
  grep -E '^step21 |Error|error|timed out' "$R/$name.log" | tail -6 | tee -a "$R/summary.log"
  pack
}

piece plain-a 150 "$SIZES" -- sim.deterministic=off
piece det-a 150 "$SIZES" -- sim.deterministic=on
piece plain-b 90 "$SIZES_B" -- sim.deterministic=off
piece det-b 90 "$SIZES_B" -- sim.deterministic=on
if [[ -n $WARP ]]; then
  piece warp 150 "$SIZES" -- sim.backend=warp sim.deterministic=off
  piece warp-det 60 200 -- sim.backend=warp sim.deterministic=on
  piece warp-det-b 60 200 -- sim.backend=warp sim.deterministic=on
fi
CACHE=$(mktemp -d)
piece det-cache-a 60 200 JAX_COMPILATION_CACHE_DIR="$CACHE" \
  JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 -- sim.deterministic=on
piece det-cache-b 45 200 JAX_COMPILATION_CACHE_DIR="$CACHE" \
  JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 -- sim.deterministic=on
piece det-tune0-a 60 200 XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_autotune_level=0" -- sim.deterministic=on
piece det-tune0-b 60 200 XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_autotune_level=0" -- sim.deterministic=on
pack
echo; cat "$R/table.md"
echo "done in $SECONDS s"
