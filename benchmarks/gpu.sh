#!/usr/bin/env bash
# DEM throughput on one GPU (issue 5): the same benchmark as benchmarks/dem.py at batch 1, 32,
# 168 and 512, float32 and float64, particle-steps/s printed per setting and as JSON.
# Prepared for a session that is lent a GPU machine (about 4 minutes on one H100: one compaction
# of the paper's packing, then 8 timed settings of 2000 steps each, compile excluded).
#
#   benchmarks/gpu.sh                  # PYTHON=... to choose the interpreter (needs jax[cuda])
#   OUT=results/gpu benchmarks/gpu.sh  # where the JSON and the log go
#
# The engine picks its GPU layout by itself (layout "vmap": all assemblies of a device step
# together; the CPU default "map" runs them one after the other). Goal (issue 5): >= 5e8
# particle-steps/s at batch 168.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python}
OUT=${OUT:-${TMPDIR:-/tmp}/granjax_gpu}
mkdir -p "$OUT"
"$PYTHON" -c "import jax; d = jax.devices(); print('devices:', d); assert d[0].platform == 'gpu', 'no GPU visible to JAX'"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
PYTHONPATH=. "$PYTHON" benchmarks/dem.py --quick --json --steps "${STEPS:-2000}" \
    --batches 1 32 168 512 --dtypes float32 float64 --layout "${LAYOUT:-auto}" \
    2> >(tee "$OUT/dem_gpu.log" >&2) | tail -n 1 > "$OUT/dem_gpu.json"
"$PYTHON" - "$OUT/dem_gpu.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"device: {r['device']} x{r['device_count']}")
for row in r["granjax"]:
    print(f"batch {row['batch']:4d} {row['dtype']}: {row['particle_steps_per_s']:.3e} "
          f"particle-steps/s (layout {row['layout']}, compile {row['compile_s']:.1f} s)")
for m in r["memory"]:
    print(f"{m['dtype']}: {m['state_bytes_per_assembly']} B of state per assembly")
PY
