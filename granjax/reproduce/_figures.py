"""The figure layer of ``granjax reproduce``: PNG, CSV and JSON per figure from the typed
results of :mod:`granjax.reproduce._results` alone (their figure-only fields; a result read
back from JSON has none and cannot be drawn).

``draw_*`` writes one figure's files into a folder; :func:`draw_all` every figure of a
:class:`~granjax.reproduce._records.Reproduction`. The ``figure*`` functions (``experiments/
fig*.py`` call them) compute and draw one figure of an analysed run and return its JSON.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from granjax import io, paper, plotting
from granjax.reproduce import _records as rec
from granjax.reproduce import _results as res
from granjax.runs import WINDOW


def _write_csv(path: Path, header, rows) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([f"{x:.10g}" if isinstance(x, float) else x for x in row])
    os.replace(tmp, path)


def _json(path: Path, doc) -> None:
    io.atomic_write_json(path, rec.json_ready(doc))


def draw_particle_graphs(g: rec.ParticleGraphs, out: Path) -> None:
    """Paper Fig. 1 (``fig1[abc]_*.png``, ``fig1.json``): rattlers red, small voids (l = 3,
    4) orange, large (l >= 6) green."""
    for name, s, zoom, top in g.panels:
        graph = top.graph
        fig = plotting.plot_particle_graph(
            top.snapshot, graph, zoom=zoom, size=5.0 if zoom == 1 else 4.0,
            title=f"({name[4]}) strain {100 * s:.1f} %: n̄ = {graph.mean_coordination:.3f}, "
                  f"rattlers {100 * graph.rattler_fraction:.1f} %")
        plotting.save_png(fig, out / f"{name}.png", dpi=110 if zoom > 1 else 80)
    _json(out / "fig1.json", g)


def draw_stress_porosity(f: rec.StressPorosity, out: Path) -> None:
    """Paper Fig. 3 (``fig3_stress_porosity.png`` and ``.csv``, ``fig3.json``): q/p and
    porosity against strain, the assembly mean ± s.e. per strain in the CSV."""
    cur = f.curves
    fig = plotting.plot_stress_porosity(
        cur.strain, cur.q_over_p, cur.porosity, peak_strain=f.peak_strain,
        critical_strain=f.critical_strain, window=WINDOW, snapshots=f.snapshot_strains,
        label=f.label)
    plotting.save_png(fig, out / "fig3_stress_porosity.png", dpi=110)
    b = cur.q_over_p.shape[0]
    sem = (lambda y: y.std(0, ddof=1) / np.sqrt(b)) if b > 1 else (lambda y: y * np.nan)
    rows = zip(cur.strain.tolist(), cur.q_over_p.mean(0).tolist(), sem(cur.q_over_p).tolist(),
               cur.porosity.mean(0).tolist(), sem(cur.porosity).tolist(), strict=True)
    _write_csv(out / "fig3_stress_porosity.csv",
               ["strain", "q_over_p_mean", "q_over_p_sem", "porosity_mean", "porosity_sem"],
               rows)
    _json(out / "fig3.json", f)


def draw_journal_stats(j: rec.JournalStats, out: Path) -> None:
    """Paper Fig. 4 (``fig4_journal.png`` and ``.csv``, ``fig4.json``): P_{l,ΔM} of the
    pooled journals against Model I, with box plots of the seeds of one graph."""
    measured, model, ok = j.measured, j.model, j.seed_probabilities
    fig = plotting.plot_journal_probabilities(
        j.valences, measured, model, ok, measured_entropy=j.journal_entropy,
        model_entropy=j.model1_entropy, label=j.label)
    plotting.save_png(fig, out / "fig4_journal.png", dpi=110)
    rows = []
    for l in j.valences:
        for dm in range(1, l):
            meas = measured[l, dm] if l < measured.shape[0] else 0.0
            sp = ok[:, l, dm] if l < ok.shape[1] else np.zeros(len(ok))
            rows.append([l, dm, float(meas), float(model[l, dm]), float(sp.mean()),
                         float(sp.std(ddof=1)) if sp.size > 1 else float("nan")])
    _write_csv(out / "fig4_journal.csv", ["l", "delta_m", "dem_pooled", "model1", "seed_mean",
                                          "seed_std"], rows)
    _json(out / "fig4.json", j)


def draw_model_one(m: rec.ModelOne, out: Path) -> None:
    """Paper Fig. 5 (``fig5_model1.png`` and ``.csv``, ``fig5.json``): Model I against the
    DEM, (a) P_l and (b) P_n."""
    pl, pn = m.P_l, m.P_n
    fig = plotting.plot_distribution_panels([
        {"xlabel": "void valence l", "title": "(a) P_l",
         "measured": ("DEM", pl["values"], pl["dem"]),
         "curves": [("Model I", pl["values"], pl["model1"])]},
        {"xlabel": "coordination n", "title": "(b) P_n",
         "measured": ("DEM", pn["values"], pn["dem"]),
         "curves": [("Model I", pn["values"], pn["model1"])]},
    ], title=f"Model I against the DEM (paper Fig. 5) — {m.label}, "
             f"n̄ = {m.mean_coordination_pooled:.3f}")
    plotting.save_png(fig, out / "fig5_model1.png", dpi=110)
    rows = [[var, int(v), float(a), float(b)] for var, d in (("l", pl), ("n", pn))
            for v, a, b in zip(d["values"], d["dem"], d["model1"], strict=True)]
    _write_csv(out / "fig5_model1.csv", ["variable", "value", "dem", "model1"], rows)
    _json(out / "fig5.json", m)


def draw_model_two(m: rec.ModelTwo, out: Path) -> None:
    """Paper Fig. 8 (``fig8_model2.png``, ``fig8.json``): Model II (μ = 0.5) against the
    DEM's P_n."""
    fig = plotting.plot_distribution_panels(
        [m.panel], title=f"Model II against the DEM (paper Fig. 8) — {m.label}")
    plotting.save_png(fig, out / "fig8_model2.png", dpi=110)
    _json(out / "fig8.json", m)


def draw_model_three(m: rec.ModelThree, out: Path) -> None:
    """Paper Fig. 10 (``fig10_model3.png``, ``fig10.json``): Model III, both readings of Eq.
    (HIII), against the DEM's P_n."""
    fig = plotting.plot_distribution_panels(
        [m.panel], title=f"Model III against the DEM (paper Fig. 10) — {m.label}")
    plotting.save_png(fig, out / "fig10_model3.png", dpi=110)
    _json(out / "fig10.json", m)


def draw_friction_sweep(f: rec.FrictionSweep, out: Path) -> None:
    """Paper Fig. 9 (``fig9_friction.png``, ``friction_sweep.csv``, ``fig9.json``): n̄
    against μ, the DEM beside Model II."""
    fig = plotting.plot_friction_sweep(f.friction, f.dem, f.dem_sem, f.grid, f.curve,
                                       label=f.label)
    plotting.save_png(fig, out / "fig9_friction.png", dpi=110)
    _write_csv(out / "friction_sweep.csv", ["friction", "dem", "dem_sem", "model2"],
               zip(np.asarray(f.friction).tolist(), f.dem, f.dem_sem, f.model2, strict=True))
    _json(out / "fig9.json", f)


def draw_table2(t: rec.Table2, out: Path) -> None:
    """Table 2 (``table2.csv``, ``table2.json``)."""
    _write_csv(out / "table2.csv", ["estimate", "distance", "sem", "excluded_mass", "paper"],
               [[k, t.all[k], t.all_sem[k], t.all_excluded_mass[k],
                 paper.DISTANCES.get(k.split("_")[0], "")] for k in t.all])
    _json(out / "table2.json", t)


def draw_deficit_angles(d: rec.DeficitAngles, out: Path) -> None:
    """The deficit angles (``deficit_angles.png`` and ``.csv``, ``deficit_angles.json``):
    histograms by particle size against the paper's means."""
    fig = plotting.plot_deficits([("small", d.small), ("large", d.large)],
                                 paper=(paper.DEFICIT_SMALL_DEG, paper.DEFICIT_LARGE_DEG))
    plotting.save_png(fig, out / "deficit_angles.png", dpi=110)
    small, large = d.per_assembly
    _write_csv(out / "deficit_angles.csv", ["assembly", "small_deg", "large_deg"],
               [[k, float(a), float(b)] for k, (a, b) in enumerate(zip(small, large,
                                                                         strict=True))])
    _json(out / "deficit_angles.json", d)


def draw_fabric(f: rec.Fabric, out: Path) -> None:
    """The fabric and force network (``fabric.png``, ``fabric.json``)."""
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    plt.close(plotting.plot_fabric(f.pooled, path=out / "fabric.png"))
    _json(out / "fabric.json", f)


def draw_quasistatic_limit(q: rec.QuasistaticLimit, out: Path) -> None:
    """The quasi-static limit (``quasistatic_limit.png`` and ``.csv``,
    ``quasistatic_limit.json``): each statistic against I with the reports' limit
    (:func:`granjax.analysis.limit_estimate` of the runs' values and s.e.; its total error)."""
    from granjax import analysis

    refs = (paper.MEAN_COORDINATION, paper.RATTLER_FRACTION, paper.JOURNAL_ENTROPY)
    panels, rows = [], []
    for name in rec.LIMIT_ESTIMATORS:
        st = q.statistic(name)
        est = (analysis.limit_estimate(q.inertial_number, st.mean, st.sem)
               if len(st.mean or []) >= 4 else None)
        sem = [np.nan if s is None else s for s in st.sem]
        panels.append((name.replace("_", " "), est, np.asarray(q.inertial_number),
                       st.mean, sem))
        rows += [[name, i, b, m, s] for i, b, m, s in zip(
            q.inertial_number, q.assemblies, st.mean, sem, strict=True)]
    if q.runs:
        plotting.save_png(plotting.plot_limit_fits(panels, paper=refs),
                          out / "quasistatic_limit.png", dpi=110)
    _write_csv(out / "quasistatic_limit.csv", ["statistic", "inertial_number", "assemblies",
                                               "mean", "sem"], rows)
    _json(out / "quasistatic_limit.json", q)


def draw_all(r, out: str | os.PathLike) -> None:
    """Every figure of the :class:`~granjax.reproduce._records.Reproduction` ``r`` (as
    computed, with its figure-only fields) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    draw_particle_graphs(r.graphs, out)
    draw_stress_porosity(r.stress, out)
    draw_journal_stats(r.journals, out)
    draw_model_one(r.model1, out)
    draw_model_two(r.model2, out)
    draw_model_three(r.model3, out)
    draw_table2(r.table2, out)
    draw_deficit_angles(r.deficits, out)
    if r.fabric is not None:
        draw_fabric(r.fabric, out)
    if r.sweep is not None:
        draw_friction_sweep(r.sweep, out)
    if r.limit is not None:
        draw_quasistatic_limit(r.limit, out)


# --- one figure of one run: compute, draw, return its JSON (experiments/fig*.py) ---------------

def _one_figure(compute, draw, what: str):
    def figure(run, out: str | os.PathLike, **options) -> dict | None:
        result = compute(run, **options)
        if result is None:
            return None
        draw(result, Path(out))
        return result.to_json()

    figure.__doc__ = (f"{what}: ``{compute.__name__}(run, **options)`` of "
                      ":mod:`granjax.reproduce._results` drawn into ``out``; returns its JSON "
                      "(None where nothing was computed).")
    return figure


figure1 = _one_figure(res.particle_graphs, draw_particle_graphs,
                      "Paper Fig. 1 of a shear folder (``assembly=``)")
figure3 = _one_figure(res.stress_porosity, draw_stress_porosity, "Paper Fig. 3")
figure4 = _one_figure(res.journal_stats, draw_journal_stats,
                      "Paper Fig. 4 (``seeds=``, ``valences=``)")
figure5 = _one_figure(res.model_one, draw_model_one, "Paper Fig. 5")
figure8 = _one_figure(res.model_two, draw_model_two, "Paper Fig. 8")
figure9 = _one_figure(res.friction_sweep, draw_friction_sweep, "Paper Fig. 9 of a sweep run")
figure10 = _one_figure(res.model_three, draw_model_three, "Paper Fig. 10")
table2 = _one_figure(res.table2_numbers, draw_table2, "Table 2")
deficit_figure = _one_figure(res.deficit_angles, draw_deficit_angles, "The deficit angles")
fabric_figure = _one_figure(res.fabric, draw_fabric, "The fabric and force network")
limit_figure = _one_figure(res.quasistatic_limit, draw_quasistatic_limit,
                           "The quasi-static limit of a list of analysed runs")
