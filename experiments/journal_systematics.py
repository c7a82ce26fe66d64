"""H_l's systematic errors and the seed dependence of the journal, on committed graphs.

Pure analysis of critical-state snapshots (no DEM): by default the two committed ones of
``tests/data/critical676`` (676 disks, μ = 0.5, increment 1e-6, strain 0.25). It measures

- the terminus-rule systematic: pooled H_l (Eq. Hl) of the journals with the terminus rule
  ``last-new`` minus that with ``run-end`` (the reports' rule), on the same graphs;
- the forced-entry systematic: pooled H_l with the closing rule's forced entries left out
  minus with them in (they enter P_{l,ΔM} when their ΔM lies in 1 … l − 1);
- on one graph, from the default seed and ``--seeds`` random ones: the fraction of faces that
  keep their ΔM between two seeds (five-sided faces, and every face), against the
  probability sum_m q_m^2 that two independent draws from the graph's own ΔM distribution
  agree (the random-redraw reading); and the relative std of P_5,ΔM over the seeds beside the
  binomial floor sqrt((1 − q)/(n_5 q)) of a journal that re-draws each face's ΔM per seed;
- the same spread with the seeds restricted to the default face's vertices, then to the faces
  within one and two rings of it.

Writes ``OUT/summary.json`` (read by ``granjax reproduce --report-only`` as the reports'
``journal_entropy_systematic`` and ``seed_delta_m_persistence``) and ``OUT/section.md``::

    python experiments/journal_systematics.py --out results/journal_systematics
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from granjax import io, topology
from granjax.reproduce._verdicts import verdict, ztext

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_GRAPHS = sorted((ROOT / "tests" / "data" / "critical676").glob("*.npz"))


def _counts(journals, forced: bool) -> np.ndarray:
    """Pooled (l, ΔM) counts of real entries (seed excluded), forced entries in or out."""
    rows = []
    for j in journals:
        keep = ~j.pseudo[1:] & (np.ones_like(j.pseudo[1:]) if forced else ~j.forced[1:])
        rows.append(j.entries[1:][keep])
    pairs = np.concatenate(rows)
    ok = (pairs[:, 0] >= 3) & (pairs[:, 1] >= 1) & (pairs[:, 1] <= pairs[:, 0] - 1)
    pairs = pairs[ok]
    size = int(pairs.max()) + 1
    return np.bincount(pairs[:, 0] * size + pairs[:, 1],
                       minlength=size * size).reshape(size, size)


def entropy_of(counts: np.ndarray) -> float:
    """H_l of (l, ΔM) counts (paper Eq. Hl; :class:`granjax.topology.JournalStatistics`)."""
    return float(topology.JournalStatistics(counts=counts, min_valence=3).entropy)


def delta_m_by_face(j) -> dict[int, tuple[int, int]]:
    """{map face: (l, ΔM)} of a journal's real, unforced entries (seed excluded)."""
    keep = np.flatnonzero(~j.pseudo & ~j.forced)
    keep = keep[keep > 0]
    return {int(j.faces[k]): (int(j.entries[k, 0]), int(j.entries[k, 1])) for k in keep}


def persistence(maps: list[dict], valence: int | None) -> dict:
    """Fraction of faces (of ``valence``, or all) with the same ΔM in two journals, averaged
    over the pairs (seed 0, seed k), against sum_m q_m^2 of the pooled ΔM distribution."""
    fracs, dms = [], []
    for m in maps:
        dms += [d for f, (l_, d) in m.items() if valence is None or l_ == valence]
    for other in maps[1:]:
        common = [f for f in maps[0] if f in other
                  and (valence is None or maps[0][f][0] == valence)]
        if common:
            fracs.append(np.mean([maps[0][f][1] == other[f][1] for f in common]))
    if valence is None:  # the random reading per valence, weighted by the faces of each l
        ls = np.array([l_ for m in maps for (l_, _d) in m.values()])
        ds = np.array([d for m in maps for (_l, d) in m.values()])
        chance = 0.0
        for v in np.unique(ls):
            q = np.bincount(ds[ls == v]) / np.sum(ls == v)
            chance += np.mean(ls == v) * float(np.sum(q**2))
    else:
        q = np.bincount(np.asarray(dms)) / len(dms)
        chance = float(np.sum(q**2))
    f = np.asarray(fracs)
    return {"kept": float(f.mean()), "kept_sem": float(f.std(ddof=1) / math.sqrt(f.size)),
            "random_redraw": chance, "pairs": int(f.size)}


def p5_spread(journals) -> tuple[list[float], list[float], float]:
    """(relative std over the journals of P_5,ΔM for ΔM = 1 … 4, the binomial floor of each,
    mean number of five-sided faces)."""
    p, n5 = [], []
    for j in journals:
        c = _counts([j], forced=True)
        total = c.sum()
        p.append([c[5, m] / total if c.shape[0] > 5 else 0.0 for m in range(1, 5)])
        n5.append(c[5, 1:5].sum() if c.shape[0] > 5 else 0)
    p = np.asarray(p)
    rel = p.std(0, ddof=1) / p.mean(0)
    q = p.mean(0) / p.mean(0).sum()
    floor = np.sqrt((1 - q) / (np.mean(n5) * q))
    return rel.tolist(), floor.tolist(), float(np.mean(n5))


def ring_faces(faces, start: int, rings: int) -> list[int]:
    """The faces within ``rings`` edge-adjacent steps of face ``start`` (real faces only)."""
    seen, front = {start}, [start]
    for _ in range(rings):
        nxt = []
        for f in front:
            for h in faces.face_halfedges[faces.face_ptr[f]:faces.face_ptr[f + 1]]:
                g = int(faces.face[faces.twin[h]])
                if g not in seen and faces.real[g]:
                    seen.add(g)
                    nxt.append(g)
        front = nxt
    return sorted(seen)


def _journals(faces, seeds, terminus="run-end"):
    out = []
    for s in seeds:
        try:
            out.append(topology.journal(faces, seed=s, terminus=terminus))
        except topology.JournalError:
            continue
    return out


def run(graphs: list[Path], seeds: int, out: Path) -> dict:
    """Every measurement of the module docstring on ``graphs``; writes ``out``."""
    fcs = [topology.faces(topology.load_bearing_graph(topology.read_snapshot(p)))
           for p in graphs]
    h, forced_frac = {}, []
    for term in topology.TERMINI:
        js = [topology.journal(fc, terminus=term) for fc in fcs]
        h[term] = {"forced_in": entropy_of(_counts(js, True)),
                   "forced_out": entropy_of(_counts(js, False))}
        if term == "run-end":
            forced_frac = [float(j.forced.sum() / j.num_real) for j in js]
    fc = fcs[0]
    default = topology.default_seed(fc)
    rnd = [default, *topology.random_seeds(fc, seeds, rng_seed=0)]
    js = _journals(fc, rnd)
    maps = [delta_m_by_face(j) for j in js]
    rel, floor, n5 = p5_spread(js)
    restricted = {}
    for name, rings in (("default_face", 0), ("one_ring", 1), ("two_rings", 2)):
        seeds_r = [(f, int(v)) for f in ring_faces(fc, default[0], rings)
                   for v in np.unique(fc.origin[fc.face_halfedges[
                       fc.face_ptr[f]:fc.face_ptr[f + 1]]])]
        jr = _journals(fc, seeds_r)
        r_rel = p5_spread(jr)[0] if len(jr) > 2 else None
        restricted[name] = {"seeds": len(jr), "p5_relative_std": r_rel,
                            "largest": max(r_rel) if r_rel else None}
    doc = {
        "source": f"{len(graphs)} committed critical-state graphs (tests/data/critical676: "
                  "676 disks, μ = 0.5, increment 1e-6, strain 0.25)",
        "graphs": len(graphs), "snapshots": [p.name for p in graphs],
        "entropy": h,
        "terminus_shift": h["last-new"]["forced_in"] - h["run-end"]["forced_in"],
        "forced_shift": h["run-end"]["forced_out"] - h["run-end"]["forced_in"],
        "forced_fraction": float(np.mean(forced_frac)),
        "seed_study": {"graph": graphs[0].name, "seeds": len(js),
                       "persistence_l5": persistence(maps, 5),
                       "persistence_all": persistence(maps, None),
                       "p5_relative_std": rel, "p5_random_floor": floor,
                       "five_sided_faces": n5, "restricted": restricted},
    }
    out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(out / "summary.json", doc)
    write_section(doc, out / "section.md")
    return doc


def write_section(doc: dict, path: Path) -> str:
    """The section's prose, every number from ``doc``."""
    h = doc["entropy"]
    sd = doc["seed_study"]
    p5 = sd["persistence_l5"]
    big = max(sd["p5_relative_std"])
    k = sd["p5_relative_std"].index(big)
    rs = sd["restricted"]
    v = verdict("seed_delta_m_persistence", p5["kept"], p5["kept_sem"], p5["random_redraw"])
    near = {"above": "more often than random re-drawing", "below": "less often than random "
            "re-drawing"}.get(v["words"], "as often as random re-drawing, within the errors")
    near += f", {ztext(v)}"
    lines = [
        f"On {doc['source']}, every journal complete (torus reading):", "",
        f"- H_l with the terminus rule run-end (the reports' rule) {h['run-end']['forced_in']:.4f}"
        f", last-new {h['last-new']['forced_in']:.4f}: terminus systematic "
        f"{doc['terminus_shift']:+.4f}.",
        f"- Forced entries are {100 * doc['forced_fraction']:.1f} % of each journal's real "
        f"faces; leaving them out moves H_l (run-end) to {h['run-end']['forced_out']:.4f}: "
        f"{doc['forced_shift']:+.4f}.",
        f"- On `{sd['graph']}`, {sd['seeds']} seeds: {100 * p5['kept']:.1f} ± "
        f"{100 * p5['kept_sem']:.1f} % of the five-sided faces keep their ΔM between the "
        f"default seed and another, against {100 * p5['random_redraw']:.1f} % if each seed "
        f"re-drew ΔM from the graph's own distribution (kept {near}); every face: "
        f"{100 * sd['persistence_all']['kept']:.1f} % against "
        f"{100 * sd['persistence_all']['random_redraw']:.1f} %.",
        f"- The largest relative std of P_5,ΔM over the seeds is {100 * big:.1f} % (ΔM = "
        f"{k + 1}); the random-redraw floor with the graph's {sd['five_sided_faces']:.0f} "
        f"five-sided faces is {100 * sd['p5_random_floor'][k]:.1f} % there.",
        "- Seeds restricted to the default face's vertices, then to the faces within one and "
        "two rings of it: largest relative std "
        + ", ".join(f"{100 * rs[n]['largest']:.1f} % ({rs[n]['seeds']} seeds)"
                    if rs[n]["largest"] is not None else f"— ({rs[n]['seeds']} seeds)"
                    for n in ("default_face", "one_ring", "two_rings")) + ".",
    ]
    text = "\n".join(lines) + "\n"
    io.atomic_write_text(path, text)
    return text


def main(argv=None) -> int:
    """CLI: ``--graphs`` snapshots (default the committed two), ``--seeds``, ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graphs", nargs="*", type=Path, default=DEFAULT_GRAPHS)
    ap.add_argument("--seeds", type=int, default=49)
    ap.add_argument("--out", type=Path, default=Path("results/journal_systematics"))
    a = ap.parse_args(argv)
    doc = run(a.graphs, a.seeds, a.out)
    print(json.dumps({k: doc[k] for k in ("terminus_shift", "forced_shift",
                                          "forced_fraction")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
