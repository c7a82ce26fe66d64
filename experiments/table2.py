"""Table 2: distances of Models I, II, III (both readings) from the DEM's P_n.

Pools the coordination histogram of the load-bearing particles over the snapshots of a
``granjax shear`` run at or beyond ``--min-strain`` (the critical state; the paper pools
five strains in 16–25 %), solves every model at the measured n̄ and writes the distances of
Eq. (distance2) with jackknife standard errors over assemblies beside the paper's
(:data:`granjax.paper.DISTANCES`) — :func:`granjax.reproduce.table2`, the same numbers
``granjax reproduce`` reports. Beyond the paper: an effective friction of Models II and III
fitted to the measured P_n (``entropy.fit_friction``) and Model II with the paper's measured
deficits (:data:`granjax.paper.DEFICIT_SMALL_DEG`, :data:`granjax.paper.DEFICIT_LARGE_DEG`) as
pre-knowledge.

Writes ``results/table2/table2.json``, ``table2.csv`` and ``table2.png``.

Run:  python experiments/table2.py --run RUN [--min-strain 0.16] [--out results]
      (RUN: the shear folder or its ``snapshots/``)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from granjax import entropy, io, paper, plotting, reproduce, runs  # noqa: E402
from granjax.analysis import model_distance  # noqa: E402
from granjax.figure_script import figure_main  # noqa: E402
from granjax.reproduce import DIAMETERS, FRACTIONS, models_at, pooled_coordination  # noqa: E402

PAPER = paper.DISTANCES


@dataclasses.dataclass(frozen=True)
class Config:
    run: str
    min_strain: float = runs.WINDOW[0]
    friction: float = 0.5
    out: str = "results"


def run(cfg: Config) -> dict:
    r = reproduce.analyse_run(cfg.run, journals=False, window=(cfg.min_strain, 10.0))
    out = Path(cfg.out) / "table2"
    doc = reproduce.table2(r, out)
    pn, nbar = pooled_coordination(r)
    pre = entropy.packing_prior(DIAMETERS, FRACTIONS, cfg.friction,
                                mean_deficit=np.radians([paper.DEFICIT_SMALL_DEG,
                                                        paper.DEFICIT_LARGE_DEG]))
    (doc["model2_pre_knowledge"],
     doc["model2_pre_knowledge_excluded_mass"]) = model_distance(pre.values, pre.marginal, pn)
    p_dem = pn[2:2 + 11]
    fits = {}
    for model in ("model2", "model3"):
        fit = entropy.fit_friction(np.pad(p_dem, (0, 11 - p_dem.size)) / p_dem.sum(),
                                   DIAMETERS, FRACTIONS, model=model, mean_coordination=nbar,
                                   start=cfg.friction)
        fits[model] = {"friction": fit.friction, "distance": fit.loss,
                       "converged": fit.converged}
    doc.update(config=dataclasses.asdict(cfg), mean_coordination=nbar,
               rattler_fraction=float(np.nanmean(r.stats.rattler_fraction)),
               snapshots=len(r.stats.snapshot_strains) * r.assemblies, fitted_friction=fits)
    io.atomic_write_json(out / "table2.json", reproduce.json_ready(doc))
    models = models_at(nbar, cfg.friction)
    models["model2_pre_knowledge"] = pre
    k = 8
    curves = [(name, np.asarray(m.values)[: k - 1], np.asarray(m.marginal)[: k - 1])
              for name, m in models.items()]
    fig = plotting.plot_distributions(curves, xlabel="coordination number n",
                                      title="Models against the DEM (Table 2)",
                                      measured=("DEM", np.arange(2, k + 1),
                                                np.pad(pn, (0, k + 1))[2:k + 1]))
    plotting.save_png(fig, out / "table2.png")
    return doc


def _summary(doc: dict) -> str:
    lines = [f"DEM: n̄ = {doc['mean_coordination']:.4f}, rattlers "
             f"{100 * doc['rattler_fraction']:.1f} %"]
    for name, d in doc["all"].items():
        lines.append(f"  {name:22s} {d:.4f} ± {doc['all_sem'][name]:.4f}   "
                     f"(paper {PAPER.get(name.split('_')[0])})")
    lines.append(f"  model2_pre_knowledge   {doc['model2_pre_knowledge']:.4f}")
    for name, f in doc["fitted_friction"].items():
        lines.append(f"  fitted μ_eff for {name}: {f['friction']:.3f} "
                     f"(distance {f['distance']:.4f})")
    lines.append(f"  Model III default reading: {doc['model3_reading']}")
    return "\n".join(lines)


def _draw(folder: str, out: Path, min_strain: float) -> dict:
    if Path(folder).name == runs.SNAPSHOTS and not (Path(folder) / runs.HISTORY).exists():
        folder = str(Path(folder).parent)
    return run(Config(run=folder, min_strain=min_strain, out=str(out.parent)))


def main(argv=None) -> dict:
    return figure_main(
        "table2", __doc__, _draw, summary=_summary, analyse=None,
        arguments=[("--min-strain", {"type": float, "default": Config.min_strain})],
        run_help=f"granjax shear folder ({runs.HISTORY}, {runs.SNAPSHOTS}/) or its "
                 f"{runs.SNAPSHOTS}/", argv=argv)


if __name__ == "__main__":
    main()
