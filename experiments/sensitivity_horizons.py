"""The horizon of each parameter's derivative through the DEM, and the flow's largest
Lyapunov exponent: one table.

For every scalar parameter of :data:`granjax.sensitivity.PARAMETERS` (friction, kn, kt/kn,
the damping, its tangential fraction, p0, the increment), forward-mode derivatives of q/p
and of the solid fraction of the paper's scene (``--assemblies`` packings of 676 disks
compacted afresh, biaxial, increment 1e-6, dt 0.1 t_c, float64) at the horizons 10, 30,
100, ... ``--max-horizon`` steps, each against its central difference (h = 1e-6 of the
parameter). Reported per parameter: the horizon (steps and strain) up to which derivative
and difference agree within 1 % (or the difference's rounding level) in every assembly, and
the growth rate of the tangent (the
RMS over the disks of the positions' tangent) per unit strain, the slope of its logarithm
over the last horizons, which tends to the flow's largest Lyapunov exponent whatever the
parameter.

Writes ``results/sensitivity/horizons.json``, ``horizons.md`` and ``figures/horizons.png``.

Run:  python experiments/sensitivity_horizons.py [--assemblies 4] [--max-horizon 10000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from granjax import io, sensitivity  # noqa: E402
from granjax.dem import Biaxial, Scene, compact  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = ("q_over_p", "solid_fraction")


def growth_rate(horizons, norms, increment: float, last: int = 3) -> np.ndarray:
    """(B,) the slope of ln(tangent norm) against strain over the ``last`` horizons."""
    hs = np.asarray(horizons[-last:], np.float64) * increment
    logs = np.log(np.asarray(norms[-last:], np.float64))
    return np.array([np.polyfit(hs, logs[:, b], 1)[0] for b in range(logs.shape[1])])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--assemblies", type=int, default=4)
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--increment", type=float, default=1e-6)
    p.add_argument("--max-horizon", type=int, default=10000)
    p.add_argument("--step", type=float, default=1e-6)
    p.add_argument("--tolerance", type=float, default=0.01)
    p.add_argument("--out", type=Path, default=ROOT / "results" / "sensitivity")
    args = p.parse_args(argv)
    scene = Scene(increment=args.increment).with_disks(args.disks)
    t0 = time.perf_counter()
    packed = compact(scene, range(args.assemblies), progress=False)
    t_compact = time.perf_counter() - t0
    horizons = sensitivity.default_horizons(args.max_horizon, 10)
    t0 = time.perf_counter()
    d = sensitivity.derivatives(Biaxial(increment=args.increment, strain=0.5), packed,
                                list(sensitivity.PARAMETERS), OUTPUTS, horizons=horizons,
                                chunk=10, step=args.step, tolerance=args.tolerance)
    t_derivatives = time.perf_counter() - t0
    rows = []
    for w in sensitivity.PARAMETERS:
        row = {"parameter": w}
        for o in OUTPUTS:
            s = d[(o, w)]
            row[o] = {"horizon_steps": int(np.min(s.horizon)),
                      "horizon_per_assembly": np.asarray(s.horizon).tolist(),
                      "relative_error": np.asarray(s.relative_error).tolist(),
                      "derivative": s.derivative.tolist(),
                      "finite_difference": s.finite_difference.tolist()}
        s = d[(OUTPUTS[0], w)]
        rate = growth_rate(s.horizons, s.tangent_norm, args.increment)
        row["tangent_norm"] = np.asarray(s.tangent_norm).tolist()
        row["growth_per_strain"] = rate.tolist()
        row["growth_per_strain_mean"] = float(np.mean(rate))
        row["growth_per_strain_se"] = float(np.std(rate, ddof=1) / np.sqrt(rate.size))
        rows.append(row)
    doc = {"scene": {"disks": args.disks, "assemblies": args.assemblies,
                     "increment": args.increment, "dt_ratio": scene.dt_ratio,
                     "dtype": "float64", "stage": "biaxial", "start": "compacted"},
           "horizons": horizons.tolist(), "step": args.step, "tolerance": args.tolerance,
           "outputs": list(OUTPUTS), "rows": rows,
           "wall_seconds": {"compaction": t_compact, "derivatives": t_derivatives}}
    args.out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out / "horizons.json", doc)
    (args.out / "horizons.md").write_text(section(doc), encoding="utf-8")
    (args.out / "figures").mkdir(exist_ok=True)
    figure(doc, args.out / "figures" / "horizons.png")  # not beside section.md: the report
    # appends every figure there
    print(section(doc))
    return 0


def section(doc: dict) -> str:
    inc = doc["scene"]["increment"]
    lines = [
        "| parameter | horizon, q/p (steps) | horizon, solid fraction (steps) | strain | "
        "tangent growth per unit strain |",
        "|---|---|---|---|---|"]
    for r in doc["rows"]:
        hq, hs = r["q_over_p"]["horizon_steps"], r["solid_fraction"]["horizon_steps"]
        lines.append(f"| {r['parameter']} | {hq} | {hs} | {min(hq, hs) * inc:.1e} | "
                     f"{r['growth_per_strain_mean']:.0f} ± {r['growth_per_strain_se']:.0f} |")
    rates = [r["growth_per_strain_mean"] for r in doc["rows"]]
    text = (
        f"Forward mode, {doc['scene']['assemblies']} packings of {doc['scene']['disks']} disks "
        f"from the compacted state, increment {inc:g}, central differences of h = "
        f"{doc['step']:g} of each parameter; a horizon is the longest of "
        f"{', '.join(map(str, doc['horizons']))} steps up to which every assembly's "
        f"derivative agrees with its difference within {doc['tolerance']:.0%} (or within the "
        "difference's rounding level, below which it cannot contradict the derivative). Tangent "
        "growth: the slope of ln(RMS of the positions' tangent) against strain over the last "
        "three horizons (mean ± s.e. over the packings); it ranges "
        f"{min(rates):.0f}–{max(rates):.0f} per unit strain over the parameters.\n\n")
    return text + "\n".join(lines) + "\n"


def figure(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    hs = np.asarray(doc["horizons"])
    for r in doc["rows"]:
        err = np.maximum(np.asarray(r["q_over_p"]["relative_error"]), 1e-16)
        axes[0].loglog(hs, err, marker="o", label=r["parameter"])
        norm = np.mean(np.asarray(r["tangent_norm"]), axis=1)
        axes[1].semilogy(hs * doc["scene"]["increment"], norm, marker="o", label=r["parameter"])
    axes[0].axhline(doc["tolerance"], color="k", lw=0.8, ls="--")
    axes[0].set(xlabel="horizon (steps)", ylabel="rel. error of d(q/p)/dθ against FD")
    axes[1].set(xlabel="strain", ylabel="RMS positions' tangent (per unit θ)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
