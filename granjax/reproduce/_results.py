"""The compute layer of ``granjax reproduce``: run folders in, typed results out.

:func:`analyse_run` reads each window snapshot of a shear folder once and keeps what every
figure needs (:class:`AnalysedRun`); each figure or table of the paper is then one function
of analysed runs returning its :mod:`granjax.reproduce._records` dataclass
(:func:`stress_porosity` -> :class:`~granjax.reproduce._records.StressPorosity`, ...).
Nothing here draws or writes files. Models are solved in float64 (the caller enables
``jax_enable_x64``).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from granjax import analysis, paper, runs, topology
from granjax.analysis import jackknife_sem
from granjax.dem.scene import Scene
from granjax.reproduce._records import (
    FABRIC_KEYS,
    LIMIT_ESTIMATORS,
    DeficitAngles,
    Fabric,
    FrictionSweep,
    JournalStats,
    LimitStatistic,
    ModelOne,
    ModelThree,
    ModelTwo,
    ParticleGraphs,
    PooledMeans,
    QuasistaticLimit,
    RunNumbers,
    StressPorosity,
    Table2,
)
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
class SnapshotTopology:
    """One snapshot (strain: engineering strain) with its load-bearing graph and its faces
    (None where only the graph was built), kept for the figures that draw or re-journal one
    graph."""

    path: Path
    strain: float
    snapshot: topology.Snapshot
    graph: topology.ContactGraph
    faces: topology.Faces | None


@dataclasses.dataclass(frozen=True)
class AnalysedRun:
    """A shear folder with its critical-state topology, each window snapshot analysed once.

    Attributes:
      path: the folder.
      stats: :class:`granjax.analysis.RunStatistics`.
      journals: per assembly, the journals (default seed) of its window snapshots.
      deficits: per assembly, the :class:`~granjax.topology.Deficits` of its window snapshots.
      friction: (B,) μ per assembly (from the checkpoint/merge record; NaN if unknown).
      inertial_number: mean I of the run.
      journal_failures: journals that raised :class:`~granjax.topology.JournalError`.
      fabric: per assembly, the :class:`~granjax.topology.FabricStatistics` of its window
        snapshots.
      first_assembly: the first assembly's window snapshots with their graphs and faces
        (:class:`SnapshotTopology`, by strain).
    """

    path: Path
    stats: analysis.RunStatistics
    journals: tuple[tuple, ...]
    deficits: tuple[tuple, ...]
    friction: np.ndarray
    inertial_number: float
    journal_failures: int
    fabric: tuple[tuple, ...] = ()
    first_assembly: tuple[SnapshotTopology, ...] = ()

    @property
    def assemblies(self) -> int:
        return int(self.stats.assemblies.size)

    @property
    def label(self) -> str:
        """"B assemblies, I = …" for figure titles."""
        return f"{self.assemblies} assemblies, I = {self.inertial_number:.2g}"


def _friction_of(run: Path, b: int) -> np.ndarray:
    """(B,) μ per assembly (:func:`granjax.runs.read_run_info`); NaN for a folder without a
    scene record."""
    try:
        return np.asarray(runs.read_run_info(run)["friction"], dtype=float)
    except ValueError:
        return np.full(b, np.nan)


def analyse_run(run: str | os.PathLike, *, journals: bool = True,
                window: tuple[float, float] = WINDOW, reading: str = "torus") -> AnalysedRun:
    """Statistics, journals (``reading``: :func:`granjax.topology.journal`), deficit angles
    and fabric of the window snapshots of one shear folder, each snapshot read and its graph
    and faces built once.

    Raises:
      ValueError: not a shear folder, or a defective snapshot.
    """
    run = Path(run)
    files = analysis.snapshot_files(run, window)
    ids = sorted({a for a, _s, _p in files})
    first = ids[0] if ids else None
    graph_stats, js, ds, fs, kept, failed = {}, {}, {}, {}, [], {}
    for a, s, path in files:
        snap = topology.read_snapshot(path)
        graph = topology.load_bearing_graph(snap)
        fc = topology.faces(graph)
        graph_stats[(a, s)] = topology.graph_statistics(graph, fc)
        ds.setdefault(a, []).append(topology.deficit_angles(snap, graph))
        fs.setdefault(a, []).append(topology.fabric_statistics(snap, graph))
        if a == first:
            kept.append(SnapshotTopology(path, s, snap, graph, fc))
        if journals:
            try:
                js.setdefault(a, []).append(topology.journal(fc, reading=reading))
            except topology.JournalError:
                failed[a] = failed.get(a, 0) + 1
    stats = analysis.run_statistics(run, window=window, graph_statistics=graph_stats)
    order = [int(a) for a in stats.assemblies]
    b = stats.assemblies.size
    return AnalysedRun(run, stats, tuple(tuple(js.get(a, ())) for a in order),
                       tuple(tuple(ds.get(a, ())) for a in order), _friction_of(run, b),
                       float(np.mean(stats.inertial_number)),
                       sum(failed.get(a, 0) for a in order),
                       tuple(tuple(fs.get(a, ())) for a in order), tuple(kept))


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


# --- compute: one function per figure or table -------------------------------------------------

#: The statistics of the I -> 0 fits: (name, estimator, per-assembly rows of a run, statistic).
LIMIT_STATISTICS = (
    ("mean_coordination", LIMIT_ESTIMATORS["mean_coordination"],
     lambda r: r.stats.coordination_counts, analysis.pooled_mean),
    ("rattler_fraction", LIMIT_ESTIMATORS["rattler_fraction"],
     lambda r: r.stats.rattler_fraction, None),
    ("journal_entropy", LIMIT_ESTIMATORS["journal_entropy"], journal_counts,
     pooled_journal_entropy),
)


def pooled_means(r: AnalysedRun) -> PooledMeans:
    """:class:`PooledMeans` of a run."""
    coord, val = r.stats.coordination_counts, r.stats.valence_counts
    b = r.assemblies
    rf, rf_sem = analysis.mean_sem(r.stats.rattler_fraction)
    return PooledMeans(
        analysis.pooled_mean(coord), jackknife_sem(lambda k: analysis.pooled_mean(coord[k]), b),
        analysis.pooled_mean(val), jackknife_sem(lambda k: analysis.pooled_mean(val[k]), b),
        rf, rf_sem, r.inertial_number, b)


def particle_graphs(run: str | os.PathLike | AnalysedRun, *, assembly: int = 0
                    ) -> ParticleGraphs:
    """Paper Fig. 1's graphs: (a) the strain-0 snapshot of ``assembly``, (b) its last
    snapshot, (c) a detail of (b). An :class:`AnalysedRun` lends the graph it already built.

    Raises:
      ValueError: no snapshot of ``assembly``.
    """
    kept = {k.path: k for k in run.first_assembly} if isinstance(run, AnalysedRun) else {}
    folder = Path(run.path if isinstance(run, AnalysedRun) else run)
    files = {s: path for a, s, path in analysis.snapshot_files(folder, (0.0, 1.0))
             if a == assembly}
    if not files:
        raise ValueError(f"figure1: no snapshot of assembly {assembly} in {folder}/snapshots")
    first, last = min(files), max(files)
    tops = {}
    for s in (first, last):
        if files[s] in kept:
            tops[s] = kept[files[s]]
        else:
            snap = topology.read_snapshot(files[s])
            graph = topology.load_bearing_graph(snap)
            tops[s] = SnapshotTopology(files[s], s, snap, graph, None)
    panels = tuple((name, s, zoom, tops[s]) for name, s, zoom in (
        ("fig1a_initial", first, 1.0), ("fig1b_steady", last, 1.0),
        ("fig1c_detail", last, 3.0)))
    nums = {name: {"mean_coordination": t.graph.mean_coordination,
                   "rattler_fraction": t.graph.rattler_fraction} for name, _s, _z, t in panels}
    return ParticleGraphs(assembly, first, last, nums["fig1a_initial"], nums["fig1b_steady"],
                          nums["fig1c_detail"], panels=panels)


def stress_porosity(r: AnalysedRun) -> StressPorosity:
    """:class:`StressPorosity` of a run."""
    st = r.stats
    peak, peak_sem = analysis.mean_sem(st.peak_strain)
    crit, crit_sem = analysis.mean_sem(st.critical_strain)
    q, qs = analysis.mean_sem(st.q_over_p)
    p, ps = analysis.mean_sem(st.porosity)
    return StressPorosity(
        peak, peak_sem, st.peak_plateau, crit, crit_sem,
        int(np.isfinite(st.critical_strain).sum()), st.critical_strain_mean_curve, q, qs, p, ps,
        r.inertial_number, r.assemblies, curves=st.curves,
        snapshot_strains=st.snapshot_strains, label=r.label)


def _seed_snapshot(r: AnalysedRun) -> tuple[Path, topology.Faces]:
    """The seed study's graph: the middle critical-window snapshot of the first assembly."""
    files = [f for f in analysis.snapshot_files(r.path) if f[0] == int(r.stats.assemblies[0])]
    _a, _s, path = files[len(files) // 2]
    kept = {k.path: k for k in r.first_assembly}
    if path in kept and kept[path].faces is not None:
        return path, kept[path].faces
    return path, topology.faces(topology.load_bearing_graph(topology.read_snapshot(path)))


def journal_stats(r: AnalysedRun, *, seeds: int = 50, valences=(5, 7)) -> JournalStats:
    """:class:`JournalStats` of a run: its pooled journals against Model I at its n̄, and
    ``seeds`` journals of one graph.

    Raises:
      ValueError: no journal in the window.
    """
    from granjax import entropy

    js = [j for jj in r.journals for j in jj]
    if not js:
        raise ValueError(f"figure4: no journal in the window of {r.path}")
    pooled = topology.journal_statistics(js)
    _, nbar = pooled_coordination(r)
    m1 = entropy.maxent_voids(nbar, l_max=L_MAX)
    model = np.zeros((L_MAX + 1, L_MAX + 1))
    joint = np.asarray(m1.joint)
    model[3:, 1:1 + joint.shape[1]] = joint
    path, fc = _seed_snapshot(r)
    reading = js[0].reading
    study = topology.seed_study(fc, max(seeds - 1, 1), reading=reading)
    ok = study.probabilities[~study.failed]
    b = r.assemblies
    counts = journal_counts(r)
    p5 = ok[:, 5, 1:5] if ok.shape[1] > 5 else np.zeros((len(ok), 4))
    rel = p5.std(0, ddof=1) / np.where(p5.mean(0) > 0, p5.mean(0), np.nan)
    return JournalStats(
        pooled.entropy, jackknife_sem(lambda k: pooled_journal_entropy(counts[k]), b), "pooled",
        pooled.mean_valence, jackknife_sem(lambda k: topology.JournalStatistics(
            counts[k].sum(0), 3).mean_valence, b),
        pooled.mean_delta_m, jackknife_sem(lambda k: topology.JournalStatistics(
            counts[k].sum(0), 3).mean_delta_m, b),
        float(m1.entropy), nbar, len(js), r.journal_failures, reading,
        float(np.mean([j.forced.sum() for j in js])),
        float(sum(j.pseudo.sum() for j in js) / sum(j.num_real for j in js)),
        {"snapshot": str(path.name), "seeds": int(study.entropy.size),
         "failed": int(study.failed.sum()), "entropy_mean": study.entropy_mean,
         "entropy_std": study.entropy_std,
         "relative_spread": study.entropy_std / study.entropy_mean,
         "l5_relative_std_of_probabilities": rel},
        r.inertial_number, valences=tuple(valences), measured=pooled.probabilities,
        model=model, seed_probabilities=ok, label=r.label)


def model_one(r: AnalysedRun) -> ModelOne:
    """:class:`ModelOne` of a run."""
    from granjax import entropy

    pn, nbar = pooled_coordination(r)
    pl = pooled_valence(r)
    voids = entropy.maxent_voids(nbar, l_max=L_MAX)
    parts = entropy.maxent_particles(nbar, n_max=N_MAX)
    lv, nv = np.arange(3, L_MAX + 1), np.arange(2, N_MAX + 1)
    pl_dem = np.array([pl[v] if v < pl.size else 0.0 for v in lv])
    pn_dem = np.array([pn[v] if v < pn.size else 0.0 for v in nv])
    return ModelOne(nbar, float(np.sum(np.arange(pl.size) * pl)),
                    {"values": lv, "dem": pl_dem, "model1": np.asarray(voids.marginal)},
                    {"values": nv, "dem": pn_dem, "model1": np.asarray(parts.marginal)},
                    label=r.label)


def models_at(nbar: float, friction: float = 0.5) -> dict:
    """Models I, II, III (both readings) for the paper's mixture at n̄ and μ."""
    from granjax import entropy

    prior = entropy.packing_prior(DIAMETERS, FRACTIONS, friction)
    return {"model1": entropy.maxent_particles(nbar, n_max=N_MAX), "model2": prior,
            "model3_cell": entropy.minxent_particles(nbar, prior, reading="cell"),
            "model3_spread": entropy.minxent_particles(nbar, prior, reading="spread")}


def table2_numbers(r: AnalysedRun) -> Table2:
    """:class:`Table2` of a run: Models I and III solved at the pooled n̄, jackknife s.e.
    over assemblies. Model III is Eq. (PlDeltaMIII) as written (reading
    :data:`granjax.paper.MODEL3_READING`); the other reading is kept beside it. Where the DEM
    has no particle of some n that a model predicts, the sum runs over the populated bins and
    ``excluded_mass`` says how much model mass that leaves out
    (:func:`granjax.analysis.model_distance`)."""

    def distances(keep=None):
        pn, nbar = pooled_coordination(r, keep)
        return {k: analysis.model_distance(m.values, m.marginal, pn)
                for k, m in models_at(nbar).items()}

    full = distances()
    d = {k: v[0] for k, v in full.items()}
    excluded = {k: v[1] for k, v in full.items()}
    sem = {k: jackknife_sem(lambda keep, k=k: distances(keep)[k][0], r.assemblies) for k in d}
    reading = paper.MODEL3_READING
    pick = {"model1": "model1", "model2": "model2", "model3": f"model3_{reading}"}
    return Table2({k: d[v] for k, v in pick.items()}, {k: sem[v] for k, v in pick.items()},
                  {k: excluded[v] for k, v in pick.items()}, d, sem, excluded, reading,
                  dict(paper.DISTANCES), r.inertial_number)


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


def model_two(r: AnalysedRun) -> ModelTwo:
    """:class:`ModelTwo` of a run."""
    panel, models, nbar, nv, pn_dem = _model_panel(r, ["model2"], "P_n, μ = 0.5")
    m2 = models["model2"]
    return ModelTwo(float(m2.mean), nbar, nv, pn_dem, np.asarray(m2.marginal)[: nv.size],
                    np.degrees(np.asarray(m2.mean_deficit)), panel=panel, label=r.label)


def model_three(r: AnalysedRun) -> ModelThree:
    """:class:`ModelThree` of a run."""
    panel, models, nbar, nv, pn_dem = _model_panel(
        r, ["model3_cell", "model3_spread", "model2"], "P_n")
    return ModelThree(nbar, nv, pn_dem, np.asarray(models["model3_cell"].marginal)[: nv.size],
                      np.asarray(models["model3_spread"].marginal)[: nv.size], panel=panel,
                      label=r.label)


def friction_sweep(sweep: AnalysedRun) -> FrictionSweep:
    """:class:`FrictionSweep` of a sweep run (one batch, one μ per assembly)."""
    from granjax import entropy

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
    slope = np.polyfit(levels, dem, 1)[0] if levels.size > 1 else float("nan")
    mslope = np.polyfit(levels, model, 1)[0] if levels.size > 1 else float("nan")
    return FrictionSweep(
        levels, dem, dem_sem, model, slope, mslope,
        bool(np.all(np.diff(dem) < 0)) if levels.size > 1 else None, sweep.inertial_number,
        int(round(sweep.assemblies / max(levels.size, 1))), grid=grid, curve=curve,
        label=sweep.label)


def fabric(r: AnalysedRun) -> Fabric | None:
    """The critical-state fabric and force network of a run (:mod:`granjax.topology`'s
    fabric statistics): every window graph pooled as ratios of sums, each statistic's
    standard error from the delete-a-group jackknife over assemblies (one pooling per
    group), the history's q/p beside them. None when no fabric was computed."""
    per = [list(f) for f in r.fabric]
    if not per or not any(per):
        return None
    pooled = topology.pool_fabric([x for f in per for x in f])
    b = len(per)
    pooled_without: dict[bytes, topology.FabricStatistics] = {}

    def pooled_of(keep):
        key = np.asarray(keep).tobytes()
        if key not in pooled_without:
            pooled_without[key] = topology.pool_fabric(
                [x for k in np.flatnonzero(keep) for x in per[k]])
        return pooled_without[key]

    sem = {key: analysis.jackknife_sem(lambda keep, key=key: getattr(pooled_of(keep), key), b)
           if b > 1 else None for key in FABRIC_KEYS}
    q, qs = analysis.mean_sem(r.stats.q_over_p)
    return Fabric(dict(pooled.as_dict()), sem, q, qs, b, sum(len(f) for f in per),
                  r.inertial_number, pooled=pooled)


def deficit_angles(r: AnalysedRun) -> DeficitAngles:
    """:class:`DeficitAngles` of a run (paper: 162°, 172°)."""
    small, large = deficits_per_assembly(r)
    rad = np.concatenate([d.radius for ds in r.deficits for d in ds])
    dfc = np.degrees(np.concatenate([d.deficit for ds in r.deficits for d in ds]))
    cut = 0.5 * (rad.min() + rad.max())
    n_all = np.concatenate([d.coordination for ds in r.deficits for d in ds])
    by_n = {}
    for n in np.unique(n_all):
        for name, sel in (("small", rad <= cut), ("large", rad > cut)):
            m = sel & (n_all == n)
            if m.any():
                by_n.setdefault(str(int(n)), {})[name] = float(np.nanmean(dfc[m]))
    ms, ss = analysis.mean_sem(small)
    ml, sl = analysis.mean_sem(large)
    three = n_all >= 3
    return DeficitAngles(ms, ss, ml, sl, by_n, float(np.nanmean(dfc[(rad <= cut) & three])),
                         float(np.nanmean(dfc[(rad > cut) & three])), int(dfc.size),
                         r.inertial_number, small=dfc[rad <= cut], large=dfc[rad > cut],
                         per_assembly=(small, large))


def run_numbers(r: AnalysedRun) -> RunNumbers:
    """:class:`RunNumbers` of a run."""
    counts = journal_counts(r)
    t2 = table2_numbers(r)
    small, large = deficits_per_assembly(r)
    return RunNumbers(
        **dataclasses.asdict(pooled_means(r)), journal_entropy=pooled_journal_entropy(counts),
        journal_entropy_sem=jackknife_sem(lambda k: pooled_journal_entropy(counts[k]),
                                          r.assemblies),
        distances=t2.distances, distances_sem=t2.distances_sem,
        **dict(zip(("deficit_small_deg", "deficit_small_deg_sem"), analysis.mean_sem(small),
                   strict=True)),
        **dict(zip(("deficit_large_deg", "deficit_large_deg_sem"), analysis.mean_sem(large),
                   strict=True)))


def quasistatic_limit(series: list[AnalysedRun]) -> QuasistaticLimit:
    """The quasi-static limit: n̄ (pooled), rattler fraction and H_l (pooled journals) per
    run against I, each fitted by x(I) = x0 + a I^b (:func:`granjax.analysis.
    quasistatic_limit`, >= 4 runs, jackknife s.e.) and refitted over every range of >= 3
    contiguous runs (:func:`granjax.analysis.limit_spread`)."""
    series = sorted(series, key=lambda r: r.inertial_number)
    inertial = np.array([r.inertial_number for r in series])
    stats = {}
    for name, estimator, rows_of, statistic in LIMIT_STATISTICS:
        values = [np.asarray(rows_of(r)) for r in series]
        stat = statistic or (lambda v: analysis.mean_sem(v)[0])
        means = [float(stat(v)) for v in values]
        sems = [jackknife_sem(lambda k, v=v, f=stat: f(v[k]), len(v)) for v in values]
        fit, err = None, None
        try:
            fit = analysis.quasistatic_limit(inertial, values, statistic=statistic)
        except ValueError as e:
            err = str(e)
        spread = analysis.limit_spread(inertial, means, sems) if len(series) >= 3 else None
        stats[name] = LimitStatistic(estimator, means, sems, fit.to_dict() if fit else None,
                                     err, spread, limit_fit=fit)
    return QuasistaticLimit(
        inertial.tolist(), [r.assemblies for r in series], [r.path.name for r in series],
        float(np.log10(inertial.max() / inertial.min())) if series else 0.0, **stats)


