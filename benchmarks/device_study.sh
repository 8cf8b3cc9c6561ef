#!/usr/bin/env bash
# One piece of the reproduction study on a GPU machine (benchmarks/reproduction/, README):
# continues the study folder $STUDY within $BUDGET seconds, then packs it, with the log and
# JAX's persistent compilation cache, into $OUT. Back on the developer's machine:
#   tar xzf study.tgz            # the study folder, at its path in the repository
#   tar xzf cache.tgz            # .jaxcache/ (git-ignored), carried to the next piece
# A piece ends at a checkpoint; a killed one loses the generations since its last one.
set -u
export PYTHONUNBUFFERED=1 JAX_DEFAULT_MATMUL_PRECISION=highest
STUDY=${STUDY:-benchmarks/reproduction/study}
BUDGET=${BUDGET:-500}
export JAX_COMPILATION_CACHE_DIR=${CACHE:-$PWD/.jaxcache}
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=0
mkdir -p "$JAX_COMPILATION_CACHE_DIR"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
pack() {
  tar czf "$OUT/study.tgz" "$STUDY"
  tar czf "$OUT/cache.tgz" -C "$(dirname "$JAX_COMPILATION_CACHE_DIR")" \
    "$(basename "$JAX_COMPILATION_CACHE_DIR")"
}
python3 -m mjxevo.cli study study.dir="$STUDY" study.budget_s="$BUDGET" "$@" 2>&1 \
  | grep -v -i -E 'warp|cuda_dnn|absl' | tee "$OUT/study.log"
pack
du -sh "$STUDY" "$JAX_COMPILATION_CACHE_DIR" "$OUT"/*.tgz
