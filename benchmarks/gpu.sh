#!/usr/bin/env bash
# DEM throughput on one GPU: benchmarks/dem.py on distinct packings (one compaction per seed,
# so that their neighbor lists rebuild at different steps, as in a real batch) over 20,000
# steps per setting, batch 32, 168 and 512, float32 and float64. The JSON is written after
# each setting ($OUT/dem_gpu.json), so a run cut short keeps what it measured. For a machine
# with one GPU: about 5 minutes estimated on one H100, compiles included (one
# compaction of 512 packings, then 6 timed settings).
#
#   benchmarks/gpu.sh                  # PYTHON=... to choose the interpreter (needs jax[cuda])
#   OUT=results/gpu benchmarks/gpu.sh  # where the JSON and the log go
#   STEPS=2000 BATCHES="8 32" benchmarks/gpu.sh   # a shorter run
#
# The engine picks its GPU layout by itself (layout "vmap": all assemblies of a device step
# together, and every assembly adopts the lists rebuilt when any one needs it; the CPU
# default "map" runs them one after the other).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python}
OUT=${OUT:-${TMPDIR:-/tmp}/granjax_gpu}
mkdir -p "$OUT"
"$PYTHON" -c "import jax; d = jax.devices(); print('devices:', d); assert d[0].platform == 'gpu', 'no GPU visible to JAX'"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
PYTHONPATH=. "$PYTHON" benchmarks/dem.py --quick --json --distinct --steps "${STEPS:-20000}" \
    --batches ${BATCHES:-32 168 512} --dtypes float32 float64 --layout "${LAYOUT:-auto}" \
    --json-out "$OUT/dem_gpu.json" 2> >(tee "$OUT/dem_gpu.log" >&2) | tail -n 1 \
    > "$OUT/dem_gpu_full.json"
"$PYTHON" - "$OUT/dem_gpu.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"device: {r['device']}")
for row in r["granjax"]:
    print(f"batch {row['batch']:4d} {row['dtype']}: {row['particle_steps_per_s']:.3e} "
          f"particle-steps/s (layout {row['layout']}, compile {row['compile_s']:.1f} s)")
PY
