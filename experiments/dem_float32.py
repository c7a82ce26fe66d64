"""float32 against float64: the critical-state statistics of the same packings sheared in each.

The test of whether float32 counts: the same compacted packings (float64) are
sheared biaxially in float64 and in float32 (positions are fractional in both); the
load-bearing coordination n̄, the rattler fraction (``granjax.topology`` on the snapshots
in the critical-state window) and q/p (history, averaged over the window) are compared:
float32 agrees when the difference of the means is within the spread (standard deviation
over assemblies, pooled over the two dtypes). A cheap scale by default: increment 1e-5
(I ~ 9e-3), six assemblies of the paper's 676 disks, snapshots at the paper's five strains.

Run:  python experiments/dem_float32.py --out results/dem_float32
Writes ``results/dem_float32/summary.json`` and the two run folders ``float64/``,
``float32/`` (snapshots, history.csv).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from granjax import analysis
from granjax.runs import WINDOW


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--assemblies", type=int, default=6)
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--increment", type=float, default=1e-5)
    p.add_argument("--strain", type=float, default=0.25)
    p.add_argument("--window", type=float, nargs=2, default=WINDOW)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--devices", type=int, default=None)
    p.add_argument("--out", type=Path, default=Path("results/dem_float32"))
    args = p.parse_args(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    import dem_validation  # a sibling script: this script's folder is on sys.path

    from granjax import io
    from granjax.dem import Scene, compact, shear

    snaps = Scene().snapshot_strains  # the paper's five
    base = Scene(increment=args.increment, strain=args.strain, snapshot_strains=snaps,
                 compaction_gain=3e-4, compaction_max_rate=1e-4, pressure_tolerance=1e-2,
                 kinetic_tolerance=1e-9).with_disks(args.disks)
    seeds = [args.seed + k for k in range(args.assemblies)]
    t0 = time.perf_counter()
    packed = compact(base, seeds, progress=False, devices=args.devices)
    out = {"scene": json.loads(base.to_json()), "seeds": seeds,
           "inertial_number": base.inertial_number(),
           "compaction_s": time.perf_counter() - t0, "dtypes": {}}
    print(f"compacted {len(seeds)} assemblies in {out['compaction_s']:.0f} s", flush=True)
    for dtype in ("float64", "float32"):
        scene = dataclasses.replace(base, dtype=dtype)

        def cast(x, dtype=dtype):
            return x.astype(dtype) if np.issubdtype(x.dtype, np.floating) else x

        asm = dataclasses.replace(packed, scene=scene,
                                  state=jax.tree_util.tree_map(cast, packed.state))
        run = args.out / dtype
        t0 = time.perf_counter()
        shear(scene, asm, out=run, progress=False, devices=args.devices)
        wall = time.perf_counter() - t0
        print(f"{dtype}: sheared in {wall:.0f} s", flush=True)
        s, _ = dem_validation.summarise(run, None, lo=args.window[0], hi=args.window[1])
        per = s["per_assembly"]
        entries = dem_validation.topology_entries(run, None)
        topo = dem_validation.topology_summary(entries, *args.window)
        nbar, ratt = dem_validation.per_assembly_topology(
            dem_validation.window_entries(entries, *args.window))
        qp = [a["critical_q_over_p"] for a in per]
        out["dtypes"][dtype] = {
            "shear_wall_s": wall,
            "per_assembly": {"mean_coordination": nbar, "rattler_fraction": ratt,
                             "q_over_p": qp},
            "topology": topo,
        }
    cmp = {}
    for key in ("mean_coordination", "rattler_fraction", "q_over_p"):
        a = np.asarray(out["dtypes"]["float64"]["per_assembly"][key])
        b = np.asarray(out["dtypes"]["float32"]["per_assembly"][key])
        # spread: the standard deviation over assemblies, pooled over the two dtypes
        spread = float(np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2))
        se = float(np.hypot(analysis.mean_sem(a)[1], analysis.mean_sem(b)[1]))
        cmp[key] = {"float64_mean": float(a.mean()), "float32_mean": float(b.mean()),
                    "float64_std": float(a.std(ddof=1)), "float32_std": float(b.std(ddof=1)),
                    "difference": float(b.mean() - a.mean()), "spread": spread,
                    "difference_over_spread": float((b.mean() - a.mean()) / spread),
                    "difference_over_standard_error": float((b.mean() - a.mean()) / se),
                    "within_spread": bool(abs(b.mean() - a.mean()) <= spread)}
    out["comparison"] = cmp
    out["float32_counts"] = all(v["within_spread"] for v in cmp.values())
    io.atomic_write_json(args.out / "summary.json", out)
    for key, v in cmp.items():
        print(f"{key:18s} f64 {v['float64_mean']:.4f} ± {v['float64_std']:.4f}   "
              f"f32 {v['float32_mean']:.4f} ± {v['float32_std']:.4f}   "
              f"diff/spread {v['difference_over_spread']:+.2f}")
    print(f"float32 counts: {out['float32_counts']} (wrote {args.out / 'summary.json'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
