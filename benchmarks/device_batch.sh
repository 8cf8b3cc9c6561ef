#!/usr/bin/env bash
# Generation time of one batch against separate jobs (issue 19, item 3; README, "Many runs in
# one compiled call"): the same sweep of $SIGMAS mutation sigmas × $SEEDS seeds trained once
# under hydra/launcher=batched (one compiled generation for all its robots) and once under
# Hydra's basic launcher (one job after another), then a table of seconds per generation.
# On a GPU machine through the device tool ($OUT is its output folder), e.g.
#   bash benchmarks/device_batch.sh                      # flat, 3 sigmas × 10 seeds, paper size
#   EXP=bumps GENS=4 bash benchmarks/device_batch.sh sim.linsolve=block4
# and on a CPU at toy size:
#   JAX_PLATFORMS=cpu POP=8 EPISODE=0.3 SEEDS='[0,1]' GENS=2 bash benchmarks/device_batch.sh
# Everything lands in $OUT (default /tmp/device_batch): the two sweeps' folders, their logs,
# table.md and results.tgz. Compiles are reported apart from the generations they precede.
set -u
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/device_batch}
EXP=${EXP:-flat}
CTRL=${CTRL:-modular}
SIGMAS=${SIGMAS:-0.1,0.2,0.4}
SEEDS=${SEEDS:-[0,1,2,3,4,5,6,7,8,9]}
POP=${POP:-200}
EPISODE=${EPISODE:-60}
GENS=${GENS:-3}
T=${T:-540}  # seconds each sweep may take
R=$OUT/batch-bench; mkdir -p "$R"
(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null \
  || echo "no GPU: $(python3 -c 'import platform; print(platform.processor() or platform.machine())')") \
  > "$R/device.txt"
python3 -c "import jax; print(jax.__version__, jax.devices())" >> "$R/device.txt" 2>&1
date -u >> "$R/device.txt"
pack() { tar czf "$OUT/results.tgz" -C "$OUT" batch-bench; }
quiet() { grep -v -i -e warp -e cuda_dnn -e absl -e UserWarning -e warnings.warn; }

sweep() {  # name launcher-overrides...
  local name=$1; shift
  rm -rf "$R/$name"
  echo "== $name: $*" | tee -a "$R/summary.log"
  timeout "$T" python3 -m mjxevo.cli train --multirun "$@" experiment="$EXP" \
    controller="$CTRL" evolution.sigma="$SIGMAS" seeds="$SEEDS" population="$POP" \
    sim.episode_s="$EPISODE" generations="$GENS" run.generations_per_call=1 \
    run.progress=false run.checkpoint_every="$GENS" hydra.sweep.dir="$R/$name" \
    ${EXTRA[@]+"${EXTRA[@]}"} 2>&1 | quiet | tee "$R/$name.log" | grep -E 'mjxevo: (job|compiled|done)' \
    | tee -a "$R/summary.log"
  pack
}
EXTRA=("$@")
sweep batched hydra/launcher=batched
sweep separate

python3 - "$R" <<'EOF' | tee "$R/table.md"
import json, re, statistics, sys
from pathlib import Path
r = Path(sys.argv[1])

def seconds(sweep):
  """Per job folder: the seconds of each generation (metrics.jsonl: every seed's row of a
  generation carries its call's), and the compile seconds of the sweep's log, in order."""
  jobs = {}
  for d in sorted(p for p in (r / sweep).iterdir() if (p / 'metrics.jsonl').is_file()):
    rows = [json.loads(x) for x in (d / 'metrics.jsonl').read_text().splitlines()]
    jobs[d.name] = [next(x['seconds'] for x in rows if x['generation'] == g)
                    for g in sorted({x['generation'] for x in rows})]
  log = (r / f'{sweep}.log').read_text() if (r / f'{sweep}.log').is_file() else ''
  compiles = [float(x) for x in re.findall(r'compiled \d+ generation\(s\) per call in ([\d.]+) s', log)]
  return jobs, compiles

def per_gen(xs):  # the first generation after a compile warms the allocator up
  return statistics.median(xs[1:] if len(xs) > 1 else xs)

b, bc = seconds('batched')
s, sc = seconds('separate')
device = (r / 'device.txt').read_text().splitlines()[0]
print(f'device: {device}\n')
print('| sweep | jobs | calls a generation | s / generation (all jobs) | compile s |')
print('| --- | --- | --- | --- | --- |')
if b:
  one = per_gen(next(iter(b.values())))  # the batch's call: every job's rows carry it
  print(f'| batched (hydra/launcher=batched) | {len(b)} | 1 | {one:.3f} | {sum(bc):.1f} |')
if s:
  total = sum(per_gen(v) for v in s.values())
  print(f'| separate (basic launcher) | {len(s)} | {len(s)} | {total:.3f} '
        f'({" + ".join(f"{per_gen(v):.3f}" for v in s.values())}) | {sum(sc):.1f} |')
if b and s:
  print(f'\nbatched / separate: {one / total:.2f} of the time a generation '
        f'({total / one:.2f}× as fast)')
EOF
pack
