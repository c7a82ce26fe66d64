"""Does the critical state depend on the loading path? Simple shear against biaxial
compression at equal inertial number, on the same packings.

Usage::

    python experiments/path_independence.py [--disks 676] [--assemblies 8] \\
        [--increment 1e-6] [--strain 0.25] [--out runs/path_independence] \\
        [--results results/path_independence/summary.json]
    python experiments/path_independence.py --analyse-only ...   # re-read the run folders

One batch of packings (``--assemblies`` seeds, the default scene, compacted once with
:func:`granjax.dem.compact`) is sheared twice from the same :class:`~granjax.dem.Assemblies`
with :func:`granjax.dem.run`:

- **biaxial**: ``Biaxial(strain=S, increment=e)``, the width's engineering strain e per step,
  the height servoed on p = (s11 + s22) / 2;
- **simple shear**: ``SimpleShear(strain=2 S, increment=2 e)``, the tilt's shear strain 2 e
  per step, the height servoed on the same p.

Equal inertial number. I = |gamma_dot| d_mean sqrt(rho / p) with |gamma_dot| the shear rate
of the flow, taken as the second invariant of the strain rate, |gamma_dot| = sqrt(2 D':D')
(Jop, Forterre & Pouliquen 2006; in simple shear it is the shear rate gamma_dot itself).
Biaxial at the critical state is isochoric: D = diag(-e_dot, +e_dot), so |gamma_dot| =
2 e_dot (the difference of the principal strain rates); simple shear: D = [[0, g/2], [g/2,
0]], |gamma_dot| = g. Hence g = 2 e_dot: the simple-shear increment is twice the biaxial one,
and the same number of steps (the same time) reaches the deviatoric strain 2 S in both.
granjax's own ``inertial_number`` column is (increment / dt) d_mean sqrt(rho / p0), the
stage's increment as the rate: for biaxial it is half of this I (it uses e_dot), for simple
shear it equals it; both columns are reported.

Critical-state window: biaxial strain in [0.16, 0.25] (the paper's; ``--window``); simple
shear gamma in twice that, [0.32, 0.50] (the same times). Per assembly, over the window:
n-bar (contacts per disk of the load-bearing graph without rattlers) and the rattler fraction
from the snapshots' topology (:func:`granjax.analysis.run_statistics`, as ``granjax
analyze``); porosity, and the stresses from ``history.csv``.

Mobilised friction (Mohr-Coulomb): sin phi = R / p with R = sqrt(((s11 - s22) / 2)^2 + s12^2)
the Mohr circle's radius (no assumption: both stages give it). In biaxial s12 = 0 and R / p
= |q| / p. In simple shear the stress on horizontal planes is tau = s12 and tau / p = sin phi
cos(2 delta), 2 delta = atan2(s11 - s22, 2 |s12|) the major principal stress axis' deviation
from 45 degrees; tau / p = sin phi holds when the stress is coaxial with the strain rate
(principal axes at 45 degrees, s11 = s22), the critical-state assumption (with a dilatancy
angle psi and coaxiality it is tau / p = sin phi cos psi, psi = 0 at the critical state).
Both are reported, and 2 delta measured. Means +- standard errors over the assemblies
(:func:`granjax.analysis.mean_sem`) and the paired differences biaxial - simple shear.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--assemblies", type=int, default=8)
    p.add_argument("--increment", type=float, default=1e-6,
                   help="biaxial engineering strain per step (simple shear: twice it)")
    p.add_argument("--strain", type=float, default=0.25, help="biaxial final strain S")
    p.add_argument("--window", type=float, nargs=2, default=(0.16, 0.25),
                   help="biaxial critical-state window (simple shear: twice it)")
    p.add_argument("--snapshots", type=float, nargs="+", default=(0.16, 0.18, 0.2, 0.225, 0.25),
                   help="biaxial snapshot strains (the paper's; simple shear: twice them)")
    p.add_argument("--out", type=Path, default=Path("runs/path_independence"))
    p.add_argument("--results", type=Path,
                   default=Path("results/path_independence/summary.json"))
    p.add_argument("--analyse-only", action="store_true")
    return p.parse_args(argv)


def _history(folder: Path) -> dict:
    from granjax import runs

    h = runs.read_history(folder / runs.HISTORY)
    return {c: h[:, k] for k, c in enumerate(runs.HISTORY_COLUMNS)}


def window_means(folder: Path, window, b: int) -> dict:
    """Per-assembly means over the window's history rows: |q|/p, |tau|/p, R/p, 2 delta
    (degrees), p, porosity, granjax's inertial_number column."""
    h = _history(folder)
    win = (h["strain"] >= window[0] - 1e-9) & (h["strain"] <= window[1] + 1e-9)
    out = {k: np.full(b, np.nan) for k in ("q_over_p", "tau_over_p", "sin_phi",
                                            "two_delta_deg", "p", "porosity_history",
                                            "inertial_number_column")}
    for a in range(b):
        sel = win & (h["assembly"] == a)
        s11, s22, s12, p = h["s11"][sel], h["s22"][sel], h["s12"][sel], h["p"][sel]
        r = np.sqrt((0.5 * (s11 - s22)) ** 2 + s12 ** 2)
        out["q_over_p"][a] = np.mean(np.abs(0.5 * (s11 - s22)) / p)
        out["tau_over_p"][a] = np.mean(np.abs(s12) / p)
        out["sin_phi"][a] = np.mean(r / p)
        out["two_delta_deg"][a] = np.degrees(np.mean(np.arctan2(s11 - s22, 2 * np.abs(s12))))
        out["p"][a] = np.mean(p)
        out["porosity_history"][a] = np.mean(h["porosity"][sel])
        out["inertial_number_column"][a] = np.mean(h["inertial_number"][sel])
    return out


def analyse(folder: Path, window, b: int) -> dict:
    from granjax.analysis import run_statistics

    st = run_statistics(folder, window=tuple(window))
    per = window_means(folder, window, b)
    per.update(mean_coordination=np.asarray(st.mean_coordination, float),
               rattler_fraction=np.asarray(st.rattler_fraction, float),
               porosity=np.asarray(st.porosity, float),
               critical_strain=np.asarray(st.critical_strain, float))
    return per


KEYS = ("mean_coordination", "rattler_fraction", "porosity", "sin_phi", "q_over_p",
        "tau_over_p", "two_delta_deg", "p", "critical_strain", "inertial_number_column")


def main(argv=None) -> int:
    args = _parse(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import dem, io
    from granjax.analysis import mean_sem
    from granjax.dem import Biaxial, Scene, SimpleShear, recorders

    scene = Scene(increment=args.increment).with_disks(args.disks)
    b = args.assemblies
    s, e = args.strain, args.increment
    stages = {"biaxial": (Biaxial(strain=s, increment=e), tuple(args.window), 1.0),
              "simple_shear": (SimpleShear(strain=2 * s, increment=2 * e),
                               tuple(2 * w for w in args.window), 2.0)}
    walls = {}
    if not args.analyse_only:
        t0 = time.perf_counter()
        asm = dem.compact(scene, list(range(b)), progress=False)
        walls["compaction_s"] = time.perf_counter() - t0
        for name, (stage, _win, f) in stages.items():
            snaps = [f * x for x in args.snapshots]
            recs = [recorders.History(every_strain=1e-3 * f), recorders.Snapshots(snaps),
                    recorders.Progress(False, desc=name)]
            t0 = time.perf_counter()
            res = dem.run(stage, asm, recs, out=args.out / name)
            walls[f"{name}_s"] = time.perf_counter() - t0
            walls[f"{name}_steps"] = int(np.max(res.run.final_steps))
            walls[f"{name}_load_average_end"] = os.getloadavg()
            print(f"{name}: {walls[f'{name}_s']:.1f} s, {walls[f'{name}_steps']} steps, "
                  f"granjax I {res.run.inertial.tolist()}, load {os.getloadavg()}",
                  file=sys.stderr)
    per = {name: analyse(args.out / name, win, b) for name, (_, win, _) in stages.items()}
    inertial = {name: float(np.mean(per[name]["inertial_number_column"])) for name in stages}
    doc = {"disks": args.disks, "assemblies": b, "increment_biaxial": e,
           "increment_simple_shear": 2 * e, "strain_biaxial": s, "strain_simple_shear": 2 * s,
           "window_biaxial": list(args.window),
           "window_simple_shear": [2 * w for w in args.window],
           "granjax_inertial_number_column": inertial,
           "inertial_number_second_invariant": {"biaxial": 2 * inertial["biaxial"],
                                                "simple_shear": inertial["simple_shear"]},
           "walls": walls, "load_average_end": os.getloadavg()}
    for name in stages:
        doc[name] = {k: list(mean_sem(per[name][k])) for k in KEYS}
        doc[name]["per_assembly"] = {k: np.asarray(per[name][k]).tolist() for k in KEYS}
    doc["difference_biaxial_minus_simple_shear"] = {
        k: list(mean_sem(per["biaxial"][k] - per["simple_shear"][k]))
        for k in ("mean_coordination", "rattler_fraction", "porosity", "sin_phi")}
    doc["biaxial_sin_phi_minus_simple_shear_tau_over_p"] = list(
        mean_sem(per["biaxial"]["sin_phi"] - per["simple_shear"]["tau_over_p"]))
    args.results.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.results, doc, indent=1)
    for k in KEYS:
        bx, ss = doc["biaxial"][k], doc["simple_shear"][k]
        print(f"{k:24s} biaxial {bx[0]:.4f} ± {bx[1]:.4f}   simple shear {ss[0]:.4f} ± "
              f"{ss[1]:.4f}")
    for k, v in doc["difference_biaxial_minus_simple_shear"].items():
        print(f"Δ {k:22s} {v[0]:+.4f} ± {v[1]:.4f}")
    print(f"Δ sin_phi(biaxial) - tau/p(simple shear) "
          f"{doc['biaxial_sin_phi_minus_simple_shear_tau_over_p'][0]:+.4f} ± "
          f"{doc['biaxial_sin_phi_minus_simple_shear_tau_over_p'][1]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
