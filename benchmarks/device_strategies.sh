#!/usr/bin/env bash
# One piece of the strategy comparison (benchmarks/strategies.py, issue 19) on a GPU machine:
# the paper's GA, OpenES, SNES and CMA-ES on the flat and universal robots, modular and
# non-modular, $SEEDS seeds each at the paper's budget (200 × 500, 60 s episodes), advanced
# within $BUDGET seconds from where $DIR's runs stand, then packed with the log and JAX's
# persistent compilation cache into $OUT. Back on the developer's machine:
#   tar xzf strategies.tgz       # the comparison folder, at its path in the repository
#   tar xzf cache.tgz            # .jaxcache/ (git-ignored), carried to the next piece
# A piece ends at a checkpoint; a killed one loses the generations since each run's last.
# The table (strategies.md), strategies.json and the figure (strategies.png) are rewritten
# at the end of every piece, from every run as it stands.
set -u
export PYTHONUNBUFFERED=1 JAX_DEFAULT_MATMUL_PRECISION=highest
DIR=${DIR:-benchmarks/strategies}
BUDGET=${BUDGET:-480}
SEEDS=${SEEDS:-10}
export JAX_COMPILATION_CACHE_DIR=${CACHE:-$PWD/.jaxcache}
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=0
mkdir -p "$JAX_COMPILATION_CACHE_DIR" "$DIR"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
python3 -m benchmarks.strategies --out "$DIR" --seeds "$SEEDS" --budget-s "$BUDGET" \
  run.generations_per_call=5 run.checkpoint_every=25 "$@" 2>&1 \
  | grep -v -i -E 'warp|cuda_dnn|absl' | tee "$OUT/strategies.log"
tar czf "$OUT/strategies.tgz" "$DIR"
tar czf "$OUT/cache.tgz" -C "$(dirname "$JAX_COMPILATION_CACHE_DIR")" \
  "$(basename "$JAX_COMPILATION_CACHE_DIR")"
cp "$DIR"/strategies.md "$DIR"/strategies.png "$OUT"/ 2>/dev/null
du -sh "$DIR" "$JAX_COMPILATION_CACHE_DIR" "$OUT"/*.tgz
