"""XLA's CPU flags against the shear engine: each flag set in its own process, timed by
``benchmarks/dem.py``, the sets rotated over several rounds.

Usage::

    python benchmarks/xla_flags.py [--rounds 4] [--steps 8192] [--sets SET …] \\
        [--json OUT.json]

Each run is ``XLA_FLAGS=SET python benchmarks/dem.py --quick --steps STEPS --batches 8
--dtypes float64 --lammps-concurrent 0 --json`` (its own compaction of the packing, batch 8
on the CPU's devices, float64; the flags apply to the whole process, so each set needs its
own). Round r starts at set r (mod the number of sets), so every set is timed at every
position of a round. Reported per set: the rate of each round (particle-steps/s), their
median, and the median's ratio to the median of the set without flags; a flag the jaxlib
does not know ends its process ("unknown flag"), reported as such. The flags change how XLA
compiles, never what granjax computes, except ``--xla_cpu_enable_fast_math``, which lets
the compiler reorder and approximate floating-point arithmetic (a run is then no longer
bit-identical to one without it). None is set by granjax.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SETS = (
    "",
    "--xla_cpu_use_thunk_runtime=false",
    "--xla_cpu_enable_fast_math=true",
    "--xla_cpu_disable_new_fusion_emitters=true",
    "--xla_cpu_use_fusion_emitters=false",
    "--xla_cpu_use_multi_output_fusion=true",
    "--xla_cpu_prefer_vector_width=512",
    "--xla_cpu_enable_concurrency_optimized_scheduler=true",
    "--xla_cpu_multi_thread_eigen=false",
    "--xla_cpu_use_xnnpack=false",
    "--xla_cpu_flatten_after_fusion=false",
    "--xla_cpu_disable_loop_unrolling=true",
)


def one(flags: str, steps: int) -> dict:
    """One process of benchmarks/dem.py under ``XLA_FLAGS=flags``."""
    env = {**os.environ, "XLA_FLAGS": flags}
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "dem.py"), "--quick", "--steps", str(steps),
         "--batches", "8", "--dtypes", "float64", "--lammps-concurrent", "0", "--json"],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    if out.returncode != 0:
        unknown = "Unknown flag" in out.stderr
        return {"rate": None, "error": "unknown flag" if unknown else out.stderr[-500:]}
    d = json.loads(out.stdout.strip().splitlines()[-1])
    return {"rate": d["granjax"][0]["particle_steps_per_s"],
            "load_average": d["load_average"][0]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--steps", type=int, default=8192)
    p.add_argument("--sets", nargs="+", default=None,
                   help="flag sets (each one string; '' is the set without flags)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    sets = list(SETS if args.sets is None else args.sets)
    if "" not in sets:
        sets.insert(0, "")
    runs = {s: [] for s in sets}
    for r in range(args.rounds):
        for k in range(len(sets)):
            s = sets[(k + r) % len(sets)]
            res = one(s, args.steps)
            runs[s].append(res)
            print(f"round {r + 1} {s or '(none)'}: "
                  f"{res['rate'] if res['rate'] is not None else res['error']}",
                  file=sys.stderr, flush=True)
    rows = []
    base = statistics.median(x["rate"] for x in runs[""] if x["rate"] is not None)
    for s in sets:
        rates = [x["rate"] for x in runs[s] if x["rate"] is not None]
        med = statistics.median(rates) if rates else None
        rows.append({"flags": s, "rates": rates, "median": med,
                     "ratio_to_none": None if med is None else med / base,
                     "error": next((x["error"] for x in runs[s] if x["rate"] is None), None)})
        print(f"{s or '(none)':60s} " + (f"{med:.3e} ({med / base:.3f})" if med else
                                        rows[-1]["error"]))
    if args.json is not None:
        sys.path.insert(0, str(ROOT))
        from granjax import io

        io.atomic_write_json(args.json, {"steps": args.steps, "batch": 8, "dtype": "float64",
                                         "rounds": args.rounds, "sets": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
