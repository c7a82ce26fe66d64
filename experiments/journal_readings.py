"""The journal's readings compared (paper Section 2, Figs. 2 and 4): torus against lifted.

For each set of snapshots given (folders of ``.npz``, e.g. the critical-state snapshots of a
``granjax shear`` run) and each reading/terminus: pseudo-faces per real face, forced entries
per graph, <ΔM> - n̄/(n̄ - 2) (Eq. avgMi) per graph, P(ΔM | l) for l = 5 and 7 with 16-84 %
bootstrap intervals over graphs, H_l of the pooled journals against Model I at the same n̄
(Eq. Hl), and the seed study of the paper (one graph, 50 seeds: std/mean of P_{5,ΔM} and of
H_l; the paper: < 9 % and < 0.5 %). Lattices (triangular, square, honeycomb) for the terminus
rules: pseudo-faces and P/sqrt(L) of the lifted patch after L and 4 L faces (a round patch
keeps P/sqrt(L) constant), and the fraction of the torus the spiral reaches before its first
full lap of pseudo-faces.

Writes ``OUT/journal_readings/readings.json`` and prints a Markdown table.

Usage::

    python experiments/journal_readings.py SNAPSHOT_DIR [...] \\
        [--seeds 50] [--bootstrap 1000] [--out results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import numpy as np

from granjax import entropy, io, paper, topology
from granjax.topology import testing

VARIANTS = [("torus", "run-end"), ("torus", "last-new"), ("lifted", "last-new"),
            ("lifted", "run-end")]  # fmt: skip


def conditional(counts: np.ndarray, l: int) -> np.ndarray:
    """P(ΔM | l) for ΔM = 1 .. l - 1 from a counts[l, ΔM] table."""
    row = np.zeros(l - 1)
    if l < counts.shape[0]:
        row = counts[l, 1:l].astype(float)
    return row / row.sum() if row.sum() else row


def shapes(journals, rng, bootstrap: int) -> dict:
    counts = [topology.journal_statistics(j).counts for j in journals]
    size = max(c.shape[0] for c in counts)
    table = np.zeros((len(counts), size, size))
    for k, c in enumerate(counts):
        table[k, : c.shape[0], : c.shape[1]] = c
    out = {}
    for l in (5, 7):
        point = conditional(table.sum(0), l)
        boots = np.array([conditional(table[rng.integers(0, len(counts), len(counts))].sum(0), l)
                          for _ in range(bootstrap)])  # fmt: skip
        out[str(l)] = {"p": point.tolist(), "lo": np.percentile(boots, 16, 0).tolist(),
                       "hi": np.percentile(boots, 84, 0).tolist()}  # fmt: skip
    return out


def graph_set(folder: Path) -> list[tuple]:
    out = []
    for p in sorted(folder.glob("*.npz")):
        graph = topology.load_bearing_graph(topology.read_snapshot(p))
        faces = topology.faces(graph)
        if faces.cellular:
            out.append((p.name, graph, faces))
    return out


def measure(graphs, reading, terminus, seeds, bootstrap) -> dict:
    rng = np.random.default_rng(0)
    js = [topology.journal(f, reading=reading, terminus=terminus) for _, _, f in graphs]
    pooled = topology.journal_statistics(js)
    nbar = 2 * sum(g.num_edges for _, g, _ in graphs) / sum(g.num_nodes for _, g, _ in graphs)
    dm = [topology.journal_statistics(j).mean_delta_m - g.mean_coordination /
          (g.mean_coordination - 2) for (_, g, _), j in zip(graphs, js, strict=True)]  # fmt: skip
    study = topology.seed_study(graphs[0][2], seeds - 1, rng_seed=0, reading=reading,
                                terminus=terminus)  # fmt: skip
    ok = study.probabilities[~study.failed]
    p5 = ok[:, 5, 1:5] if ok.shape[1] > 5 else np.zeros((len(ok), 4))
    return {
        "reading": reading, "terminus": terminus, "graphs": len(graphs),
        "pseudo_per_face": sum(int(j.pseudo.sum()) for j in js) / sum(j.num_real for j in js),
        "forced_per_graph": float(np.mean([j.forced.sum() for j in js])),
        "faces_per_graph": float(np.mean([j.num_real for j in js])),
        "cell_faces_per_graph": float(np.mean([f.num_faces for _, _, f in graphs])),
        "delta_m_excess_mean": float(np.mean(dm)),
        "delta_m_excess_range": [float(np.min(dm)), float(np.max(dm))],
        "shape": shapes(js, rng, bootstrap),
        "entropy": pooled.entropy, "model1_entropy": float(entropy.maxent_voids(nbar).entropy),
        "mean_coordination": nbar,
        "seed_study": {"graph": graphs[0][0], "seeds": int(study.entropy.size),
                       "p5_relative_std": (p5.std(0, ddof=1) / p5.mean(0)).tolist(),
                       "entropy_relative_std": study.entropy_std / study.entropy_mean},
    }  # fmt: skip


def lattices() -> list[dict]:
    rows = []
    for kind, n in [("triangular", 16), ("square", 16), ("honeycomb", 18)]:
        faces = testing.analysed(testing.lattice(kind, n, n))[2]
        L = faces.num_faces
        for terminus in topology.TERMINI:
            row = {"lattice": f"{kind} {n}x{n}", "terminus": terminus}
            for factor in (1, 4):
                j = topology.journal(faces, reading="lifted", terminus=terminus,
                                     num_faces=factor * L)  # fmt: skip
                row[f"lifted_{factor}L"] = {
                    "pseudo_per_face": float(j.pseudo.sum() / j.num_real),
                    "P_over_sqrtL": float(j.perimeter / np.sqrt(j.num_real)),
                }
            t = topology.journal(faces, terminus=terminus)
            first = int(np.flatnonzero(t.forced)[0])
            row["torus_reached_before_first_stall"] = float((~t.pseudo[:first]).sum() / L)
            rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="folders of snapshots (.npz)")
    ap.add_argument("--seeds", type=int, default=paper.SEEDS)
    ap.add_argument("--bootstrap", type=int, default=1000)
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    doc = {"lattices": lattices(), "sets": {}}
    for row in doc["lattices"]:
        print(json.dumps(row))
    print("| set | reading | terminus | pseudo/face | forced/graph | <ΔM> - n̄/(n̄-2) | "
          "P(ΔM|5) [16-84 %] | P(ΔM|7) | H_l | Model I | seed spread P5 | seed spread H_l |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for folder in args.folders:
        graphs = graph_set(folder)
        res = [measure(graphs, r, t, args.seeds, args.bootstrap) for r, t in VARIANTS]
        doc["sets"][str(folder)] = res
        for r in res:
            def fmt(s):
                return " ".join(f"{p:.3f} [{a:.3f}, {b:.3f}]" for p, a, b in
                                zip(s["p"], s["lo"], s["hi"], strict=True))  # fmt: skip
            ss = r["seed_study"]
            print(f"| {folder.name} ({r['graphs']}, n̄ {r['mean_coordination']:.3f}) | "
                  f"{r['reading']} | {r['terminus']} | {r['pseudo_per_face']:.2f} | "
                  f"{r['forced_per_graph']:.1f} | {r['delta_m_excess_mean']:+.4f} | "
                  f"{fmt(r['shape']['5'])} | {fmt(r['shape']['7'])} | {r['entropy']:.3f} | "
                  f"{r['model1_entropy']:.3f} | "
                  f"{' '.join(f'{x:.0%}' for x in ss['p5_relative_std'])} | "
                  f"{ss['entropy_relative_std']:.2%} |", flush=True)
    out = Path(args.out) / "journal_readings"
    io.atomic_write_json(out / "readings.json", doc)
    print(f"wrote {out / 'readings.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
