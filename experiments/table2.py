"""Table 2: distances of Models I, II, III (both readings) from the DEM's P_n.

Pools the coordination histogram of the load-bearing particles over the snapshots of a
``granjax shear`` run at or beyond ``--min-strain`` (the critical state; the paper pools
five strains in 16–25 %), solves every model at the measured n̄, and writes the distances
of Eq. (distance2) beside the paper's (0.268, 0.077, 0.019). Also fits an effective
friction of Models II and III to the measured P_n (``entropy.fit_friction``) and evaluates
Model II with the paper's measured deficits (162°, 172°) as pre-knowledge.

Writes ``results/table2/table2.json`` and ``table2.png``.

Run:  python experiments/table2.py --snapshots RUN/snapshots [--min-strain 0.16] [--out results]
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from granjax import entropy, io, plotting, topology  # noqa: E402

PAPER = {"model1": 0.268, "model2": 0.077, "model3": 0.019}


@dataclasses.dataclass(frozen=True)
class Config:
    snapshots: str
    min_strain: float = 0.16
    friction: float = 0.5
    diameters: tuple[float, ...] = (1.0, 1.5)
    fractions: tuple[float, ...] = (2.25 / 3.25, 1 / 3.25)
    n_max: int = 7
    out: str = "results"


@dataclasses.dataclass(frozen=True)
class _Measured:
    values: np.ndarray
    marginal: np.ndarray


def pooled_coordination(cfg: Config):
    files = sorted(Path(cfg.snapshots).glob("*.npz"))
    stats, used = [], []
    for f in files:
        snap = topology.read_snapshot(f)
        strain = float((snap.meta or {}).get("strain", 0.0))  # meta is parsed JSON
        if strain + 1e-12 < cfg.min_strain:
            continue
        graph = topology.load_bearing_graph(snap)
        stats.append(topology.graph_statistics(graph, topology.faces(graph)))
        used.append(f.name)
    if not stats:
        raise SystemExit(f"no snapshot at strain >= {cfg.min_strain} in {cfg.snapshots}")
    return topology.pool_statistics(stats), used


def run(cfg: Config) -> dict:
    pooled, used = pooled_coordination(cfg)
    probs = np.asarray(pooled.coordination_probabilities, dtype=float)
    values = np.arange(probs.size)
    dem = _Measured(values=values, marginal=probs)
    nbar = float(pooled.mean_coordination)
    prior = entropy.packing_prior(cfg.diameters, cfg.fractions, cfg.friction)
    models = {
        "model1": entropy.maxent_particles(nbar, n_max=cfg.n_max),
        "model2": prior,
        "model3_cell": entropy.minxent_particles(nbar, prior, reading="cell"),
        "model3_spread": entropy.minxent_particles(nbar, prior, reading="spread"),
        "model2_pre_knowledge": entropy.packing_prior(
            cfg.diameters, cfg.fractions, cfg.friction, mean_deficit=np.radians([162.0, 172.0])
        ),
    }
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        distances = {k: float(entropy.distance(m, dem)) for k, m in models.items()}
    p_dem = np.zeros(prior.values.shape[0])
    for v, p in zip(values, probs, strict=True):
        if 2 <= v < 2 + p_dem.size:
            p_dem[v - 2] = p
    fits = {}
    for model in ("model2", "model3"):
        fit = entropy.fit_friction(
            p_dem / p_dem.sum(),
            cfg.diameters,
            cfg.fractions,
            model=model,
            mean_coordination=nbar,
            start=cfg.friction,
        )
        fits[model] = {"friction": fit.friction, "distance": fit.loss, "converged": fit.converged}
    return {
        "config": dataclasses.asdict(cfg),
        "snapshots": used,
        "mean_coordination": nbar,
        "rattler_fraction": float(pooled.rattler_fraction),
        "dem_probabilities": {
            str(int(v)): float(p) for v, p in zip(values, probs, strict=True) if p > 0
        },
        "distances": distances,
        "paper_distances": PAPER,
        "warnings": [str(w.message) for w in caught],
        "fitted_friction": fits,
        "_models": models,
        "_dem": dem,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--snapshots", required=True, help="folder of snapshot .npz files")
    ap.add_argument("--min-strain", type=float, default=Config.min_strain)
    ap.add_argument("--out", default=Config.out)
    args = ap.parse_args(argv)
    cfg = Config(snapshots=args.snapshots, min_strain=args.min_strain, out=args.out)
    doc = run(cfg)
    models, dem = doc.pop("_models"), doc.pop("_dem")
    out = Path(cfg.out) / "table2"
    io.atomic_write_json(out / "table2.json", doc)
    print(
        f"DEM: {len(doc['snapshots'])} snapshots, n̄ = {doc['mean_coordination']:.4f}, "
        f"rattlers {100 * doc['rattler_fraction']:.1f} %"
    )
    for k, d in doc["distances"].items():
        paper = PAPER.get(k.split("_")[0] if k.startswith("model3") else k, None)
        note = f"   (paper {paper})" if paper is not None and "knowledge" not in k else ""
        print(f"  {k:22s} {d:.4f}{note}")
    for k, f in doc["fitted_friction"].items():
        print(f"  fitted μ_eff for {k}: {f['friction']:.3f} (distance {f['distance']:.4f})")
    k = 8
    curves = [(name, m.values[: k - 1], m.marginal[: k - 1]) for name, m in models.items()]
    fig = plotting.plot_distributions(
        curves,
        xlabel="coordination number n",
        title="Models against the DEM (Table 2)",
        measured=("DEM", dem.values[2 : k + 1], dem.marginal[2 : k + 1]),
    )
    plotting.save_png(fig, out / "table2.png")
    print(f"wrote {out}/table2.json and table2.png")


if __name__ == "__main__":
    main()
