#!/usr/bin/env bash
# One piece of the reproduction study on a GPU machine (benchmarks/reproduction/, README):
# continues the study folder $STUDY within $BUDGET seconds, then packs it, with the log, into
# $OUT: the study as study.tgz.00, .01, … (a file comes back only under 16 MiB). Back on the
# developer's machine, before any other device call (each call's copy of the working tree
# replaces the device's study folder with this machine's):
#   rm -rf benchmarks/reproduction/study && cat /work/.device/N/study.tgz.* | tar xz
# (the folder as the piece left it: it prunes old checkpoints). Arguments go to `mjxevo
# study`: `'study.only=[flat]'` gives a short budget to one job alone (not
# `study.experiments=`, which would rewrite the study's list, which the report follows).
# PACK_CACHE=1 packs JAX's persistent compilation cache too (cache.tgz.*; extract the same
# way, carry .jaxcache): it saves about 10 s of compile per job and piece, and counts toward
# the 64 MiB a call may carry. A piece ends at a checkpoint; a killed one loses the
# generations since its last one.
#
# What travels: the working tree (the study folder included) and the carried wheels, 64 MiB
# a call; here, before the call:
#   git ls-files -coz --exclude-standard | xargs -0 du -cb | tail -1; du -sb .whl
# The study needs no rendering, so its wheels can leave out mujoco-studio, pyopengl,
# glfw and tensorboardx (mujoco imports its renderers only if they are there; a toy study
# and its report run without them: NOTES §4c), and MJX's own test models (read only by its
# tests: NOTES §4f), 13 MB instead of 30; from about generation 250 the call fits only so:
#   mkdir -p .whl-study && cp .whl/*.whl .whl-study/ && echo /.whl-study/ >> .git/info/exclude
#   rm .whl-study/{mujoco_studio,pyopengl,glfw,tensorboardx}-*.whl    # carry .whl-study
#   zip -q -d .whl-study/mujoco_mjx-*.whl 'mujoco/mjx/test_data/*'
set -u
export PYTHONUNBUFFERED=1 JAX_DEFAULT_MATMUL_PRECISION=highest
STUDY=${STUDY:-benchmarks/reproduction/study}
BUDGET=${BUDGET:-520}
# Of the budget, kept for the robust evaluation after a piece's last share: below the study's
# default of 60 s, which left most of it unused (NOTES §4f). RESERVE=10 for a short piece
# that reaches no robust generation.
RESERVE=${RESERVE:-35}
export JAX_COMPILATION_CACHE_DIR=${CACHE:-$PWD/.jaxcache}
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=0
mkdir -p "$JAX_COMPILATION_CACHE_DIR"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
pack() {  # $1: the archive's name under $OUT; the rest: tar's arguments
  local name=$1
  shift
  tar czf - "$@" | split -b 15M -d - "$OUT/$name."
}
python3 -m mjxevo.cli study study.dir="$STUDY" study.budget_s="$BUDGET" study.reserve_s="$RESERVE" "$@" 2>&1 \
  | grep -v -i -E 'warp|cuda_dnn|absl' | tee "$OUT/study.log"
pack study.tgz "$STUDY"
if [[ ${PACK_CACHE:-0} == 1 ]]; then
  pack cache.tgz -C "$(dirname "$JAX_COMPILATION_CACHE_DIR")" "$(basename "$JAX_COMPILATION_CACHE_DIR")"
fi
du -sh "$STUDY" "$JAX_COMPILATION_CACHE_DIR"
ls -l "$OUT"
