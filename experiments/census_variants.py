"""The rattler census and the deficit angles recounted several ways on the same snapshots: the
critical-state snapshots of the lowest-I run of a ``granjax reproduce`` folder.

Rattler-census variants (:func:`granjax.topology.load_bearing_graph`'s options): a single pass
of the zero-or-one-contact rule (the paper's words: "particles with zero or one contact");
iterated removal without the island rule; iterated with it (this project's default); contacts
by geometric overlap instead of f_n > 0; contacts within a gap of 1e-4 and 1e-3 mean diameters
(:func:`granjax.topology.with_near_pairs`); rattlers and islands of the default counted apart.
Each is a mean over assemblies (the per-assembly value pooled over the window snapshots) ± its
standard error, with its paired difference from the default.

Deficit-angle variants (:func:`granjax.topology.deficit_angles` on other neighbour sets): the
neighbours are the load-bearing contacts (default), all touching neighbours (geometric
overlap, rattlers included), or the near neighbours within 1e-3 mean diameters; the n = 2
particles count as 2π − 2θ (default), as the squirt gap 4 arctan μ, or are excluded. Always
over the default census's load-bearing particles.

Writes ``DIR/rattler_variants.json`` ({"variants": [{"variant", "rattler_fraction", "sem",
"d_rattler_fraction", "d_rattler_fraction_sem", "default", "part_of_default"}], "run",
"inertial_number", "assemblies", "snapshots"}) and ``DIR/deficit_variants.json``
({"variants": [{"variant", "small_deg", "large_deg", "default"}], "default_reason", ...}).

Run:  python experiments/census_variants.py DIR [--run NAME]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from granjax import analysis, io, topology
from granjax.analysis import WINDOW, mean_sem

#: Gap tolerances of the near-neighbour variants, in mean diameters.
GAPS = (1e-4, 1e-3)
#: The gap of the near-neighbour deficit variant, in mean diameters.
DEFICIT_GAP = 1e-3
DEFAULT_CENSUS = "iterated, island rule (default)"
#: Rows that split the default census (rattlers and islands apart), not alternatives to it.
PARTS = ("rattlers only (of the default)", "islands only (of the default)")
DEFAULT_DEFICIT = "load-bearing contacts, n = 2 as 2π − 2θ"
DEFAULT_REASON = ("the neighbour set of the load-bearing graph whose n̄ and P_n the report "
                  "measures, and the deficit 2π − Σθ that Model II's geometry assigns to that "
                  "same set (for n = 2 the cyclic sum gives 2π − 2θ); the squirt gap is a "
                  "weight of Model II, not a measured angle, and excluding n = 2 drops "
                  "particles the graph keeps")


def _folder(out: Path, r: dict) -> Path:
    """The shear folder of one run of plan.json (its ``external`` folder, else
    ``out/runs/<name>``, as :func:`granjax.reproduce.run_folder`)."""
    return Path(r["external"]) if r.get("external") else out / "runs" / r["name"]


def lowest_run(out: Path) -> tuple[str, Path, float]:
    """(name, folder, I) of the run of ``out/plan.json`` with the lowest inertial number
    (main or the I series)."""
    from granjax.runs import read_run_info

    plan = json.loads((out / "plan.json").read_text())
    best = None
    for r in plan["runs"]:
        if r["name"] != "main" and not r["name"].startswith("limit_"):
            continue
        folder = _folder(out, r)
        if not (folder / "history.csv").exists():
            continue
        i = float(read_run_info(folder)["inertial_number"])
        if best is None or i < best[2]:
            best = (r["name"], folder, i)
    if best is None:
        raise FileNotFoundError(f"census_variants: no finished run under {out}/runs")
    return best


def census(snap: topology.Snapshot, d_mean: float) -> dict[str, float]:
    """Rattler fraction of one snapshot by every census variant."""
    g = topology.load_bearing_graph(snap)
    n = snap.num_particles
    out = {
        "single pass (zero or one contact)": topology.load_bearing_graph(
            snap, iterate=False, largest_component=False).rattler_fraction,
        "iterated, no island rule": topology.load_bearing_graph(
            snap, largest_component=False).rattler_fraction,
        DEFAULT_CENSUS: g.rattler_fraction,
        "rattlers only (of the default)": float(g.rattlers.sum()) / n,
        "islands only (of the default)": float(g.islands.sum()) / n,
        "geometric overlap instead of f_n > 0": topology.load_bearing_graph(
            snap, contacts="overlap").rattler_fraction,
    }
    for gap in GAPS:
        near = topology.with_near_pairs(snap, gap * d_mean)
        out[f"contacts within a gap of {gap:g} d"] = topology.load_bearing_graph(
            near, contacts="overlap", gap=gap * d_mean).rattler_fraction
    return out


def _deficits_deg(snap, graph, keep_particles: np.ndarray, friction: float) -> dict:
    """{convention: (radius, deficit degrees)} over ``keep_particles`` of ``graph``'s nodes."""
    d = topology.deficit_angles(snap, graph)
    sel = np.isin(d.node_particles, keep_particles)
    rad, dfc, n = d.radius[sel], d.deficit[sel], d.coordination[sel]
    two = n == 2
    return {
        "n = 2 as 2π − 2θ": (rad, np.degrees(dfc)),
        "n = 2 as 4 arctan μ": (rad, np.degrees(np.where(two, 4 * np.arctan(friction), dfc))),
        "n = 2 excluded": (rad[~two], np.degrees(dfc[~two])),
    }


def deficit_sets(snap, d_mean: float, friction: float) -> dict:
    """{variant: (radius, deficit degrees)} of one snapshot, over the default census's
    load-bearing particles."""
    g = topology.load_bearing_graph(snap)
    keep = g.node_particles
    sets = {
        "load-bearing contacts": g,
        "all touching neighbours": topology.load_bearing_graph(
            snap, contacts="overlap", min_contacts=0, largest_component=False),
        f"near neighbours within {DEFICIT_GAP:g} d": topology.load_bearing_graph(
            topology.with_near_pairs(snap, DEFICIT_GAP * d_mean), contacts="overlap",
            gap=DEFICIT_GAP * d_mean, min_contacts=0, largest_component=False),
    }
    out = {}
    for name, graph in sets.items():
        for conv, v in _deficits_deg(snap, graph, keep, friction).items():
            out[f"{name}, {conv}"] = v
    return out


def variants(run: Path, friction: float, window=WINDOW) -> tuple[dict, dict, int, int]:
    """Per-assembly rattler fractions {variant: (B,)} and deficits {variant: ((B,), (B,))}
    (small, large; degrees), the assemblies and the snapshots."""
    files = analysis.snapshot_files(run, window)
    if not files:
        raise FileNotFoundError(f"census_variants: no snapshots of {run} in the window {window}")
    by_asm: dict[int, list] = {}
    for a, _, path in files:
        by_asm.setdefault(a, []).append(path)
    rattler: dict[str, list] = {}
    deficit: dict[str, list] = {}
    for a in sorted(by_asm):
        per: dict[str, list] = {}
        pooled: dict[str, list] = {}
        for path in by_asm[a]:
            snap = topology.read_snapshot(path)
            d_mean = float(2 * np.mean(snap.radii))
            for k, v in census(snap, d_mean).items():
                per.setdefault(k, []).append(v)
            for k, v in deficit_sets(snap, d_mean, friction).items():
                pooled.setdefault(k, []).append(v)
        for k, v in per.items():
            rattler.setdefault(k, []).append(float(np.mean(v)))
        for k, v in pooled.items():
            rad = np.concatenate([x[0] for x in v])
            dfc = np.concatenate([x[1] for x in v])
            cut = 0.5 * (rad.min() + rad.max())  # as the report's deficits: two sizes
            deficit.setdefault(k, []).append((np.nanmean(dfc[rad <= cut]),
                                              np.nanmean(dfc[rad > cut])))
    return ({k: np.asarray(v) for k, v in rattler.items()},
            {k: np.asarray(v) for k, v in deficit.items()}, len(by_asm), len(files))


def main(argv=None) -> None:
    from granjax.runs import read_run_info

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path, help="a granjax reproduce folder")
    ap.add_argument("--run", default=None, help="run name (default: the lowest-I run)")
    args = ap.parse_args(argv)
    out = args.dir
    if args.run:
        plan = json.loads((out / "plan.json").read_text())
        r = next((x for x in plan["runs"] if x["name"] == args.run), None)
        if r is None:
            raise SystemExit(f"--run: {args.run!r} is not a run of {out}/plan.json")
        folder = _folder(out, r)
        name, inertial = args.run, float(read_run_info(folder)["inertial_number"])
    else:
        name, folder, inertial = lowest_run(out)
    info = read_run_info(folder)
    friction = float(np.mean(info["friction"]))
    rat, dfc, b, n = variants(folder, friction)
    base = rat[DEFAULT_CENSUS]
    rows = []
    for k, v in rat.items():
        m, s = mean_sem(v)
        dm, ds = mean_sem(v - base)
        rows.append({"variant": k, "rattler_fraction": m, "sem": s, "d_rattler_fraction": dm,
                     "d_rattler_fraction_sem": ds, "default": k == DEFAULT_CENSUS,
                     "part_of_default": k in PARTS})
    meta = {"run": name, "inertial_number": inertial, "assemblies": b, "snapshots": n,
            "window": list(WINDOW)}
    io.atomic_write_json(out / "rattler_variants.json", {"variants": rows, **meta})
    drows = []
    for k, v in dfc.items():
        drows.append({"variant": k, "small_deg": float(np.mean(v[:, 0])),
                      "small_sem": mean_sem(v[:, 0])[1], "large_deg": float(np.mean(v[:, 1])),
                      "large_sem": mean_sem(v[:, 1])[1], "default": k == DEFAULT_DEFICIT})
    io.atomic_write_json(out / "deficit_variants.json",
                         {"variants": drows, "default_reason": DEFAULT_REASON,
                          "friction": friction, **meta})
    print(f"{name}: I = {inertial:.3g}, {b} assemblies, {n} snapshots")
    for r in rows:
        print(f"  {r['variant']:42s} {100 * r['rattler_fraction']:6.2f} ± "
              f"{100 * r['sem']:.2f} %  Δ {100 * r['d_rattler_fraction']:+6.2f} ± "
              f"{100 * r['d_rattler_fraction_sem']:.2f}")
    for r in drows:
        print(f"  {r['variant']:58s} {r['small_deg']:6.1f}° {r['large_deg']:6.1f}°")
    print(f"wrote {out}/rattler_variants.json, deficit_variants.json")


if __name__ == "__main__":
    main()
