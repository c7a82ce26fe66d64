"""The analysis side of ``granjax reproduce``: every figure and table of the paper from run
folders, as library functions (``experiments/fig*.py`` are thin CLIs over them).

Each ``figure*`` function takes an analysed run (:func:`analyse_run`), writes its PNG, CSV and
JSON into ``out`` and returns a dict of the numbers it drew (plain floats, JSON-ready).
Models are solved in float64 (the caller enables ``jax_enable_x64``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from granjax import analysis, io, paper, plotting, runs, topology
from granjax.analysis import jackknife_sem
from granjax.dem.scene import Scene
from granjax.runs import WINDOW

_PAPER_SCENE = Scene()
#: The paper's mixture (the :class:`~granjax.dem.Scene` defaults): diameters and number
#: fractions.
DIAMETERS = (_PAPER_SCENE.d_small, _PAPER_SCENE.d_large)
FRACTIONS = (_PAPER_SCENE.n_small / _PAPER_SCENE.n_disks,
             _PAPER_SCENE.n_large / _PAPER_SCENE.n_disks)
L_MAX, N_MAX = paper.L_MAX, 7


# --- one run, analysed once --------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class AnalysedRun:
    """A shear folder with its critical-state topology.

    Attributes:
      path: the folder.
      stats: :class:`granjax.analysis.RunStatistics`.
      journals: per assembly, the journals (default seed) of its window snapshots.
      deficits: per assembly, the :class:`~granjax.topology.Deficits` of its window snapshots.
      friction: (B,) μ per assembly (from the checkpoint/merge record; NaN if unknown).
      inertial_number: mean I of the run.
      journal_failures: journals that raised :class:`~granjax.topology.JournalError`.
      fabric: per assembly, the :class:`~granjax.topology.FabricStatistics` of its window
        snapshots (empty tuples when not computed).
    """

    path: Path
    stats: analysis.RunStatistics
    journals: tuple[tuple, ...]
    deficits: tuple[tuple, ...]
    friction: np.ndarray
    inertial_number: float
    journal_failures: int
    fabric: tuple[tuple, ...] = ()

    @property
    def assemblies(self) -> int:
        return int(self.stats.assemblies.size)


def _friction_of(run: Path, b: int) -> np.ndarray:
    """(B,) μ per assembly (:func:`granjax.runs.read_run_info`); NaN for a folder without a
    scene record."""
    try:
        return np.asarray(runs.read_run_info(run)["friction"], dtype=float)
    except ValueError:
        return np.full(b, np.nan)


def analyse_run(run: str | os.PathLike, *, journals: bool = True,
                window: tuple[float, float] = WINDOW, reading: str = "torus") -> AnalysedRun:
    """Statistics, journals (``reading``: :func:`granjax.topology.journal`) and deficit angles
    of the window snapshots of one shear folder.

    Raises:
      ValueError: not a shear folder, or a defective snapshot.
    """
    run = Path(run)
    stats = analysis.run_statistics(run, window=window)
    row = {int(a): k for k, a in enumerate(stats.assemblies)}
    js: list[list] = [[] for _ in row]
    ds: list[list] = [[] for _ in row]
    fs: list[list] = [[] for _ in row]
    failures = 0
    for a, _s, path in analysis.snapshot_files(run, window):
        if a not in row:
            continue
        snap = topology.read_snapshot(path)
        graph = topology.load_bearing_graph(snap)
        ds[row[a]].append(topology.deficit_angles(snap, graph))
        fs[row[a]].append(topology.fabric_statistics(snap, graph))
        if journals:
            try:
                js[row[a]].append(topology.journal(topology.faces(graph), reading=reading))
            except topology.JournalError:
                failures += 1
    b = stats.assemblies.size
    return AnalysedRun(run, stats, tuple(tuple(j) for j in js), tuple(tuple(d) for d in ds),
                       _friction_of(run, b), float(np.mean(stats.inertial_number)), failures,
                       tuple(tuple(f) for f in fs))


def journal_counts(r: AnalysedRun) -> np.ndarray:
    """(B, L, L) int: each assembly's (l, ΔM) counts, its journals pooled over its snapshots
    (:class:`~granjax.topology.JournalStatistics`), on one common size."""
    per = [topology.journal_statistics(list(j)).counts if j else np.zeros((1, 1), np.int64)
           for j in r.journals]
    size = max([c.shape[0] for c in per] + [L_MAX + 1])
    out = np.zeros((len(per), size, size), dtype=np.int64)
    for k, c in enumerate(per):
        out[k, : c.shape[0], : c.shape[1]] = c
    return out


def pooled_journal_entropy(counts) -> float:
    """H_l (paper Eq. Hl) of (l, ΔM) counts summed over their leading axes (the journals of
    the kept assemblies pooled); NaN if empty."""
    c = np.asarray(counts)
    c = c.reshape((-1,) + c.shape[-2:]).sum(0)
    return topology.JournalStatistics(counts=c, min_valence=3).entropy


def journal_entropy(r: AnalysedRun, keep=None) -> float:
    """H_l of the journals pooled over the kept assemblies (paper Eq. Hl)."""
    c = journal_counts(r)
    return pooled_journal_entropy(c if keep is None else c[keep])


def pooled_coordination(r: AnalysedRun, keep=None) -> tuple[np.ndarray, float]:
    """(P_n for n = 0 … n_max, n̄) pooled over the kept assemblies' window snapshots (n̄ the
    ratio of sums, :func:`granjax.analysis.pooled_mean`)."""
    keep = np.ones(r.assemblies, bool) if keep is None else keep
    c = r.stats.coordination_counts[keep]
    tot = c.sum(0).astype(float)
    return tot / tot.sum(), analysis.pooled_mean(c)


def pooled_valence(r: AnalysedRun) -> np.ndarray:
    """P_l for l = 0 … l_max pooled over the window snapshots."""
    c = r.stats.valence_counts.sum(0).astype(float)
    return c / c.sum()


def pooled_means(r: AnalysedRun) -> dict:
    """The pooled n̄ and l̄ (ratios of the sums over every window snapshot, so that
    l̄ = 2 n̄ / (n̄ − 2) holds as on each graph) with their jackknife s.e. over assemblies,
    and the rattler fraction (mean over assemblies, all of one size) with its s.e."""
    coord, val = r.stats.coordination_counts, r.stats.valence_counts
    b = r.assemblies
    rf, rf_sem = analysis.mean_sem(r.stats.rattler_fraction)
    return {
        "mean_coordination": analysis.pooled_mean(coord),
        "mean_coordination_sem": jackknife_sem(lambda k: analysis.pooled_mean(coord[k]), b),
        "mean_valence": analysis.pooled_mean(val),
        "mean_valence_sem": jackknife_sem(lambda k: analysis.pooled_mean(val[k]), b),
        "rattler_fraction": rf, "rattler_fraction_sem": rf_sem,
        "inertial_number": r.inertial_number, "assemblies": b,
    }


def deficits_per_assembly(r: AnalysedRun) -> tuple[np.ndarray, np.ndarray]:
    """((B,), (B,)) mean deficit (degrees) of the small and of the large particles."""
    small, large = [], []
    for ds in r.deficits:
        if not ds:
            small.append(np.nan)
            large.append(np.nan)
            continue
        rad = np.concatenate([d.radius for d in ds])
        dfc = np.degrees(np.concatenate([d.deficit for d in ds]))
        cut = 0.5 * (rad.min() + rad.max())
        small.append(np.nanmean(dfc[rad <= cut]) if np.any(rad <= cut) else np.nan)
        large.append(np.nanmean(dfc[rad > cut]) if np.any(rad > cut) else np.nan)
    return np.array(small), np.array(large)


def _label(r: AnalysedRun) -> str:
    return f"{r.assemblies} assemblies, I = {r.inertial_number:.2g}"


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
    io.atomic_write_json(path, json_ready(doc))


def json_ready(x):
    """NaN/inf -> None, numpy and jax arrays -> Python lists and floats (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if hasattr(x, "__array__") and not isinstance(x, (str, bytes)):
        return json_ready(np.asarray(x))  # jax arrays
    return x


# --- figures -----------------------------------------------------------------------------------

def figure1(run: str | os.PathLike, out: str | os.PathLike, *, assembly: int = 0) -> dict:
    """Paper Fig. 1: particle graphs, (a) the strain-0 snapshot, (b) the last window snapshot,
    (c) a detail of (b); rattlers red, small voids (l = 3, 4) orange, large (l >= 6) green."""
    run, out = Path(run), Path(out)
    files = {}
    for a, s, path in analysis.snapshot_files(run, (0.0, 1.0)):
        if a == assembly:
            files[s] = path
    if not files:
        raise ValueError(f"figure1: no snapshot of assembly {assembly} in {run}/snapshots")
    first, last = min(files), max(files)
    doc = {"assembly": assembly, "initial_strain": first, "steady_strain": last}
    for name, s, zoom in (("fig1a_initial", first, 1.0), ("fig1b_steady", last, 1.0),
                          ("fig1c_detail", last, 3.0)):
        snap = topology.read_snapshot(files[s])
        graph = topology.load_bearing_graph(snap)
        fig = plotting.plot_particle_graph(
            snap, graph, zoom=zoom, size=5.0 if zoom == 1 else 4.0,
            title=f"({name[4]}) strain {100 * s:.1f} %: n̄ = {graph.mean_coordination:.3f}, "
                  f"rattlers {100 * graph.rattler_fraction:.1f} %")
        plotting.save_png(fig, out / f"{name}.png", dpi=110 if zoom > 1 else 80)
        doc[name] = {"mean_coordination": graph.mean_coordination,
                     "rattler_fraction": graph.rattler_fraction}
    _json(out / "fig1.json", doc)
    return doc


def figure3(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """Paper Fig. 3: q/p and porosity against strain; the per-assembly peak and critical
    strains (mean ± s.e.), the plateau of the mean curve and its band-rule critical strain."""
    out = Path(out)
    st = r.stats
    cur = st.curves
    peak, peak_sem = analysis.mean_sem(st.peak_strain)
    crit, crit_sem = analysis.mean_sem(st.critical_strain)
    fig = plotting.plot_stress_porosity(
        cur.strain, cur.q_over_p, cur.porosity, peak_strain=peak, critical_strain=crit,
        window=WINDOW, snapshots=st.snapshot_strains, label=_label(r))
    plotting.save_png(fig, out / "fig3_stress_porosity.png", dpi=110)
    b = cur.q_over_p.shape[0]
    sem = (lambda y: y.std(0, ddof=1) / np.sqrt(b)) if b > 1 else (lambda y: y * np.nan)
    rows = zip(cur.strain.tolist(), cur.q_over_p.mean(0).tolist(), sem(cur.q_over_p).tolist(),
               cur.porosity.mean(0).tolist(), sem(cur.porosity).tolist(), strict=True)
    _write_csv(out / "fig3_stress_porosity.csv",
               ["strain", "q_over_p_mean", "q_over_p_sem", "porosity_mean", "porosity_sem"],
               rows)
    q, qs = analysis.mean_sem(st.q_over_p)
    p, ps = analysis.mean_sem(st.porosity)
    doc = {"peak_strain": peak, "peak_strain_sem": peak_sem, "peak_plateau": st.peak_plateau,
           "critical_strain": crit, "critical_strain_sem": crit_sem,
           "critical_strain_settled": int(np.isfinite(st.critical_strain).sum()),
           "critical_strain_mean_curve": st.critical_strain_mean_curve,
           "q_over_p_critical": q, "q_over_p_critical_sem": qs, "porosity_critical": p,
           "porosity_critical_sem": ps, "inertial_number": r.inertial_number,
           "assemblies": r.assemblies}
    _json(out / "fig3.json", doc)
    return doc


def figure4(r: AnalysedRun, out: str | os.PathLike, *, seeds: int = 50,
            valences=(5, 7)) -> dict:
    """Paper Fig. 4: P_{l,ΔM} for l = 5, 7 of the pooled journals against Model I at the run's
    n̄, with box plots of ``seeds`` journals of one graph; H_l measured and predicted."""
    from granjax import entropy

    out = Path(out)
    js = [j for jj in r.journals for j in jj]
    if not js:
        raise ValueError(f"figure4: no journal in the window of {r.path}")
    pooled = topology.journal_statistics(js)
    _, nbar = pooled_coordination(r)
    m1 = entropy.maxent_voids(nbar, l_max=L_MAX)
    model = np.zeros((L_MAX + 1, L_MAX + 1))
    joint = np.asarray(m1.joint)
    model[3:, 1:1 + joint.shape[1]] = joint
    # the seed study on one graph: the middle window snapshot of the first assembly
    files = [f for f in analysis.snapshot_files(r.path) if f[0] == int(r.stats.assemblies[0])]
    a, s, path = files[len(files) // 2]
    graph = topology.load_bearing_graph(topology.read_snapshot(path))
    reading = js[0].reading
    study = topology.seed_study(topology.faces(graph), max(seeds - 1, 1), reading=reading)
    ok = study.probabilities[~study.failed]
    fig = plotting.plot_journal_probabilities(
        valences, pooled.probabilities, model, ok, measured_entropy=pooled.entropy,
        model_entropy=float(m1.entropy), label=_label(r))
    plotting.save_png(fig, out / "fig4_journal.png", dpi=110)
    b = r.assemblies
    counts = journal_counts(r)
    per_l = {}
    for l in valences:
        rows = []
        for dm in range(1, l):
            meas = pooled.probabilities[l, dm] if l < pooled.counts.shape[0] else 0.0
            sp = ok[:, l, dm] if l < ok.shape[1] else np.zeros(len(ok))
            rows.append([l, dm, float(meas), float(model[l, dm]), float(sp.mean()),
                         float(sp.std(ddof=1)) if sp.size > 1 else float("nan")])
        per_l[str(l)] = rows
    _write_csv(out / "fig4_journal.csv", ["l", "delta_m", "dem_pooled", "model1", "seed_mean",
                                          "seed_std"], [x for v in per_l.values() for x in v])
    p5 = ok[:, 5, 1:5] if ok.shape[1] > 5 else np.zeros((len(ok), 4))
    rel = p5.std(0, ddof=1) / np.where(p5.mean(0) > 0, p5.mean(0), np.nan)
    doc = {
        "journal_entropy": pooled.entropy,
        "journal_entropy_sem": jackknife_sem(lambda k: pooled_journal_entropy(counts[k]), b),
        "journal_entropy_estimator": "pooled",
        "journal_mean_l": pooled.mean_valence,
        "journal_mean_l_sem": jackknife_sem(lambda k: topology.JournalStatistics(
            counts[k].sum(0), 3).mean_valence, b),
        "journal_mean_dm": pooled.mean_delta_m,
        "journal_mean_dm_sem": jackknife_sem(lambda k: topology.JournalStatistics(
            counts[k].sum(0), 3).mean_delta_m, b),
        "model1_entropy": float(m1.entropy), "mean_coordination_pooled": nbar,
        "journals": len(js), "journal_failures": r.journal_failures, "journal_reading": reading,
        "forced_per_journal": float(np.mean([j.forced.sum() for j in js])),
        "pseudo_per_face": float(sum(j.pseudo.sum() for j in js) / sum(j.num_real for j in js)),
        "seed_study": {"snapshot": str(path.name), "seeds": int(study.entropy.size),
                       "failed": int(study.failed.sum()), "entropy_mean": study.entropy_mean,
                       "entropy_std": study.entropy_std,
                       "relative_spread": study.entropy_std / study.entropy_mean,
                       "l5_relative_std_of_probabilities": rel},
        "inertial_number": r.inertial_number,
    }
    _json(out / "fig4.json", doc)
    return doc


def figure5(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """Paper Fig. 5: Model I against the DEM, (a) P_l and (b) P_n."""
    from granjax import entropy

    out = Path(out)
    pn, nbar = pooled_coordination(r)
    pl = pooled_valence(r)
    voids = entropy.maxent_voids(nbar, l_max=L_MAX)
    parts = entropy.maxent_particles(nbar, n_max=N_MAX)
    lv, nv = np.arange(3, L_MAX + 1), np.arange(2, N_MAX + 1)
    pl_dem = np.array([pl[v] if v < pl.size else 0.0 for v in lv])
    pn_dem = np.array([pn[v] if v < pn.size else 0.0 for v in nv])
    fig = plotting.plot_distribution_panels([
        {"xlabel": "void valence l", "title": "(a) P_l", "measured": ("DEM", lv, pl_dem),
         "curves": [("Model I", lv, np.asarray(voids.marginal))]},
        {"xlabel": "coordination n", "title": "(b) P_n", "measured": ("DEM", nv, pn_dem),
         "curves": [("Model I", nv, np.asarray(parts.marginal))]},
    ], title=f"Model I against the DEM (paper Fig. 5) — {_label(r)}, n̄ = {nbar:.3f}")
    plotting.save_png(fig, out / "fig5_model1.png", dpi=110)
    rows = [["l", int(v), float(a), float(b)] for v, a, b in zip(lv, pl_dem, voids.marginal,
                                                                  strict=True)]
    rows += [["n", int(v), float(a), float(b)] for v, a, b in zip(nv, pn_dem, parts.marginal,
                                                                   strict=True)]
    _write_csv(out / "fig5_model1.csv", ["variable", "value", "dem", "model1"], rows)
    doc = {"mean_coordination_pooled": nbar, "mean_valence_pooled": float(
        np.sum(np.arange(pl.size) * pl)), "P_l": {"values": lv, "dem": pl_dem,
                                                  "model1": voids.marginal},
           "P_n": {"values": nv, "dem": pn_dem, "model1": parts.marginal}}
    _json(out / "fig5.json", doc)
    return doc


def models_at(nbar: float, friction: float = 0.5) -> dict:
    """Models I, II, III (both readings) for the paper's mixture at n̄ and μ."""
    from granjax import entropy

    prior = entropy.packing_prior(DIAMETERS, FRACTIONS, friction)
    return {"model1": entropy.maxent_particles(nbar, n_max=N_MAX), "model2": prior,
            "model3_cell": entropy.minxent_particles(nbar, prior, reading="cell"),
            "model3_spread": entropy.minxent_particles(nbar, prior, reading="spread")}


def _distance(model, pn: np.ndarray) -> tuple[float, float]:
    """(Σ P ln(P / P_DEM), model mass where P_DEM = 0).

    Eq. (distance2) is infinite when the model puts mass where the DEM has none (a small
    sample may have no n = 7 particle); the sum is then taken over the bins the DEM populates
    and the model mass left out is returned beside it (0 when nothing is left out)."""
    v = np.asarray(model.values).astype(int)
    p = np.asarray(model.marginal, dtype=float)
    q = np.array([pn[k] if 0 <= k < pn.size else 0.0 for k in v])
    on = q > 0
    out = float(p[~on].sum())
    m = on & (p > 0)
    return float(np.sum(p[m] * np.log(p[m] / q[m]))), out


def table2_numbers(r: AnalysedRun) -> dict:
    """Table 2's numbers: distances Σ P ln(P / P_DEM) of Models I, II, III (both readings)
    from the DEM's pooled P_n, Models I and III solved at the pooled n̄, with jackknife
    standard errors over assemblies. Model III is Eq. (PlDeltaMIII) as written (reading
    :data:`granjax.paper.MODEL3_READING`); the other reading is kept beside it. Where the DEM
    has no particle of some n that a model predicts, the sum runs over the populated bins and
    ``excluded_mass`` says how much model mass that leaves out (see :func:`_distance`)."""

    def distances(keep=None):
        pn, nbar = pooled_coordination(r, keep)
        return {k: _distance(m, pn) for k, m in models_at(nbar).items()}

    full = distances()
    d = {k: v[0] for k, v in full.items()}
    excluded = {k: v[1] for k, v in full.items()}
    sem = {k: jackknife_sem(lambda keep, k=k: distances(keep)[k][0], r.assemblies) for k in d}
    reading = paper.MODEL3_READING
    pick = {"model1": "model1", "model2": "model2", "model3": f"model3_{reading}"}
    return {"distances": {k: d[v] for k, v in pick.items()},
            "distances_sem": {k: sem[v] for k, v in pick.items()},
            "excluded_mass": {k: excluded[v] for k, v in pick.items()},
            "all": d, "all_sem": sem, "all_excluded_mass": excluded, "model3_reading": reading,
            "paper": dict(paper.DISTANCES), "inertial_number": r.inertial_number}


def table2(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """Table 2 (:func:`table2_numbers`) into ``out/table2.csv`` and ``out/table2.json``."""
    out = Path(out)
    doc = table2_numbers(r)
    d, sem, excluded = doc["all"], doc["all_sem"], doc["all_excluded_mass"]
    _write_csv(out / "table2.csv", ["estimate", "distance", "sem", "excluded_mass", "paper"],
               [[k, d[k], sem[k], excluded[k], paper.DISTANCES.get(k.split("_")[0], "")]
                for k in d])
    _json(out / "table2.json", doc)
    return doc


def _model_panel(r: AnalysedRun, names, title):
    pn, nbar = pooled_coordination(r)
    models = models_at(nbar)
    nv = np.arange(2, N_MAX + 1)
    pn_dem = np.array([pn[v] if v < pn.size else 0.0 for v in nv])
    curves = []
    for n in names:
        m = models[n]
        v = np.asarray(m.values)
        p = np.asarray(m.marginal)
        sel = v <= N_MAX
        curves.append((n.replace("model", "Model ").replace("_", ", "), v[sel], p[sel]))
    panel = {"xlabel": "coordination n", "title": title, "measured": ("DEM", nv, pn_dem),
             "curves": curves}
    return panel, models, nbar, nv, pn_dem


def figure8(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """Paper Fig. 8: Model II (μ = 0.5) against the DEM's P_n."""
    out = Path(out)
    panel, models, nbar, nv, pn_dem = _model_panel(r, ["model2"], "P_n, μ = 0.5")
    fig = plotting.plot_distribution_panels(
        [panel], title=f"Model II against the DEM (paper Fig. 8) — {_label(r)}")
    plotting.save_png(fig, out / "fig8_model2.png", dpi=110)
    m2 = models["model2"]
    doc = {"model2_mean_coordination": float(m2.mean), "dem_mean_coordination": nbar,
           "values": nv, "dem": pn_dem, "model2": np.asarray(m2.marginal)[: nv.size],
           "model2_mean_deficit_deg": np.degrees(np.asarray(m2.mean_deficit))}
    _json(out / "fig8.json", doc)
    return doc


def figure9(sweep: AnalysedRun, out: str | os.PathLike) -> dict:
    """Paper Fig. 9: n̄ against μ, DEM (one batch, one μ per assembly) beside Model II."""
    from granjax import entropy

    out = Path(out)
    mu = sweep.friction
    nb = sweep.stats.mean_coordination
    levels = np.unique(mu[np.isfinite(mu)])
    dem, dem_sem = [], []
    for m in levels:
        a, s = analysis.mean_sem(nb[mu == m])
        dem.append(a)
        dem_sem.append(s)
    model = [float(entropy.packing_prior(DIAMETERS, FRACTIONS, float(m)).mean) for m in levels]
    grid = np.linspace(0.05, 1.0, 20)
    curve = [float(entropy.packing_prior(DIAMETERS, FRACTIONS, float(m)).mean) for m in grid]
    fig = plotting.plot_friction_sweep(levels, dem, dem_sem, grid, curve, label=_label(sweep))
    plotting.save_png(fig, out / "fig9_friction.png", dpi=110)
    _write_csv(out / "friction_sweep.csv", ["friction", "dem", "dem_sem", "model2"],
               zip(levels.tolist(), dem, dem_sem, model, strict=True))
    slope = np.polyfit(levels, dem, 1)[0] if levels.size > 1 else float("nan")
    mslope = np.polyfit(levels, model, 1)[0] if levels.size > 1 else float("nan")
    doc = {"friction": levels, "dem": dem, "dem_sem": dem_sem, "model2": model,
           "dem_slope": slope, "model2_slope": mslope,
           "dem_falls": bool(np.all(np.diff(dem) < 0)) if levels.size > 1 else None,
           "inertial_number": sweep.inertial_number,
           "assemblies_per_friction": int(round(sweep.assemblies / max(levels.size, 1)))}
    _json(out / "fig9.json", doc)
    return doc


def figure10(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """Paper Fig. 10: Model III against the DEM's P_n, both readings of Eq. (HIII)."""
    out = Path(out)
    panel, models, nbar, nv, pn_dem = _model_panel(
        r, ["model3_cell", "model3_spread", "model2"], "P_n")
    fig = plotting.plot_distribution_panels(
        [panel], title=f"Model III against the DEM (paper Fig. 10) — {_label(r)}")
    plotting.save_png(fig, out / "fig10_model3.png", dpi=110)
    doc = {"dem_mean_coordination": nbar, "values": nv, "dem": pn_dem,
           "model3_cell": np.asarray(models["model3_cell"].marginal)[: nv.size],
           "model3_spread": np.asarray(models["model3_spread"].marginal)[: nv.size]}
    _json(out / "fig10.json", doc)
    return doc


#: The fabric and force-network statistics of the report, with a standard error each.
FABRIC_KEYS = ("fabric_anisotropy", "force_anisotropy_normal", "force_anisotropy_tangential",
               "branch_anisotropy", "stress_ratio", "stress_ratio_reconstructed",
               "strong_contact_fraction", "strong_stress_share", "strong_deviator_share",
               "sliding_fraction", "force_tail_exponent")


def fabric_figure(r: AnalysedRun, out: str | os.PathLike) -> dict | None:
    """The critical-state fabric and force network of a run (:mod:`granjax.topology`'s
    fabric statistics): every window graph pooled as ratios of sums, each statistic's
    standard error from the delete-a-group jackknife over assemblies, the reconstruction
    (a_c + a_n + a_t)/2 beside the contacts' own q/p and the run's q/p from its history.
    Writes ``out/fabric.png`` and ``out/fabric.json``; None when no fabric was computed."""
    from granjax.plotting import plot_fabric

    per = [list(f) for f in r.fabric]
    if not per or not any(per):
        return None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pooled = topology.pool_fabric([x for f in per for x in f])
    b = len(per)
    doc: dict = dict(pooled.as_dict())
    pooled_without: dict[bytes, topology.FabricStatistics] = {}  # one pooling per group

    def pooled_of(keep):
        key = np.asarray(keep).tobytes()
        if key not in pooled_without:
            pooled_without[key] = topology.pool_fabric(
                [x for k in np.flatnonzero(keep) for x in per[k]])
        return pooled_without[key]

    for key in FABRIC_KEYS:
        doc[key + "_sem"] = analysis.jackknife_sem(
            lambda keep, key=key: getattr(pooled_of(keep), key), b) if b > 1 else None
    q, qs = analysis.mean_sem(r.stats.q_over_p)
    doc.update({"q_over_p_history": q, "q_over_p_history_sem": qs, "assemblies": b,
                "graphs": sum(len(f) for f in per), "inertial_number": r.inertial_number})
    fig = plot_fabric(pooled, path=out / "fabric.png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    _json(out / "fabric.json", doc)
    return doc


def deficit_figure(r: AnalysedRun, out: str | os.PathLike) -> dict:
    """The deficit angles 2π − Σθ at the critical state by particle size (paper: 162°, 172°)."""
    out = Path(out)
    small, large = deficits_per_assembly(r)
    rad = np.concatenate([d.radius for ds in r.deficits for d in ds])
    dfc = np.degrees(np.concatenate([d.deficit for ds in r.deficits for d in ds]))
    cut = 0.5 * (rad.min() + rad.max())
    n_all = np.concatenate([d.coordination for ds in r.deficits for d in ds])
    fig = plotting.plot_deficits([("small", dfc[rad <= cut]), ("large", dfc[rad > cut])],
                                 paper=(paper.DEFICIT_SMALL_DEG, paper.DEFICIT_LARGE_DEG))
    plotting.save_png(fig, out / "deficit_angles.png", dpi=110)
    by_n = {}
    for n in np.unique(n_all):
        for name, sel in (("small", rad <= cut), ("large", rad > cut)):
            m = sel & (n_all == n)
            if m.any():
                by_n.setdefault(str(int(n)), {})[name] = float(np.nanmean(dfc[m]))
    ms, ss = analysis.mean_sem(small)
    ml, sl = analysis.mean_sem(large)
    three = n_all >= 3
    doc = {"deficit_small_deg": ms, "deficit_small_deg_sem": ss, "deficit_large_deg": ml,
           "deficit_large_deg_sem": sl, "by_coordination": by_n,
           "small_n_ge_3": float(np.nanmean(dfc[(rad <= cut) & three])),
           "large_n_ge_3": float(np.nanmean(dfc[(rad > cut) & three])),
           "particles": int(dfc.size), "inertial_number": r.inertial_number}
    _write_csv(out / "deficit_angles.csv", ["assembly", "small_deg", "large_deg"],
               [[k, float(a), float(b)] for k, (a, b) in enumerate(zip(small, large,
                                                                         strict=True))])
    _json(out / "deficit_angles.json", doc)
    return doc


def run_numbers(r: AnalysedRun) -> dict:
    """One run's headline numbers: the pooled n̄ and l̄, the rattler fraction, the pooled H_l,
    Table 2's distances and the mean deficits, each with its s.e. (the main run's estimators,
    so that runs at different I compare like with like)."""
    doc = pooled_means(r)
    counts = journal_counts(r)
    doc["journal_entropy"] = pooled_journal_entropy(counts)
    doc["journal_entropy_sem"] = jackknife_sem(
        lambda k: pooled_journal_entropy(counts[k]), r.assemblies)
    t2 = table2_numbers(r)
    doc["distances"], doc["distances_sem"] = t2["distances"], t2["distances_sem"]
    small, large = deficits_per_assembly(r)
    doc["deficit_small_deg"], doc["deficit_small_deg_sem"] = analysis.mean_sem(small)
    doc["deficit_large_deg"], doc["deficit_large_deg_sem"] = analysis.mean_sem(large)
    return json_ready(doc)


#: The statistics of the I -> 0 fits: (name, estimator, per-assembly rows of a run, statistic).
LIMIT_STATISTICS = (
    ("mean_coordination", "pooled", lambda r: r.stats.coordination_counts, analysis.pooled_mean),
    ("rattler_fraction", "mean over assemblies", lambda r: r.stats.rattler_fraction, None),
    ("journal_entropy", "pooled", journal_counts, pooled_journal_entropy),
)


def limit_figure(runs: list[AnalysedRun], out: str | os.PathLike) -> dict:
    """The quasi-static limit: n̄ (pooled), rattler fraction and H_l (pooled journals) per
    run against I, each fitted by x(I) = x0 + a I^b (:func:`granjax.analysis.quasistatic_limit`,
    >= 4 runs, jackknife s.e.) and refitted over every range of >= 3 contiguous runs
    (:func:`granjax.analysis.limit_spread`)."""
    out = Path(out)
    runs = sorted(runs, key=lambda r: r.inertial_number)
    inertial = np.array([r.inertial_number for r in runs])
    doc = {"inertial_number": inertial.tolist(), "assemblies": [r.assemblies for r in runs],
           "runs": [r.path.name for r in runs],
           "span_decades": float(np.log10(inertial.max() / inertial.min())) if runs else 0.0}
    panels = []
    rows = []
    refs = {"mean_coordination": paper.MEAN_COORDINATION,
            "rattler_fraction": paper.RATTLER_FRACTION,
            "journal_entropy": paper.JOURNAL_ENTROPY}
    for name, estimator, rows_of, statistic in LIMIT_STATISTICS:
        values = [np.asarray(rows_of(r)) for r in runs]
        stat = statistic or (lambda v: analysis.mean_sem(v)[0])
        means = [float(stat(v)) for v in values]
        sems = [jackknife_sem(lambda k, v=v, f=stat: f(v[k]), len(v)) for v in values]
        fit, err = None, None
        try:
            fit = analysis.quasistatic_limit(inertial, values, statistic=statistic)
        except ValueError as e:
            err = str(e)
        spread = analysis.limit_spread(inertial, means, sems) if len(runs) >= 3 else None
        doc[name] = {"estimator": estimator, "mean": means, "sem": sems,
                     "fit": fit.to_dict() if fit else None, "error": err, "spread": spread}
        panels.append((name.replace("_", " "), fit, inertial, means, sems))
        for k, r in enumerate(runs):
            rows.append([name, r.inertial_number, r.assemblies, means[k], sems[k]])
    if runs:
        fig = plotting.plot_limit_fits(panels, paper=tuple(refs.values()))
        plotting.save_png(fig, out / "quasistatic_limit.png", dpi=110)
    _write_csv(out / "quasistatic_limit.csv", ["statistic", "inertial_number", "assemblies",
                                               "mean", "sem"], rows)
    _json(out / "quasistatic_limit.json", doc)
    return doc
