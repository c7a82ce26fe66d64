"""What each contact law and part costs per step: the shear engine under every normal law of
:data:`granjax.dem.LAWS` (the Hertz law with either tangential law), each without and with the
rolling-resistance part (mu_r = ``--rolling-friction``), on the same packing, timed alternately
in one process.

Usage::

    python benchmarks/laws.py [--disks 676] [--batch 8] [--steps 8192] [--repeats 5] \\
        [--modulus 200] [--rolling-friction 0.1] [--lmp LAMMPS_VENV/bin/lmp
        [--mpirun MPIRUN]] [--json]

One packing is compacted under the linear law (frictionless, as every compaction) and
replicated over the batch; each law's engine shears it (biaxial, friction 0.5, the lists
sized as the shear stage sizes them) from its own first compiled chunk. Each repeat times
every law once, the order rotated, after LAMMPS's shear of the same packing (the yardstick,
``benchmarks/dem.py``'s ``bench_lammps``) when ``--lmp`` is given. Reported: the median
particle-steps/s of each law ("+rolling": with the part), its ratio to the linear law's
(the median of the paired ratios), and LAMMPS's median rates. The Hertz law is run at
``--modulus`` (kn / d_small) and its scene's time step (the default 0.1 t_c is below its
bound at 200).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _dem_benchmark():
    """benchmarks/dem.py as a module (its packing, engine and LAMMPS helpers)."""
    spec = importlib.util.spec_from_file_location("bench_dem", ROOT / "benchmarks" / "dem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, default=8192)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--increment", type=float, default=1e-6)
    p.add_argument("--dt-ratio", type=float, default=0.1)
    p.add_argument("--modulus", type=float, default=200.0)
    p.add_argument("--rolling-friction", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lmp", type=str, default=None)
    p.add_argument("--mpirun", type=str, default=None)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.steps < 1 or args.batch < 1:
        raise SystemExit("--repeats, --steps and --batch must be >= 1")
    args.quick = True  # bench_lammps: the quick benchmark's settings
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax.dem import LAWS, Scene

    bench = _dem_benchmark()
    base = Scene(increment=args.increment, dt_ratio=args.dt_ratio).with_disks(args.disks)
    packed, compaction_s = bench._packing(base, args.seed)
    scenes = {}
    for law in LAWS:
        sc = dataclasses.replace(base, law=law, modulus=args.modulus if law == "hertz" else None)
        variants = {law: sc}
        if law == "hertz":
            variants[f"{law}+mindlin"] = dataclasses.replace(sc, tangential_law="mindlin")
        for name, v in variants.items():
            scenes[name] = v
            scenes[f"{name}+rolling"] = dataclasses.replace(
                v, rolling_friction=args.rolling_friction)
    prepared = {law: bench._engine_state(sc, packed, args.batch, "float64", args.steps)
                for law, sc in scenes.items()}
    rates = {law: [] for law in scenes}
    lammps = []
    order = list(scenes)
    for r in range(args.repeats):
        if args.lmp:
            lammps.append(bench.bench_lammps(args, base, packed, args.steps))
        for law in order[r % len(order):] + order[:r % len(order)]:
            sc, eng, params, state, _, _ = prepared[law]
            _, wall = bench._timed(eng, state, params, args.steps)
            rates[law].append(args.batch * sc.n_disks * args.steps / wall)
            print(f"repeat {r} {law:15s} {rates[law][-1]:.3e} particle-steps/s",
                  file=sys.stderr)
    rows = [{"law": law, "median_particle_steps_per_s": statistics.median(v),
             "over_linear_paired_median": statistics.median(
                 a / b for a, b in zip(v, rates["linear"], strict=True)),
             "repeats": v, "first_chunk_s_with_compile": prepared[law][4]}
            for law, v in rates.items()]
    out = {"format_version": 1, "disks": args.disks, "batch": args.batch, "steps": args.steps,
           "dtype": "float64", "modulus": args.modulus,
           "rolling_friction": args.rolling_friction, "compaction_s": compaction_s,
           "laws": rows, "lammps": bench._medians(lammps) if lammps else [],
           "lammps_note": None if args.lmp else "no --lmp given: LAMMPS not measured"}
    for row in rows:
        print(f"{row['law']:15s} {row['median_particle_steps_per_s']:.3e} particle-steps/s, "
              f"{row['over_linear_paired_median']:.3f} of the linear law's", file=sys.stderr)
    for row in out["lammps"]:
        print(f"LAMMPS {row['mode']}: {row['particle_steps_per_s']:.3e} particle-steps/s",
              file=sys.stderr)
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
