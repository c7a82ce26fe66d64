"""The near-contact census (contacts within a gap of 1e-3 mean diameters counted as contacts)
checked against n̄, on committed critical-state graphs.

The census that brings the rattler fraction nearest the paper's ≈ 11 % also changes the
load-bearing graph, so its n̄ must be checked against the paper's 3.23 too. Pure analysis of
snapshots (no DEM); by default the two committed ones of ``tests/data/critical676``. Writes
``OUT/summary.json`` and ``OUT/section.md`` (a section of the reports)::

    python experiments/near_contact_census.py --out results/near_contact_census
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from granjax import io, paper, topology
from granjax.reproduce._verdicts import phrase, verdict

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_GRAPHS = sorted((ROOT / "tests" / "data" / "critical676").glob("*.npz"))
#: The gap of the near-contact census, in mean diameters.
GAP = 1e-3


def counts(snap: topology.Snapshot, gap: float | None) -> dict:
    """n̄ (load-bearing, 2 × contacts / particles) and rattler fraction of one snapshot by the
    default census (``gap`` None) or with the pairs within ``gap`` mean diameters added."""
    if gap is None:
        g = topology.load_bearing_graph(snap)
    else:
        d = gap * float(2 * np.mean(snap.radii))
        g = topology.load_bearing_graph(topology.with_near_pairs(snap, d), contacts="overlap",
                                        gap=d)
    return {"mean_coordination": float(g.mean_coordination),
            "rattler_fraction": float(g.rattler_fraction)}


def run(graphs: list[Path], out: Path) -> dict:
    """Both censuses on every graph; paired differences (near − default) with the s.e. of
    their mean over the graphs (None for one graph)."""
    rows = []
    for p in graphs:
        snap = topology.read_snapshot(p)
        rows.append({"snapshot": p.name, "default": counts(snap, None),
                     "near": counts(snap, GAP)})
    doc = {"source": f"{len(graphs)} committed critical-state graphs (tests/data/critical676: "
                     "676 disks, μ = 0.5, increment 1e-6, strain 0.25)", "gap": GAP,
           "graphs": rows}
    for key in ("mean_coordination", "rattler_fraction"):
        d = np.array([r["near"][key] - r["default"][key] for r in rows])
        doc[f"d_{key}"] = float(d.mean())
        doc[f"d_{key}_sem"] = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else None
        doc[f"near_{key}"] = float(np.mean([r["near"][key] for r in rows]))
        doc[f"default_{key}"] = float(np.mean([r["default"][key] for r in rows]))
    out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(out / "summary.json", doc)
    write_section(doc, out / "section.md")
    return doc


def write_section(doc: dict, path: Path) -> str:
    """The section's prose from ``doc``; the n̄ verdict by the reports' rule."""
    n_sem = doc["d_mean_coordination_sem"]
    shift = verdict("near_contact_census.d_mean_coordination", doc["d_mean_coordination"],
                    n_sem, 0.0)
    near = [r["near"]["mean_coordination"] for r in doc["graphs"]]
    near_se = float(np.std(near, ddof=1) / np.sqrt(len(near))) if len(near) > 1 else None
    v = verdict("near_contact_census.mean_coordination", doc["near_mean_coordination"],
                near_se, paper.MEAN_COORDINATION)
    text = "\n".join([
        f"On {doc['source']}, contacts within a gap of {doc['gap']:g} d counted as contacts "
        f"(the census variant nearest the paper's rattlers): rattlers "
        f"{100 * doc['default_rattler_fraction']:.1f} % → "
        f"{100 * doc['near_rattler_fraction']:.1f} % ({100 * doc['d_rattler_fraction']:+.1f} "
        f"points), n̄ {doc['default_mean_coordination']:.3f} → "
        f"{doc['near_mean_coordination']:.3f} ({doc['d_mean_coordination']:+.3f}"
        + (f" ± {n_sem:.3f} paired over the graphs, {phrase(shift, 3, what='')}"
           .replace("  ", " ") if n_sem is not None else "") + "). "
        f"The near-contact n̄ itself is {phrase(v, 3)} (its s.e. over the graphs, "
        f"{len(near) - 1} dof). These graphs are at the paper increment's I (9.2e-4), not the "
        "lowest-I run's; the same shift on the lowest-I run's n̄ would put it well above the "
        "paper's, so a census that lowers the rattlers this way does not reproduce the paper's "
        "n̄ and is not adopted for its rattler fraction alone.", ""])
    io.atomic_write_text(path, text)
    return text


def main(argv=None) -> int:
    """CLI: ``--graphs`` snapshots (default the committed two), ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graphs", nargs="*", type=Path, default=DEFAULT_GRAPHS)
    ap.add_argument("--out", type=Path, default=Path("results/near_contact_census"))
    a = ap.parse_args(argv)
    print(write_section(run(a.graphs, a.out), a.out / "section.md"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
