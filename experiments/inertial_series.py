"""An inertial-number series as one batch against the same inertial numbers run one by one.

Usage::

    python experiments/inertial_series.py [--disks 676] [--increments 2e-6 4e-6 8e-6 1.6e-5] \\
        [--per-value 2] [--strain 0.25] [--out runs/inertial_series] \\
        [--results results/inertial_series/summary.json]
    python experiments/inertial_series.py --analyse-only ...   # re-read the run folders

K increments x ``--per-value`` packings: one compaction (seeds 0 .. K x per-value - 1, the
default scene, :func:`granjax.dem.compact`); assembly k gets increment k mod K (cycled, as
``granjax shear --increment`` cycles its values). Then, from the same
:class:`~granjax.dem.Assemblies`:

- **batch**: one :func:`granjax.dem.run` of ``Biaxial(strain=S, increment=(e_0, ..., e_K-1,
  e_0, ...))`` (per-assembly increments; each assembly stops at its own final step);
- **one by one**: K runs of ``Biaxial(strain=S, increment=e_j)`` on the ``per-value``
  assemblies of increment e_j (``Assemblies.select``).

Both with history rows every 1e-3 of strain and snapshots at the paper's strains. Per
inertial number: n-bar and the rattler fraction (snapshot topology), q/p and porosity over
the window 0.16-0.25 (:func:`granjax.analysis.run_statistics`), mean +- standard error over
its assemblies, for the batch and the singles, and the largest per-assembly difference
between them; the wall time of the batch and of each single run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STATS = ("mean_coordination", "rattler_fraction", "q_over_p", "porosity")


def _parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--increments", type=float, nargs="+", default=(2e-6, 4e-6, 8e-6, 1.6e-5))
    p.add_argument("--per-value", type=int, default=2)
    p.add_argument("--strain", type=float, default=0.25)
    p.add_argument("--snapshots", type=float, nargs="+", default=(0.16, 0.18, 0.2, 0.225, 0.25))
    p.add_argument("--window", type=float, nargs=2, default=(0.16, 0.25))
    p.add_argument("--out", type=Path, default=Path("runs/inertial_series"))
    p.add_argument("--results", type=Path, default=Path("results/inertial_series/summary.json"))
    p.add_argument("--analyse-only", action="store_true")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _parse(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import dem, io
    from granjax.analysis import mean_sem, run_statistics
    from granjax.dem import Biaxial, Scene, recorders

    incs = [float(x) for x in args.increments]
    k_values, per = len(incs), args.per_value
    b = k_values * per
    cycled = tuple(incs[k % k_values] for k in range(b))
    scene = Scene(increment=incs[0]).with_disks(args.disks)
    members = {j: [k for k in range(b) if k % k_values == j] for j in range(k_values)}

    def recs():
        return [recorders.History(every_strain=1e-3), recorders.Snapshots(args.snapshots),
                recorders.Progress(False)]

    walls: dict = {}
    if not args.analyse_only:
        t0 = time.perf_counter()
        asm = dem.compact(scene, list(range(b)), progress=False)
        walls["compaction_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = dem.run(Biaxial(strain=args.strain, increment=cycled), asm, recs(),
                      out=args.out / "batch")
        walls["batch_s"] = time.perf_counter() - t0
        walls["batch_steps"] = int(np.max(res.run.final_steps))
        walls["batch_load_average_end"] = os.getloadavg()
        print(f"batch: {walls['batch_s']:.1f} s (load {os.getloadavg()})", file=sys.stderr)
        for j, inc in enumerate(incs):
            t0 = time.perf_counter()
            res = dem.run(Biaxial(strain=args.strain, increment=inc),
                          asm.select(members[j]), recs(), out=args.out / f"single_{j}")
            walls[f"single_{j}_s"] = time.perf_counter() - t0
            walls[f"single_{j}_steps"] = int(np.max(res.run.final_steps))
            walls[f"single_{j}_load_average_end"] = os.getloadavg()
            print(f"single {j} (increment {inc}): {walls[f'single_{j}_s']:.1f} s "
                  f"(load {os.getloadavg()})", file=sys.stderr)
        walls["singles_total_s"] = sum(walls[f"single_{j}_s"] for j in range(k_values))
    batch = run_statistics(args.out / "batch", window=tuple(args.window))
    rows = []
    for j, inc in enumerate(incs):
        single = run_statistics(args.out / f"single_{j}", window=tuple(args.window))
        sel = np.asarray(members[j])
        row = {"increment": inc, "assemblies_in_batch": members[j],
               "inertial_number": float(np.mean(np.asarray(batch.inertial_number)[sel])),
               "inertial_number_single": float(np.mean(single.inertial_number))}
        for s in STATS:
            vb = np.asarray(getattr(batch, s), float)[sel]
            vs = np.asarray(getattr(single, s), float)
            row[s] = {"batch": list(mean_sem(vb)), "single": list(mean_sem(vs)),
                      "max_abs_difference": float(np.max(np.abs(vb - vs))),
                      "batch_values": vb.tolist(), "single_values": vs.tolist()}
        rows.append(row)
        print(f"I = {row['inertial_number']:.3e}: " + "; ".join(
            f"{s} {row[s]['batch'][0]:.4f} ± {row[s]['batch'][1]:.4f} vs "
            f"{row[s]['single'][0]:.4f} ± {row[s]['single'][1]:.4f} "
            f"(max |Δ| {row[s]['max_abs_difference']:.1e})" for s in STATS))
    if args.analyse_only and args.results.exists():  # the walls of the run that made them
        walls = json.loads(args.results.read_text()).get("walls", {})
    doc = {"disks": args.disks, "increments": incs, "per_value": per, "strain": args.strain,
           "window": list(args.window), "rows": rows, "walls": walls}
    args.results.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.results, doc, indent=1)
    print(json.dumps(walls))
    return 0


if __name__ == "__main__":
    sys.exit(main())
