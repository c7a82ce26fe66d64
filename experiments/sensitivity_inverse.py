"""The inverse problem at the critical state: the μ whose critical-state n̄ equals a given
value, from the critical-state derivative (one Newton step), and a run that checks it.

Reads ``results/sensitivity/critical.json`` (:mod:`experiments.sensitivity_critical`: n̄ at
μ0 and dn̄/dμ with their standard errors), takes the Newton step μ1 = μ0 + (n̄* − n̄(μ0)) /
(dn̄/dμ) to the target ``--target``, with its standard error propagated from both, then shears
the same packings (compacted afresh with the same seeds) at μ0 and at μ1 in one batch to the
same strain and increment, and compares n̄(μ1) with the target (paired with μ0: the common
packings cancel their spread).

Writes ``results/sensitivity/inverse.json`` and ``inverse.md``; the run goes to ``--run``.

Run:  python experiments/sensitivity_inverse.py [--target 3.10]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from granjax import analysis, io  # noqa: E402
from granjax.dem import Biaxial, Scene, compact, shear  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--target", type=float, default=3.10)
    p.add_argument("--critical", type=Path,
                   default=ROOT / "results" / "sensitivity" / "critical.json")
    p.add_argument("--run", type=Path, default=ROOT / "runs" / "sensitivity_inverse")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "sensitivity")
    args = p.parse_args(argv)
    crit = json.loads(args.critical.read_text())
    sc = crit["scene"]
    row = next(r for r in crit["rows"] if r["statistic"] == "mean_coordination")
    # n̄(μ0): the mean over the packings of the runs at μ0 (the estimator's centre runs)
    mu0, nbar0, slope, slope_se = sc["friction"], row["value"], row["derivative"], row["se"]
    mu1 = mu0 + (args.target - nbar0) / slope
    mu1_se = abs(args.target - nbar0) / slope**2 * slope_se
    curvature = row.get("curvature")
    scene = Scene(increment=sc["increment"], friction=mu0)
    b = sc["assemblies"]
    t0 = time.perf_counter()
    packed = compact(scene, range(b), progress=False)
    t_compact = time.perf_counter() - t0
    big = packed.select(list(range(b)) * 2)
    big = dataclasses.replace(big, friction=np.concatenate([np.full(b, mu0), np.full(b, mu1)]))
    lo, hi = sc["window"]
    snaps = tuple(float(s) for s in np.round(np.linspace(lo, hi, 5), 12))
    scene = dataclasses.replace(scene, snapshot_strains=snaps)
    t0 = time.perf_counter()
    shear(scene, big.with_scene(scene), out=args.run,
          stage=Biaxial(increment=sc["increment"], strain=sc["strain"]), progress=False,
          resume=(resumed := (args.run / "checkpoint.npz").exists()))
    stats = analysis.run_statistics(args.run, (lo, hi))
    t_run = time.perf_counter() - t0
    n0, n1 = stats.mean_coordination[:b], stats.mean_coordination[b:]
    diff = n1 - n0
    doc = {"target": args.target, "mu0": mu0, "nbar0": nbar0, "slope": slope,
           "slope_se": slope_se, "mu1": mu1, "mu1_se": mu1_se,
           "nbar_at_mu0": float(np.mean(n0)),
           "nbar_at_mu0_se": float(np.std(n0, ddof=1) / np.sqrt(b)),
           "nbar_at_mu1": float(np.mean(n1)),
           "nbar_at_mu1_se": float(np.std(n1, ddof=1) / np.sqrt(b)),
           "change": float(np.mean(diff)), "change_se": float(np.std(diff, ddof=1) / np.sqrt(b)),
           "predicted_change": float(args.target - nbar0),
           # the second-order term the curvature adds to the change at μ1, and the step that
           # solves n̄(μ0) + S' Δ + S'' Δ² / 2 = n̄* (taken here only as a prediction)
           "curvature": curvature,
           "predicted_change_second_order": None if curvature is None else float(
               args.target - nbar0 + 0.5 * curvature * (mu1 - mu0)**2),
           "mu1_second_order": None if curvature is None else _second_order(
               mu0, args.target - nbar0, slope, curvature),
           "scene": sc, "particle_steps": int(2 * b * scene.n_disks
                                               * round(sc["strain"] / sc["increment"])),
           "wall_seconds": {"compaction": t_compact, "runs_and_analysis": t_run}}
    previous = args.out / "inverse.json"
    if resumed and previous.exists():  # a resumed run's wall time is not the run's: keep the
        old = json.loads(previous.read_text())  # first run's where it ran the same μ1
        if old.get("mu1") == mu1 and not old.get("resumed"):
            doc["wall_seconds"] = old["wall_seconds"]
        else:
            doc["resumed"] = True
    args.out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out / "inverse.json", doc)
    (args.out / "inverse.md").write_text(section(doc), encoding="utf-8")
    print(section(doc))
    return 0


def _second_order(mu0: float, change: float, slope: float, curvature: float) -> float | None:
    """The root nearest μ0 of S' Δ + S'' Δ² / 2 = change (None where there is none)."""
    a, b, c = 0.5 * curvature, slope, -change
    disc = b * b - 4 * a * c
    if a == 0 or disc < 0:
        return None if a != 0 else mu0 + change / slope
    roots = [(-b + sgn * np.sqrt(disc)) / (2 * a) for sgn in (1.0, -1.0)]
    return float(mu0 + min(roots, key=abs))


def section(d: dict) -> str:
    z = (d["nbar_at_mu1"] - d["target"]) / d["nbar_at_mu1_se"]
    zc = (d["change"] - d["predicted_change"]) / d["change_se"]
    return (
        f"Target n̄* = {d['target']:g}. From n̄({d['mu0']:g}) = {d['nbar0']:.4f} and dn̄/dμ = "
        f"{d['slope']:+.3f} ± {d['slope_se']:.3f} (critical.json), one Newton step: μ1 = "
        f"{d['mu1']:.4f} ± {d['mu1_se']:.4f}. The check, the same {d['scene']['assemblies']} "
        f"packings at μ0 and μ1 in one batch (I = {d['scene']['inertial_number']:.2g}): "
        f"n̄(μ0) = {d['nbar_at_mu0']:.4f} ± {d['nbar_at_mu0_se']:.4f}, n̄(μ1) = "
        f"{d['nbar_at_mu1']:.4f} ± {d['nbar_at_mu1_se']:.4f} ({z:+.1f} s.e. from the target); "
        f"the paired change {d['change']:+.4f} ± {d['change_se']:.4f} against the predicted "
        f"{d['predicted_change']:+.4f} ({zc:+.1f} s.e.)" + _second(d) + f". Cost: "
        f"{d['particle_steps']:.2e} particle-steps, "
        f"{d['wall_seconds']['runs_and_analysis']:.0f} s with the analysis"
        + (" (of a resumed run: the part it ran)" if d.get("resumed") else "") + ".\n")


def _second(d: dict) -> str:
    if d.get("curvature") is None:
        return ""
    z2 = (d["change"] - d["predicted_change_second_order"]) / d["change_se"]
    out = (f"; with the curvature d²n̄/dμ² = {d['curvature']:+.2f} (critical.json) the "
           f"predicted change is {d['predicted_change_second_order']:+.4f} ({z2:+.1f} s.e.)")
    if d.get("mu1_second_order") is not None:
        out += f", and the second-order step would go to μ1 = {d['mu1_second_order']:.4f} (not run)"
    return out


if __name__ == "__main__":
    sys.exit(main())
