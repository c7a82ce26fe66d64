"""Which reading of the paper's spiral (Section 2, Fig. 2) gives a round patch? Diagnostics.

Measures, for several readings of "the terminal vertex of the previous face" and two
diagnostic variants that are not readings of the paper, on lattices, bond-diluted triangular
lattices, random packings (the tests' generator, 400 disks) and the benchmark graphs
(``benchmarks/topology.py``, first 5): pseudo-faces per real face, perimeter P / L and
P / sqrt(L) after L and 4 L real faces (L = faces per cell), <ΔM> against n̄/(n̄ - 2), <l>,
and H_l of the real faces (paper Eq. Hl). A round patch has P / sqrt(L) constant in L; a
dendritic one has P / L constant.

Readings (where the terminus goes after a real face added from terminus t, sharing the
perimeter run t .. e and adding new nodes n_1 .. n_{ΔM-1}, n_1 next to e):

* ``last-new``: n_1, or t when ΔM = 1 (the package's reading, DESIGN.md);
* ``last-new/e``: n_1, or e when ΔM = 1;
* ``run-end``: e;
* ``list-end``: the last node of the face listed clockwise from t (n_{ΔM-1}, or e);
* ``stay``: t.

Diagnostics (not the paper's rules):

* ``backup``: ``last-new``, but where the candidate at t holds the perimeter edge behind t
  (t saturated: no edge of t left outside the patch) the terminus steps back one node
  instead of a pseudo-face. A decoder cannot follow this (it does not know which perimeter
  nodes are saturated), so it is not a journal; it tests whether the deferral at saturated
  nodes is what makes the patch ragged.
* ``torus``: ``last-new`` on the periodic map itself (no lifting: each face at most once),
  stopped at the first full lap of pseudo-faces; reports the fraction of the L faces reached.

Also printed: the encode -> decode -> encode round trip of our reading on every graph, the
seed study of the paper (std/mean of P_{5,ΔM} and of H_l over 50 random seeds on one random
packing) for ``last-new``, ``backup`` and ``torus``, and per row the share of the
pseudo-faces at a saturated terminus (the candidate holds the perimeter edge behind t) and
the share from conditions 2 and 3.

The variants are made by patching a copy of ``granjax.topology._journal`` (each patch is
checked to apply exactly once, so a change there fails loudly here). Runtime ~30 s.

Usage::

    PYTHONPATH=.:tests python experiments/journal_readings.py
"""

from __future__ import annotations

import dataclasses
import inspect
import sys
import types

import numpy as np

from granjax import topology
from granjax.topology import _journal

READINGS = ["last-new", "last-new/e", "run-end", "list-end", "stay"]


def _variant_module() -> types.ModuleType:
    src = inspect.getsource(_journal)
    patches = [
        (
            "        front = path[-1]\n",
            "        if TERMINUS == 'last-new':\n"
            "            front = path[-1]\n"
            "        elif TERMINUS == 'last-new/e':\n"
            "            front = path[-1] if new >= 2 else after\n"
            "        elif TERMINUS == 'run-end':\n"
            "            front = after\n"
            "        elif TERMINUS == 'list-end':\n"
            "            front = path[1] if new >= 2 else after\n"
            "        elif TERMINUS == 'stay':\n"
            "            front = path[0]\n",
        ),
        (
            "            reason = BEHIND\n        else:",
            "            reason = BEHIND\n"
            "            SATURATED[0] += 1\n"
            "            if BACKUP and front not in _nob:\n"
            "                _nob.add(front)\n"
            "                front = pb\n"
            "                continue\n"
            "        else:",
        ),
        ("    while n_real < num_faces:\n", "    _nob = set()\n    while n_real < num_faces:\n"),
        (
            "        lap = 0\n        valence = len(e)",
            "        lap = 0\n        _nob = set()\n        valence = len(e)",
        ),
        (
            "            if lap >= perimeter:\n                raise JournalError(",
            "            if lap >= perimeter and STOP:\n"
            "                break\n"
            "            if lap >= perimeter:\n"
            "                raise JournalError(",
        ),
        (
            "class JournalError",
            "TERMINUS = 'last-new'\nBACKUP = False\nSTOP = False\nSATURATED = [0]\n"
            "\n\nclass JournalError",
        ),
    ]
    for old, new in patches:
        if src.count(old) != 1:
            raise RuntimeError(f"patch does not apply once: {old!r}")
        src = src.replace(old, new)
    mod = types.ModuleType("_journal_variants")
    sys.modules[mod.__name__] = mod
    exec(compile(src, "_journal_variants", "exec"), mod.__dict__)
    return mod


def diluted_triangular(n: int, fraction: float, seed: int) -> topology.Faces:
    import test_topology_support as sup

    d = dict(sup.lattice("triangular", n, n, jitter=0.02, seed=seed))
    keep = np.random.default_rng(100 + seed).random(d["contacts"].shape[0]) >= fraction
    for key in ("contacts", "shifts", "normal_force", "tangential_force"):
        if key in d:
            d[key] = d[key][keep]
    return sup.analysed(d)[2]


def graph_sets() -> dict[str, list[topology.Faces]]:
    sys.path.insert(0, "benchmarks")
    import test_topology_support as sup
    from topology import make_snapshots  # benchmarks/topology.py

    def faces_of(snap):
        return topology.faces(topology.load_bearing_graph(topology.read_snapshot(snap)))

    sets = {
        "triangular 16x16": [
            sup.analysed(sup.lattice("triangular", 16, 16, seed=s))[2] for s in (0, 1)
        ],
        "square 16x16": [sup.analysed(sup.lattice("square", 16, 16, seed=s))[2] for s in (0, 1)],
        "honeycomb 18x18": [
            sup.analysed(sup.lattice("honeycomb", 18, 18, seed=s))[2] for s in (0, 1)
        ],
    }
    for frac in (0.2, 0.4):
        sets[f"triangular 20x20, {frac:.0%} bonds cut"] = [
            diluted_triangular(20, frac, s) for s in (0, 1)
        ]
    sets["random packing 400"] = [
        sup.analysed(sup.random_packing(n=400, seed=s, overlap=1.0015, iterations=600))[2]
        for s in (0, 1, 2)
    ]
    sets["benchmark graphs (5)"] = [faces_of(s) for s in make_snapshots(5, 0)]
    return {k: [f for f in v if f.cellular] for k, v in sets.items()}


def measure(mod, fs, factor=1, torus=False):
    js, perim, reached, nbar = [], [], [], []
    mod.SATURATED[0] = 0
    for f in fs:
        L = int(f.real.sum())
        m = f
        if torus:
            m = dataclasses.replace(f, offset=np.zeros_like(f.offset), shift=np.zeros_like(f.shift))
        j = mod.journal(m, num_faces=factor * L)
        js.append(j)
        perim.append((j.perimeter, j.num_real))
        reached.append(j.num_real / (factor * L))
        nbar.append(f.origin.shape[0] / f.num_nodes)
    st = topology.journal_statistics(list(js))
    p = np.array(perim, float)
    ps = sum(int(j.pseudo.sum()) for j in js) / sum(j.num_real for j in js)
    nb = float(np.mean(nbar))
    return {
        "pseudo/real": ps,
        "P/L": float(np.mean(p[:, 0] / p[:, 1])),
        "P/sqrtL": float(np.mean(p[:, 0] / np.sqrt(p[:, 1]))),
        "<dM>": st.mean_delta_m,
        "n/(n-2)": nb / (nb - 2),
        "H_l": st.entropy,
        "reached": float(np.mean(reached)),
        "saturated": mod.SATURATED[0] / max(1, sum(int(j.pseudo.sum()) for j in js)),
        "cond23": sum(int(np.isin(j.reason, (2, 3)).sum()) for j in js)
        / max(1, sum(int(j.pseudo.sum()) for j in js)),
    }


def seed_spread(mod, f, count=50, torus=False):
    """Spread over ``count`` random seeds: std/mean of P_{5,ΔM} (ΔM = 1..4) and of H_l."""
    m = f
    if torus:
        m = dataclasses.replace(f, offset=np.zeros_like(f.offset), shift=np.zeros_like(f.shift))
    p5, h = [], []
    for seed in topology.random_seeds(f, count, 0):
        st = topology.journal_statistics([mod.journal(m, seed=seed)])
        p5.append(st.counts[5, 1:5] / st.counts.sum())
        h.append(st.entropy)
    p5, h = np.array(p5), np.array(h)
    return p5.std(0) / p5.mean(0), h.std() / h.mean()


def model_one_entropy(mean_valence: float, l_max: int = 14) -> float:
    """H_l of Model I at this l̄: P_{l,ΔM} ∝ exp(-λ l) on l = 3..l_max, ΔM = 1..l-1."""
    ls = np.arange(3, l_max + 1)
    lo, hi = -5.0, 10.0
    for _ in range(200):  # bisection on λ: the mean valence decreases with λ
        lam = 0.5 * (lo + hi)
        w = (ls - 1) * np.exp(-lam * (ls - 3))
        lo, hi = (lam, hi) if (ls * w).sum() / w.sum() > mean_valence else (lo, lam)
    p = w / w.sum()
    return float(-(p * np.log(p / (ls - 1))).sum())


def main() -> int:
    mod = _variant_module()
    sets = graph_sets()
    print("encode -> decode -> encode, our reading, L faces, every graph:", end=" ")
    ok = [
        np.array_equal(r.entries, j.entries) and np.array_equal(r.pseudo, j.pseudo)
        for fs in sets.values()
        for f in fs
        for j in [topology.journal(f)]
        for r in [topology.encode_patch(topology.decode_journal(j.entries, j.pseudo))]
    ]
    print(f"{sum(ok)} of {len(ok)} round-trip")
    f = sets["random packing 400"][0]
    for label, backup, torus in [
        ("last-new", False, False),
        ("backup", True, False),
        ("torus", False, True),
    ]:
        mod.TERMINUS, mod.BACKUP, mod.STOP = "last-new", backup, torus
        p5, h = seed_spread(mod, f, torus=torus)
        print(
            f"seed spread ({label}, random packing 0, 50 seeds): "
            f"P_5,ΔM std/mean {np.round(p5, 2)}, H_l {h:.2%}"
        )
    print(f"Model I H_l at the paper's l̄ = 5.24: {model_one_entropy(5.24):.3f}")
    print("saturated: share of the pseudo-faces at a saturated terminus; cond 2/3: share from them")
    print(
        "| graphs | n̄ | l̄ | variant | faces | pseudo/real | P/L | P/√L | ⟨ΔM⟩ | n̄/(n̄-2) | H_l "
        "| saturated | cond 2/3 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, fs in sets.items():
        nb = np.mean([f.origin.shape[0] / f.num_nodes for f in fs])
        lb = np.mean([f.origin.shape[0] / f.real.sum() for f in fs])
        print(
            f"| {name} | {nb:.2f} | {lb:.2f} | Model I at this l̄ | | | | | | | "
            f"{model_one_entropy(lb):.3f} | | |"
        )
        runs = [(r, False, False) for r in READINGS] + [
            ("backup", True, False),
            ("torus", False, True),
        ]
        for label, backup, torus in runs:
            mod.TERMINUS = "last-new" if label in ("backup", "torus") else label
            mod.BACKUP, mod.STOP = backup, torus
            for factor in (1,) if torus else (1, 4):
                try:
                    r = measure(mod, fs, factor, torus)
                except mod.JournalError as exc:
                    print(f"| {name} | | | {label} | {factor} L | JournalError: {exc} |")
                    continue
                faces = f"{r['reached']:.0%} of L" if torus else f"{factor} L"
                sat = "-" if backup else f"{r['saturated']:.0%}"  # backup steps back instead
                print(
                    f"| {name} | {nb:.2f} | {lb:.2f} | {label} | {faces} | {r['pseudo/real']:.2f} "
                    f"| {r['P/L']:.2f} | {r['P/sqrtL']:.1f} | {r['<dM>']:.2f} "
                    f"| {r['n/(n-2)']:.2f} | {r['H_l']:.3f} | {sat} | {r['cond23']:.0%} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
