"""Critical-state derivatives with respect to μ by common random numbers, beside Model II's
exact dn̄/dμ and the slope of the committed friction sweep.

``--assemblies`` packings of the paper's scene (676 disks, compacted afresh) sheared
biaxially to ``--strain`` at μ and at μ (1 ± h) for each h of ``--steps`` (all in one batch,
:func:`granjax.sensitivity.critical_state`); n̄ and the rattler fraction from five snapshots
of the window (the last 36 % of the strain), q/p and the porosity from the history. Beside
them: Model II's dn̄/dμ at μ (``jax.grad`` through :func:`granjax.entropy.packing_prior`)
and the central slope of the committed friction sweep (``results/reproduce-quick/
summary.json`` ``friction_sweep``) at μ.

Writes ``results/sensitivity/critical.json`` and ``critical.md``; the runs go to ``--run``.

Run:  python experiments/sensitivity_critical.py [--assemblies 8] [--increment 2e-6]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from granjax import entropy, io, sensitivity  # noqa: E402
from granjax.dem import Biaxial, Scene, compact, loop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STATISTICS = ("mean_coordination", "rattler_fraction", "q_over_p", "porosity")


def model2_slope(mu: float, scene: Scene) -> float:
    """Model II's exact dn̄/dμ at μ for the scene's two sizes and number fractions."""
    ratio = scene.d_large / scene.d_small
    fr = jnp.asarray([scene.n_small, scene.n_large], jnp.float64) / scene.n_disks

    def nbar(m):
        return entropy.packing_prior(jnp.stack([jnp.ones(()), jnp.asarray(ratio)]), fr,
                                     m).mean

    return float(jax.grad(nbar)(jnp.asarray(mu, jnp.float64)))


def sweep_slope(mu: float) -> dict | None:
    path = ROOT / "results" / "reproduce-quick" / "summary.json"
    if not path.exists():
        return None
    fs = json.loads(path.read_text())["friction_sweep"]
    f, y, se = (np.asarray(fs[k], np.float64) for k in ("friction", "dem", "dem_sem"))
    k = int(np.argmin(np.abs(f - mu)))
    if not 0 < k < f.size - 1:
        return None
    width = f[k + 1] - f[k - 1]
    return {"slope": float((y[k + 1] - y[k - 1]) / width),
            "se": float(np.hypot(se[k + 1], se[k - 1]) / width),
            "between": [float(f[k - 1]), float(f[k + 1])],
            "inertial_number": fs.get("inertial_number")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--assemblies", type=int, default=8)
    p.add_argument("--increment", type=float, default=2e-6)
    p.add_argument("--strain", type=float, default=0.25)
    p.add_argument("--friction", type=float, default=0.5)
    p.add_argument("--steps", type=float, nargs="+", default=list(sensitivity.CRITICAL_STEPS))
    p.add_argument("--run", type=Path, default=ROOT / "runs" / "sensitivity_critical")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "sensitivity")
    args = p.parse_args(argv)
    scene = Scene(increment=args.increment, friction=args.friction)
    t0 = time.perf_counter()
    packed = compact(scene, range(args.assemblies), progress=False)
    t_compact = time.perf_counter() - t0
    stage = Biaxial(increment=args.increment, strain=args.strain)
    t0 = time.perf_counter()
    d = sensitivity.critical_state(stage, packed, ["friction"], STATISTICS, args.steps,
                                   out=args.run, progress=False)
    t_runs = time.perf_counter() - t0
    inertial = float(loop.inertial_numbers(scene, np.asarray([args.increment]),
                                           np.asarray([1.0]), np.asarray([scene.pressure]))[0])
    rows = []
    for name in STATISTICS:
        tries = [d[(name, "friction", h)] for h in sorted(args.steps)]
        pick = sensitivity.chosen_step(tries)
        rows.append({"statistic": name, "value": pick.value, "value_se": pick.value_se,
                     "curvature": pick.curvature, "derivative": pick.derivative,
                     "se": pick.se, "step": pick.step,
                     "tries": [{"step": t.step, "derivative": t.derivative, "se": t.se,
                                "per_packing": t.per_packing.tolist()} for t in tries]})
    doc = {"scene": {"disks": scene.n_disks, "assemblies": args.assemblies,
                     "increment": args.increment, "strain": args.strain,
                     "friction": args.friction, "inertial_number": inertial,
                     "window": [0.64 * args.strain, args.strain], "dtype": "float64"},
           "rows": rows, "model2_dnbar_dmu": model2_slope(args.friction, scene),
           "sweep": sweep_slope(args.friction),
           "particle_steps": int((2 * len(args.steps) + 1) * args.assemblies * scene.n_disks
                                 * round(args.strain / args.increment)),
           "wall_seconds": {"compaction": t_compact, "runs_and_analysis": t_runs}}
    args.out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out / "critical.json", doc)
    (args.out / "critical.md").write_text(section(doc), encoding="utf-8")
    print(section(doc))
    return 0


def section(doc: dict) -> str:
    s = doc["scene"]
    lines = ["| statistic | value at μ | d/dμ (chosen h) | ± s.e. | h | d²/dμ² (h) | "
             "every h: d/dμ ± s.e. |", "|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        tries = "; ".join(f"{t['step']:g}: {t['derivative']:+.3g} ± {t['se']:.2g}"
                          for t in r["tries"])
        lines.append(f"| {r['statistic']} | {r['value']:.4g} ± {r['value_se']:.2g} | "
                     f"{r['derivative']:+.4g} | {r['se']:.2g} | {r['step']:g} | "
                     f"{r['curvature']:+.3g} | {tries} |")
    head = (f"{s['assemblies']} packings of {s['disks']} disks, biaxial at increment "
            f"{s['increment']:g} (I = {s['inertial_number']:.2g}) to strain {s['strain']:g}, "
            f"window [{s['window'][0]:.3g}, {s['window'][1]:.3g}], μ = {s['friction']:g} "
            f"(1 ± h) and at μ itself (the value column), all in one batch of "
            f"{(2 * len(doc['rows'][0]['tries']) + 1) * s['assemblies']} assemblies.\n\n")
    nb = next(r for r in doc["rows"] if r["statistic"] == "mean_coordination")
    tail = (f"\n\nn̄: the estimator's dn̄/dμ = {nb['derivative']:+.3f} ± {nb['se']:.3f}; "
            f"Model II's exact dn̄/dμ = {doc['model2_dnbar_dmu']:+.3f}")
    if doc["sweep"] is not None:
        sw = doc["sweep"]
        tail += (f"; the committed friction sweep's central slope between μ = "
                 f"{sw['between'][0]:g} and {sw['between'][1]:g} = {sw['slope']:+.3f} ± "
                 f"{sw['se']:.3f} (at I = {sw['inertial_number']:.2g})")
    return head + "\n".join(lines) + tail + ".\n"


if __name__ == "__main__":
    sys.exit(main())
