"""The typed results of ``granjax reproduce``: one frozen dataclass per figure or table
(:class:`StressPorosity`, :class:`JournalStats`, :class:`Table2`, ...) and
:class:`Reproduction`, all of them together.

A result's fields are the keys of its JSON in ``DIR/analysis.json`` and
``DIR/figures/*.json`` (:meth:`Result.to_json`, :meth:`Result.from_json`), in order; the
fields marked :func:`figure_only` (arrays a figure draws) are not written, so a result read
back from JSON has them as None: it gives the summary and the report
(:mod:`granjax.reproduce._report`) but no figure (:mod:`granjax.reproduce._figures`). The
results are computed by :mod:`granjax.reproduce._results`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from granjax import analysis

if TYPE_CHECKING:
    from granjax import topology


def json_ready(x):
    """NaN/inf -> None, numpy and jax arrays -> Python lists and floats, typed results -> their
    JSON (JSON has no NaN)."""
    if isinstance(x, Result):
        return x.to_json()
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


# --- typed results -----------------------------------------------------------------------------

def figure_only():
    """A field a figure draws that is not written to JSON (None when read back); keyword
    only."""
    return dataclasses.field(default=None, repr=False, compare=False, kw_only=True,
                             metadata={"figure": True})


class Result:
    """A typed result: its non-figure fields are its JSON's keys, in order."""

    @classmethod
    def _json_fields(cls):
        return [f for f in dataclasses.fields(cls) if not f.metadata.get("figure")]

    def to_json(self) -> dict:
        """The JSON-ready dict of the numbers (figure-only fields left out)."""
        return json_ready({f.name: getattr(self, f.name) for f in self._json_fields()})

    @classmethod
    def from_json(cls, doc: dict | None):
        """The result from its JSON (absent keys: None); None for None."""
        if doc is None:
            return None
        return cls(**{f.name: doc.get(f.name) for f in cls._json_fields()})


@dataclasses.dataclass(frozen=True)
class PooledMeans(Result):
    """The pooled n̄ and l̄ (ratios of sums over every window snapshot) with their jackknife
    s.e. over assemblies, and the rattler fraction (mean over assemblies) with its s.e."""

    mean_coordination: float
    mean_coordination_sem: float
    mean_valence: float
    mean_valence_sem: float
    rattler_fraction: float
    rattler_fraction_sem: float
    inertial_number: float
    assemblies: int


@dataclasses.dataclass(frozen=True)
class RunNumbers(PooledMeans):
    """One run's headline numbers (the main run's estimators, so that runs at different I
    compare like with like): :class:`PooledMeans`, the pooled H_l, Table 2's distances
    (keyed ``model1``, ``model2``, ``model3``) and the mean deficits (degrees), each with its
    s.e."""

    journal_entropy: float
    journal_entropy_sem: float
    distances: dict
    distances_sem: dict
    deficit_small_deg: float
    deficit_small_deg_sem: float
    deficit_large_deg: float
    deficit_large_deg_sem: float


@dataclasses.dataclass(frozen=True)
class ScaleRecord(Result):
    """The main run's scale: assemblies, disks, strain increment per step, final strain, time
    step (units of √(m/kn)) and mean inertial number."""

    assemblies: int
    disks: int
    increment: float
    strain: float
    dt: float
    inertial_number: float


@dataclasses.dataclass(frozen=True)
class _Drawn(Result):
    """A result drawn as one figure with a title: ``label`` ("B assemblies, I = …")."""

    label: str | None = figure_only()


@dataclasses.dataclass(frozen=True)
class _Panel(_Drawn):
    """A result drawn as one P_n panel (:func:`granjax.plotting.plot_distribution_panels`)."""

    panel: dict | None = figure_only()


@dataclasses.dataclass(frozen=True)
class ParticleGraphs(Result):
    """Paper Fig. 1: the load-bearing graphs of one assembly at strain 0 and at its last
    window snapshot (n̄ and rattler fraction of each panel: ``fig1a_initial``,
    ``fig1b_steady``, ``fig1c_detail``); ``panels`` holds (name, strain, zoom,
    :class:`~granjax.reproduce._results.SnapshotTopology`) per panel for drawing."""

    assembly: int
    initial_strain: float
    steady_strain: float
    fig1a_initial: dict
    fig1b_steady: dict
    fig1c_detail: dict
    panels: tuple | None = figure_only()


@dataclasses.dataclass(frozen=True)
class StressPorosity(_Drawn):
    """Paper Fig. 3: per-assembly peak and critical strains (mean ± s.e.; ``critical_strain
    _settled`` assemblies settle), the plateau of the mean curve and its band-rule critical
    strain, q/p and porosity over the window (mean ± s.e.)."""

    peak_strain: float
    peak_strain_sem: float
    peak_plateau: dict
    critical_strain: float
    critical_strain_sem: float
    critical_strain_settled: int
    critical_strain_mean_curve: float
    q_over_p_critical: float
    q_over_p_critical_sem: float
    porosity_critical: float
    porosity_critical_sem: float
    inertial_number: float
    assemblies: int
    curves: analysis.Curves | None = figure_only()
    snapshot_strains: tuple | None = figure_only()


@dataclasses.dataclass(frozen=True)
class JournalStats(_Drawn):
    """Paper Fig. 4: the pooled journals' H_l, ⟨l⟩ and ⟨ΔM⟩ (jackknife s.e.), Model I's H_l
    at the pooled n̄, journal counts and costs, and the seed study on one graph
    (``seed_study``: snapshot, seeds, failed, entropy mean and std, their ratio, the
    relative std of P_{5,ΔM} for ΔM = 1 … 4). Figure-only: the pooled P_{l,ΔM} ((L, L)),
    Model I's ((L_MAX + 1, L_MAX + 1)) and the seeds' ((K, L, L))."""

    journal_entropy: float
    journal_entropy_sem: float
    journal_entropy_estimator: str
    journal_mean_l: float
    journal_mean_l_sem: float
    journal_mean_dm: float
    journal_mean_dm_sem: float
    model1_entropy: float
    mean_coordination_pooled: float
    journals: int
    journal_failures: int
    journal_reading: str
    forced_per_journal: float
    pseudo_per_face: float
    seed_study: dict
    inertial_number: float
    valences: tuple | None = figure_only()
    measured: np.ndarray | None = figure_only()
    model: np.ndarray | None = figure_only()
    seed_probabilities: np.ndarray | None = figure_only()


@dataclasses.dataclass(frozen=True)
class ModelOne(_Drawn):
    """Paper Fig. 5: Model I against the DEM at the pooled n̄; ``P_l`` and ``P_n``:
    {"values", "dem", "model1"} over l = 3 … l_max and n = 2 … n_max."""

    mean_coordination_pooled: float
    mean_valence_pooled: float
    P_l: dict
    P_n: dict


@dataclasses.dataclass(frozen=True)
class ModelTwo(_Panel):
    """Paper Fig. 8: Model II (μ = 0.5) beside the DEM's P_n (n = ``values``) and its mean
    deficits (degrees, small and large)."""

    model2_mean_coordination: float
    dem_mean_coordination: float
    values: list
    dem: list
    model2: list
    model2_mean_deficit_deg: list


@dataclasses.dataclass(frozen=True)
class ModelThree(_Panel):
    """Paper Fig. 10: Model III in both readings of Eq. (HIII) beside the DEM's P_n."""

    dem_mean_coordination: float
    values: list
    dem: list
    model3_cell: list
    model3_spread: list


@dataclasses.dataclass(frozen=True)
class FrictionSweep(_Drawn):
    """Paper Fig. 9: the DEM's n̄ per μ (mean ± s.e. over its assemblies) and Model II's,
    their slopes per unit μ, whether the DEM falls monotonically. Figure-only: Model II on
    a fine μ grid."""

    friction: list
    dem: list
    dem_sem: list
    model2: list
    dem_slope: float
    model2_slope: float
    dem_falls: bool | None
    inertial_number: float
    assemblies_per_friction: int
    grid: np.ndarray | None = figure_only()
    curve: list | None = figure_only()


@dataclasses.dataclass(frozen=True)
class Table2(Result):
    """Table 2: distances Σ P ln(P / P_DEM) of Models I, II, III from the DEM's pooled P_n
    with jackknife s.e. and the model mass left out where the DEM has no particle
    (``distances``, ``distances_sem``, ``excluded_mass`` keyed ``model1``, ``model2``,
    ``model3``, Model III in reading ``model3_reading``; ``all*``: both readings)."""

    distances: dict
    distances_sem: dict
    excluded_mass: dict
    all: dict
    all_sem: dict
    all_excluded_mass: dict
    model3_reading: str
    paper: dict
    inertial_number: float


@dataclasses.dataclass(frozen=True)
class DeficitAngles(Result):
    """The deficit angles 2π − Σθ (degrees) by particle size: means over assemblies ± s.e.,
    per coordination n, over n ≥ 3 only. Figure-only: every particle's deficit by size and
    the per-assembly means."""

    deficit_small_deg: float
    deficit_small_deg_sem: float
    deficit_large_deg: float
    deficit_large_deg_sem: float
    by_coordination: dict
    small_n_ge_3: float
    large_n_ge_3: float
    particles: int
    inertial_number: float
    small: np.ndarray | None = figure_only()
    large: np.ndarray | None = figure_only()
    per_assembly: tuple | None = figure_only()


#: The fabric and force-network statistics of the report, with a standard error each.
FABRIC_KEYS = ("fabric_anisotropy", "force_anisotropy_normal", "force_anisotropy_tangential",
               "branch_anisotropy", "stress_ratio", "stress_ratio_reconstructed",
               "strong_contact_fraction", "strong_stress_share", "strong_deviator_share",
               "sliding_fraction", "force_tail_exponent")
_FABRIC_EXTRA = ("q_over_p_history", "q_over_p_history_sem", "assemblies", "graphs",
                 "inertial_number")


@dataclasses.dataclass(frozen=True)
class Fabric(Result):
    """The critical-state fabric and force network: ``statistics``, the pooled
    :meth:`~granjax.topology.FabricStatistics.as_dict`; ``sem``, the jackknife s.e. of each
    of :data:`FABRIC_KEYS`; the history's q/p over the window beside them. Its JSON is flat
    (``<key>`` and ``<key>_sem``)."""

    statistics: dict
    sem: dict
    q_over_p_history: float
    q_over_p_history_sem: float
    assemblies: int
    graphs: int
    inertial_number: float
    pooled: topology.FabricStatistics | None = figure_only()

    def get(self, key: str):
        """A statistic, its ``<key>_sem``, or one of the other fields by name (None if
        absent)."""
        if key in self.statistics:
            return self.statistics[key]
        if key.endswith("_sem") and key[:-4] in FABRIC_KEYS:
            return self.sem.get(key[:-4])
        return getattr(self, key, None) if key in _FABRIC_EXTRA else None

    def to_json(self) -> dict:
        doc = dict(self.statistics)
        doc.update({k + "_sem": self.sem.get(k) for k in FABRIC_KEYS})
        doc.update({k: getattr(self, k) for k in _FABRIC_EXTRA})
        return json_ready(doc)

    @classmethod
    def from_json(cls, doc: dict | None):
        if not doc:
            return None
        stats = {k: v for k, v in doc.items() if k not in _FABRIC_EXTRA
                 and not (k.endswith("_sem") and k[:-4] in FABRIC_KEYS)}
        return cls(stats, {k: doc.get(k + "_sem") for k in FABRIC_KEYS},
                   *(doc.get(k) for k in _FABRIC_EXTRA))


@dataclasses.dataclass(frozen=True)
class LimitStatistic(Result):
    """One statistic over the I series: its estimator, the runs' values and s.e., the fit
    (:meth:`granjax.analysis.LimitFit.to_dict`, None if it failed with ``error``) and
    :func:`granjax.analysis.limit_spread`. Figure-only: the :class:`~granjax.analysis.
    LimitFit`."""

    estimator: str | None
    mean: list
    sem: list
    fit: dict | None
    error: str | None
    spread: dict | None
    limit_fit: analysis.LimitFit | None = figure_only()


#: The estimator of each I-series statistic (the main run's: one estimator per statistic).
LIMIT_ESTIMATORS = {"mean_coordination": "pooled", "rattler_fraction": "mean over assemblies",
                    "journal_entropy": "pooled"}


@dataclasses.dataclass(frozen=True)
class QuasistaticLimit(Result):
    """The I series: the runs (sorted by I), their assemblies, the span in decades, and a
    :class:`LimitStatistic` per statistic of :data:`LIMIT_ESTIMATORS`."""

    inertial_number: list
    assemblies: list
    runs: list
    span_decades: float
    mean_coordination: LimitStatistic | None
    rattler_fraction: LimitStatistic | None
    journal_entropy: LimitStatistic | None

    def statistic(self, name: str) -> LimitStatistic | None:
        """The :class:`LimitStatistic` named ``name``."""
        return getattr(self, name)

    @classmethod
    def from_json(cls, doc: dict | None):
        """From its JSON; a statistic without its refits over the fit ranges gets them."""
        if not doc:
            return None
        stats = {}
        for name in LIMIT_ESTIMATORS:
            rec = LimitStatistic.from_json(doc.get(name))
            if rec is not None and rec.spread is None and len(rec.mean or []) >= 3:
                rec = dataclasses.replace(rec, spread=analysis.limit_spread(
                    doc["inertial_number"], rec.mean, rec.sem))
            stats[name] = rec
        return cls(doc.get("inertial_number"), doc.get("assemblies"), doc.get("runs"),
                   doc.get("span_decades"), **stats)


# --- the whole reproduction --------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Attached:
    """The committed files beside an analysis that the report reads as they are (their
    formats are their writers'): the LAMMPS q/p comparison, the rattler-census,
    deficit-angle and physics variant tables, the journal systematics
    (``experiments/journal_systematics.py``) and the seed study's mean P_{l,ΔM} of
    ``figures/fig4_journal.csv`` ({"l,ΔM": mean}) (None where absent)."""

    lammps: dict | None = None
    rattler_variants: dict | None = None
    deficit_variants: dict | None = None
    physics_variants: dict | None = None
    journal_systematics: dict | None = None
    seed_means: dict | None = None


#: (field of :class:`Reproduction`, its key in ``DIR/analysis.json``, its result type).
_PARTS = (
    ("scale_name", "scale_name", None), ("version", "version", None),
    ("pooled", "pooled", PooledMeans), ("graphs", "fig1", ParticleGraphs),
    ("stress", "fig3", StressPorosity), ("journals", "fig4", JournalStats),
    ("model1", "fig5", ModelOne), ("model2", "fig8", ModelTwo), ("model3", "fig10", ModelThree),
    ("table2", "table2", Table2), ("deficits", "deficits", DeficitAngles),
    ("fabric", "fabric", Fabric), ("compaction", "compaction", None),
    ("sweep_failed", "sweep_failed", None), ("sweep", "fig9", FrictionSweep),
    ("limit_failed", "limit_failed", None), ("limit", "limit", QuasistaticLimit),
    ("lowest", "lowest", RunNumbers), ("scale", "scale", ScaleRecord),
    ("wall_seconds", "wall_seconds", None), ("wall_note", "wall_note", None),
    ("session_seconds", "session_seconds", None),
)


@dataclasses.dataclass(frozen=True)
class Reproduction:
    """Every result of one reproduction: the main run's figures and tables, the friction
    sweep, the I series, the lowest-I run's numbers, the scale and the wall time; beside
    them the plan (``DIR/plan.json``) and the :class:`Attached` files. ``DIR/analysis.json``
    is :meth:`to_json` (the figures under their file keys: ``fig1`` … ``fig10``).

    Attributes:
      compaction: mean ± s.e. of the packings' indentation
        (:func:`granjax.reproduce._variants.compaction_numbers`), None if unknown.
      sweep_failed: the sweep's failure message (None: it ran, or there is no sweep).
      limit_failed: I-series runs that failed, with their messages.
      lowest: the lowest-I run's numbers when it is not the main run.
      session_seconds: the stages' wall seconds of the last call.
    """

    scale_name: str
    version: str
    pooled: PooledMeans
    graphs: ParticleGraphs
    stress: StressPorosity
    journals: JournalStats
    model1: ModelOne
    model2: ModelTwo
    model3: ModelThree
    table2: Table2
    deficits: DeficitAngles
    fabric: Fabric | None
    compaction: dict | None
    sweep_failed: str | None
    sweep: FrictionSweep | None
    limit_failed: dict
    limit: QuasistaticLimit | None
    lowest: RunNumbers | None
    scale: ScaleRecord
    wall_seconds: float
    wall_note: str
    session_seconds: dict
    plan: dict = dataclasses.field(default_factory=dict)
    attached: Attached = Attached()

    def to_json(self) -> dict:
        """``DIR/analysis.json``'s dict (the plan and the attached files left out)."""
        return json_ready({key: getattr(self, name) for name, key, _t in _PARTS})

    @classmethod
    def from_json(cls, doc: dict, plan: dict | None = None,
                  attached: Attached | None = None) -> Reproduction:
        """From ``DIR/analysis.json``'s dict (absent keys: None), the plan and the files."""
        parts = {name: (kind.from_json(doc.get(key)) if kind else doc.get(key))
                 for name, key, kind in _PARTS}
        return cls(**parts, plan=plan or {}, attached=attached or Attached())


def limit_record(r: Reproduction, name: str) -> LimitStatistic | None:
    """The I-series record of statistic ``name`` if it uses the main run's estimator
    (:data:`LIMIT_ESTIMATORS`); a record without an estimator
    averaged per-assembly values, which for H_l is another estimator and is not used."""
    rec = r.limit.statistic(name) if r.limit else None
    if rec is None:
        return None
    est = rec.estimator or "mean over assemblies"
    if name != "mean_coordination" and est != LIMIT_ESTIMATORS[name]:
        return None
    return dataclasses.replace(rec, estimator=est)
