"""``DIR/summary.json`` (the numbers for machines) and ``DIR/report.md`` (for people).

Both are pure functions of the typed results (:class:`~granjax.reproduce._records.
Reproduction`): :func:`build_summary` of the results, :func:`write_report` of the summary and
the results, so that ``granjax reproduce --report-only`` rebuilds both from the committed
``DIR/analysis.json`` alone (:meth:`~granjax.reproduce._records.Reproduction.from_json`).
Every sentence is computed from those numbers (:mod:`granjax.reproduce._notes`); the paper's
values come from :mod:`granjax.paper`.
"""

from __future__ import annotations

import os
from pathlib import Path

from granjax import analysis, paper
from granjax.reproduce import _notes, _variants, _verdicts
from granjax.reproduce._notes import fmt, pm
from granjax.reproduce._records import (
    LIMIT_ESTIMATORS,
    Fabric,
    Reproduction,
    json_ready,
    limit_record,
)

#: The keys of summary.json, besides the ``_sem`` companions.
SUMMARY_KEYS = (
    "mean_coordination", "rattler_fraction", "mean_valence", "peak_strain", "critical_strain",
    "peak_plateau", "q_over_p_critical", "porosity_critical", "journal_entropy",
    "journal_entropy_seed_spread", "journal_seed_spread_p5", "journal_mean_l",
    "journal_mean_dm", "model1_entropy", "model2_mean_coordination", "friction_sweep",
    "distances", "model3_reading", "scale", "mean_coordination_limit",
    "mean_coordination_limit_spread", "rattler_fraction_limit", "rattler_fraction_limit_spread",
    "journal_entropy_limit", "journal_entropy_limit_spread", "lowest_inertial",
    "deficit_small_deg", "deficit_large_deg", "compaction_indentation", "compaction_packings",
    "q_over_p_lammps",
    "friction_crossing", "rattler_variants", "physics_variants", "deficit_variants",
    "wall_seconds", "version", "limit", "journal_entropy_systematic",
    "seed_spread_random_floor", "seed_delta_m_persistence", "verdicts",
)
#: DEM statistics, each with a ``<key>_sem`` beside it.
SEM_KEYS = (
    "mean_coordination", "rattler_fraction", "mean_valence", "peak_strain", "critical_strain",
    "q_over_p_critical", "porosity_critical", "journal_entropy", "journal_mean_l",
    "journal_mean_dm", "mean_coordination_limit", "rattler_fraction_limit",
    "journal_entropy_limit", "deficit_small_deg", "deficit_large_deg", "distances",
)
#: Sections another study may leave for the report: (folder under results/, heading).
SECTIONS = (("speed_accuracy", "Speed and accuracy"), ("sensitivity", "Sensitivities"),
            ("stability", "Solver stability"),
            ("journal_systematics", "Journal systematics and seed dependence"),
            ("near_contact_census", "The near-contact census against n̄"),
            ("rattler_variants", "The rattler gap: protocol variants at one I"),
            ("rattler_variants_low_inertial",
             "The rattler gap: global damping and the dashpot where the gap is"),
            ("rolling_friction", "Rolling resistance beside sliding friction"))


def lowest(r: Reproduction) -> dict | None:
    """The run of the I series with the lowest I: what the I series holds for it, updated by
    ``r.lowest`` (every number of :class:`~granjax.reproduce._records.RunNumbers`) when that
    is the run."""
    inertial = (r.limit.inertial_number if r.limit else None) or []
    if not inertial:
        return None
    k = min(range(len(inertial)), key=lambda j: inertial[j])
    out = {"inertial_number": inertial[k], "assemblies": r.limit.assemblies[k],
           "distances": None, "deficit_small_deg": None, "deficit_large_deg": None}
    for name in LIMIT_ESTIMATORS:
        rec = limit_record(r, name)
        out[name] = rec.mean[k] if rec else None
        out[name + "_sem"] = rec.sem[k] if rec else None
    low = r.lowest
    if low and abs(low.inertial_number - inertial[k]) <= 1e-9 * inertial[k]:
        out.update(low.to_json())
    return out


def build_summary(r: Reproduction) -> dict:
    """summary.json from the results ``r``: the keys of :data:`SUMMARY_KEYS` with the
    ``_sem`` of :data:`SEM_KEYS` (JSON-ready)."""
    from granjax import __version__

    s: dict = {}
    main = r.pooled
    for key in ("mean_coordination", "rattler_fraction", "mean_valence"):
        s[key], s[key + "_sem"] = getattr(main, key), getattr(main, key + "_sem")
    f3 = r.stress
    per_assembly = f3.peak_plateau is not None  # older analyses read them off the mean curve
    for key in ("peak_strain", "critical_strain"):
        s[key] = getattr(f3, key) if per_assembly else None
        s[key + "_sem"] = getattr(f3, key + "_sem") if per_assembly else None
    s["peak_plateau"] = f3.peak_plateau
    for key in ("q_over_p_critical", "porosity_critical"):
        s[key], s[key + "_sem"] = getattr(f3, key), getattr(f3, key + "_sem")
    f4 = r.journals
    s["journal_entropy"], s["journal_entropy_sem"] = f4.journal_entropy, f4.journal_entropy_sem
    seed = f4.seed_study
    s["journal_entropy_seed_spread"] = seed["relative_spread"]
    p5 = [x for x in seed.get("l5_relative_std_of_probabilities") or [] if x is not None]
    s["journal_seed_spread_p5"] = max(p5) if p5 else None
    for key in ("journal_mean_l", "journal_mean_dm"):
        s[key], s[key + "_sem"] = getattr(f4, key), getattr(f4, key + "_sem")
    s["model1_entropy"] = f4.model1_entropy
    s["model2_mean_coordination"] = r.model2.model2_mean_coordination
    f9 = r.sweep
    s["friction_sweep"] = ({"friction": f9.friction, "dem": f9.dem, "dem_sem": f9.dem_sem,
                            "model2": f9.model2, "inertial_number": f9.inertial_number}
                           if f9 else {"friction": [], "dem": [], "dem_sem": [], "model2": []})
    t2 = r.table2
    s["distances"], s["distances_sem"] = t2.distances, t2.distances_sem
    s["model3_reading"] = t2.model3_reading
    s["scale"] = r.scale
    s["limit"] = {}
    for name in LIMIT_ESTIMATORS:
        est = limit_estimate(r, name)
        rec = limit_record(r, name)
        spread = rec.spread if rec else None
        if est is not None:
            s["limit"][name] = est.to_dict()
        s[name + "_limit"] = est.x0 if est else None
        s[name + "_limit_sem"] = est.se if est else None
        # the older refits over every range of >= 3 runs (zero-dof fits), kept for the key
        s[name + "_limit_spread"] = spread["spread"] if spread else None
    low = lowest(r)
    s["lowest_inertial"] = None if low is None else {
        k: low.get(k) for k in ("inertial_number", "mean_coordination", "rattler_fraction",
                                "journal_entropy", "distances", "deficit_small_deg",
                                "deficit_large_deg")}
    d = r.deficits
    for key in ("deficit_small_deg", "deficit_large_deg"):
        s[key], s[key + "_sem"] = getattr(d, key), getattr(d, key + "_sem")
    fab = r.fabric
    s["fabric"] = None if not fab else {
        k: fab.get(k) for k in ("fabric_anisotropy", "fabric_direction",
                                "force_anisotropy_normal", "force_anisotropy_tangential",
                                "branch_anisotropy", "stress_ratio",
                                "stress_ratio_reconstructed", "strong_contact_fraction",
                                "strong_stress_share", "strong_deviator_share",
                                "sliding_fraction", "force_tail_exponent", "q_over_p_history",
                                "contacts", "graphs")}
    s.update(_variants.summary_extras(r))
    s["journal_entropy_systematic"] = _variants.entropy_systematic(r)
    s["seed_spread_random_floor"] = _variants.seed_spread_floor(s, r)
    s["seed_delta_m_persistence"] = _variants.seed_persistence(r)
    s["wall_seconds"] = r.wall_seconds
    s["version"] = r.version or __version__
    s = json_ready(s)
    s["verdicts"] = json_ready(_verdicts.summary_verdicts(s, r, low)
                               + _variants.table_verdicts(s, r))
    return s


def limit_estimate(r: Reproduction, name: str) -> analysis.LimitEstimate | None:
    """:func:`granjax.analysis.limit_estimate` of statistic ``name`` over the I series (its
    runs' values and jackknife s.e. as analysis.json keeps them); None without a record or
    with fewer than 4 runs."""
    rec = limit_record(r, name)
    if rec is None or len(rec.mean or []) < 4:
        return None
    return analysis.limit_estimate(r.limit.inertial_number, rec.mean, rec.sem)


def _limit_cell(s: dict, r: Reproduction, name: str, pct: bool = False) -> str:
    if not (s.get("limit") or {}).get(name):
        return "limit I → 0: not in this analysis"
    d = 1 if pct else 3
    txt = f"limit I → 0: {_notes.limit_phrase(s, name, pct)}"
    low = lowest(r) or {}
    if low.get(name) is not None:
        txt += (f"; lowest measured I = {low['inertial_number']:.2g}: "
                f"{pm(low[name], low.get(name + '_sem'), d, pct)}")
    return txt


def _table(s: dict, r: Reproduction) -> list[str]:
    sc = s["scale"]
    It = f"I = {sc['inertial_number']:.2g}"
    f4 = r.journals
    seed = f4.seed_study
    nb, lb = s["mean_coordination"], s["mean_valence"]
    rows = [
        ("load-bearing n̄", fmt(paper.MEAN_COORDINATION, 2),
         pm(nb, s["mean_coordination_sem"]),
         f"{It}; {_notes.versus(s, 'mean_coordination')}; "
         f"{_limit_cell(s, r, 'mean_coordination')}"),
        ("mean valence l̄", fmt(paper.MEAN_VALENCE, 2), pm(lb, s["mean_valence_sem"]),
         f"{It}; {_notes.valence_identity(s)}"),
        ("rattler fraction", f"≈ {100 * paper.RATTLER_FRACTION:.0f} %",
         pm(s["rattler_fraction"], s["rattler_fraction_sem"], 1, True),
         f"{It}; {_notes.versus(s, 'rattler_fraction', 1, True)}; "
         f"{_limit_cell(s, r, 'rattler_fraction', pct=True)}"),
        ("peak strain", f"{100 * paper.PEAK_STRAIN:.0f} %",
         pm(s["peak_strain"], s["peak_strain_sem"], 1, True), f"{It}; {_notes.peak_note(s)}"),
        ("critical strain", "–".join(f"{100 * x:.0f}" for x in paper.CRITICAL_STRAIN) + " %",
         pm(s["critical_strain"], s["critical_strain_sem"], 1, True),
         f"{It}; {_notes.critical_note(s, r)}"),
        ("q/p at the critical state", "—", pm(s["q_over_p_critical"],
                                              s["q_over_p_critical_sem"]), It),
        _variants.lammps_row(s),
        ("porosity at the critical state", "—", pm(s["porosity_critical"],
                                                   s["porosity_critical_sem"], 4), It),
        ("H_l measured (journals pooled)", fmt(paper.JOURNAL_ENTROPY),
         pm(s["journal_entropy"], s["journal_entropy_sem"]) + " (statistical)",
         f"{It}; {f4.journals} journals; {_notes.versus(s, 'journal_entropy')}; "
         f"{_notes.entropy_systematic_note(s)} {_limit_cell(s, r, 'journal_entropy')}"),
        ("H_l predicted (Model I at the reported n̄)",
         f"{fmt(paper.MODEL1_ENTROPY)} (at n̄ {paper.MEAN_COORDINATION})",
         pm(s["model1_entropy"], None), _notes.entropy_gap_note(s)),
        ("journal ⟨l⟩ against Eq. (avgli) 2n̄/(n̄ − 2) (an identity)", "—",
         pm(s["journal_mean_l"], s.get("journal_mean_l_sem")),
         _notes.constraint_note(s, "journal_mean_l")),
        ("journal ⟨ΔM⟩ against Eq. (avgMi) n̄/(n̄ − 2) (an identity)", "—",
         pm(s["journal_mean_dm"], s.get("journal_mean_dm_sem")),
         _notes.constraint_note(s, "journal_mean_dm")),
        (f"seed spread of H_l ({seed['seeds']} seeds, one graph)",
         f"< {100 * paper.SEED_SPREAD_ENTROPY:.1f} %",
         pm(s["journal_entropy_seed_spread"], None, 2, True),
         _notes.below_bound(s, "journal_entropy_seed_spread",
                            "relative std of H_l over the seeds")),
        (f"seed spread of P_5,ΔM ({seed['seeds']} seeds, one graph)",
         f"< {100 * paper.SEED_SPREAD_P5:.0f} %", pm(s["journal_seed_spread_p5"], None, 1, True),
         _notes.below_bound(s, "journal_seed_spread_p5", "largest relative std over ΔM = 1 … 4")
         + "; " + _variants.floor_sentence(s)),
        (f"Model II n̄ at μ = {paper.FRICTION}", fmt(paper.MODEL2_MEAN_COORDINATION, 2),
         pm(s["model2_mean_coordination"], None), "the model alone (no DEM input)"),
        ("n̄(μ)", f"falls with μ; Model II above the DEM except at μ ≈ "
         f"{paper.MODEL2_CROSSING_FRICTION}", *_notes.friction_cells(r.sweep, s)),
        ("the μ ≈ 0.1 crossing", f"Model II below or at the DEM only near μ ≈ "
         f"{paper.MODEL2_CROSSING_FRICTION}", "—", _variants.crossing_sentence(s)),
        *_variants.indentation_rows(s),
        ("deficit angle, small particles", f"{paper.DEFICIT_SMALL_DEG:.0f}°",
         pm(s["deficit_small_deg"], s["deficit_small_deg_sem"], 1) + "°",
         f"{It}; n ≥ 3 only: {r.deficits.small_n_ge_3:.1f}°"),
        ("deficit angle, large particles", f"{paper.DEFICIT_LARGE_DEG:.0f}°",
         pm(s["deficit_large_deg"], s["deficit_large_deg_sem"], 1) + "°",
         f"{It}; n ≥ 3 only: {r.deficits.large_n_ge_3:.1f}°"),
    ]
    t2 = r.table2
    low = lowest(r) or {}
    for k, name in (("model1", "Model I"), ("model2", "Model II"), ("model3", "Model III")):
        note = It
        if k == "model3":
            other = "spread" if s["model3_reading"] == "cell" else "cell"
            note += (f"; reading `{s['model3_reading']}` (Eq. PlDeltaMIII as written); "
                     f"`{other}`: {pm(t2.all['model3_' + other], None, 4)}")
        ex = t2.excluded_mass[k]
        if ex and ex > 0:
            note += (f"; the DEM has no particle where the model puts {100 * ex:.2f} % of its "
                     "mass (left out of the sum, which is otherwise infinite)")
        if low.get("distances"):
            note += (f"; at the lowest I = {low['inertial_number']:.2g}: "
                     f"{pm(low['distances'][k], (low.get('distances_sem') or {}).get(k), 4)}")
        note += f"; {_notes.versus(s, 'distances.' + k, 4)}"
        rows.append((f"Table 2: distance of {name}", f"{paper.DISTANCES[k]}",
                     pm(s["distances"][k], s["distances_sem"][k], 4), note))
    rows.append(("Table 2 order", "I > II > III", *_notes.order_cells(s)))
    return ["| quantity | paper | granjax | note |", "|---|---|---|---|"] + [
        "| " + " | ".join(row) + " |" for row in rows]


_FABRIC_ROWS = (
    ("fabric_anisotropy", "fabric anisotropy a_c (load-bearing contacts)", 3),
    ("force_anisotropy_normal", "normal-force anisotropy a_n", 3),
    ("force_anisotropy_tangential", "tangential-force anisotropy a_t", 3),
    ("branch_anisotropy", "branch-length anisotropy a_l", 3),
    ("stress_ratio", "q/p of the load-bearing contacts", 3),
    ("stress_ratio_reconstructed", "(a_c + a_n + a_t)/2", 3),
    ("strong_contact_fraction", "strong contacts (f_n > ⟨f_n⟩), fraction", 3),
    ("strong_stress_share", "their share of p", 3),
    ("strong_deviator_share", "their share of q", 3),
    ("sliding_fraction", "sliding contacts (f_t at the Coulomb limit μ f_n)", 3),
    ("force_tail_exponent", "β of P(f/⟨f⟩) ∝ exp(−β f/⟨f⟩) above the mean", 2),
)


def fabric_section(f: Fabric | None) -> list[str]:
    """The report's fabric and force-network section: a table of the pooled statistics with
    their jackknife errors, and sentences that follow the numbers (the stress-force-fabric
    check, the strong network's share, sliding)."""
    if not f:
        return ["Not computed for this analysis (older analysis.json)."]

    def cell(key, digits):
        v, e = f.get(key), f.get(key + "_sem")
        if v is None:
            return "—"
        return f"{v:.{digits}f}" + (f" ± {e:.{digits}f}" if e is not None else "")

    lines = [f"All {f.graphs} critical-state graphs of the main run pooled as ratios of "
             f"sums over the load-bearing contacts (rattlers out), at I = "
             f"{f.inertial_number:.2g}; standard errors: the jackknife over its "
             f"{f.assemblies} assemblies.", "", "| statistic | value |", "|---|---|"]
    lines += [f"| {label} | {cell(key, d)} |" for key, label, d in _FABRIC_ROWS]
    lines.append("")
    rec, qp, qh = (f.get("stress_ratio_reconstructed"), f.get("stress_ratio"),
                   f.get("q_over_p_history"))
    if rec is not None and qp:
        ratio = rec / qp
        off = abs(1 - ratio)
        lines.append(
            f"The stress–force–fabric relation q/p ≈ (a_c + a_n + a_t)/2 gives {rec:.3f} "
            f"against the contacts' own {qp:.3f} ({100 * off:.1f} % "
            f"{'low' if ratio < 1 else 'high'}"
            + (f"; the history's q/p over the window: {qh:.3f}" if qh is not None else "")
            + f"): the relation leaves out the branch-length anisotropy (a_l = "
            f"{f.get('branch_anisotropy'):.3f} here) and the correlation of forces with lengths.")
    if f.get("strong_contact_fraction") is not None:
        frac, sp, sq = (f.get("strong_contact_fraction"), f.get("strong_stress_share"),
                        f.get("strong_deviator_share"))
        lines.append(
            f"The strong network ({100 * frac:.0f} % of the contacts) carries "
            f"{100 * sp:.0f} % of p" + (f" and {100 * sq:.0f} % of q" if sq is not None else "")
            + f", the weak network the other {100 * (1 - sp):.0f} % of p"
            + (f" and {100 * (1 - sq):.0f} % of q." if sq is not None else "."))
    if f.get("sliding_fraction") is not None:
        lines.append(f"{100 * f.get('sliding_fraction'):.1f} % of the load-bearing contacts are "
                     "at the Coulomb limit.")
    return lines


def write_report(path: str | os.PathLike, s: dict, r: Reproduction, *,
                 sections_root="results") -> str:
    """Writes report.md from the summary ``s`` and the results ``r``: the command,
    scale and cost; the quantity | paper | granjax | note table; the differences from the
    paper; every figure; the studies' sections under ``sections_root``."""
    path = Path(path)
    out = path.parent
    sc = s["scale"]
    It = f"I = {sc['inertial_number']:.2g}"
    rec = r.plan
    lines = [f"# granjax reproduce — {r.scale_name} scale", ""]
    lines += [
        f"Kuhn, *Dense granular flow at the critical state: maximum entropy and topological "
        f"disorder*, reproduced by granjax {s['version']}. Main run: {sc['assemblies']} "
        f"assemblies × {sc['disks']} disks (the paper's scene: {paper.DISKS_SMALL} disks of "
        f"d = 1 and {paper.DISKS_LARGE} of d = {paper.DIAMETER_RATIO}, μ = {paper.FRICTION}, "
        f"kt = kn, p = {paper.MEAN_STRESS:g} kn), strain increment {sc['increment']:g} per "
        f"step, dt = {sc['dt']:.4g}, to {100 * sc['strain']:.0f} % strain: inertial number "
        f"**{It}**.", "",
    ]
    lines += _notes.build_lines(s, r, rec)
    lines += ["", "## Summary: the paper's numbers beside ours", "",
              _notes.ESTIMATORS, "", *_table(s, r)]
    lines += ["", "## Where we differ from the paper", ""]
    lines += _notes.differences(s, r, lowest(r))
    lines += ["", "## Table 2 and the deficits at the lowest I", ""]
    lines += _variants.lowest_table(s, r)
    lines += ["", "## The rattler gap by experiment", ""] + _variants.variants_section(s, r)
    lines += ["", "## Deficit-angle variants", ""] + _variants.deficit_variants_section(r)
    lines += ["", "## Fabric and force network at the critical state", ""]
    lines += fabric_section(r.fabric)
    lines += ["", "## Scale", ""] + _notes.scale_notes(s, r, rec, lowest(r))
    fig = "figures"
    f9 = r.sweep
    lines += ["", "## Figures", "",
              "### Fig. 1: particle graphs", "",
              "Rattlers red, small voids (l = 3, 4) orange, large voids (l ≥ 6) green.", "",
              f"![initial]({fig}/fig1a_initial.png) ![steady]({fig}/fig1b_steady.png) "
              f"![detail]({fig}/fig1c_detail.png)", "",
              "### Fig. 3: stress and porosity", "",
              f"![Fig. 3]({fig}/fig3_stress_porosity.png)", "",
              "### Fig. 4: journal probabilities P_{l,ΔM} (l = 5, 7) against Model I", "",
              f"Bars: the journals of all critical-state graphs pooled; boxes: one graph, "
              f"{r.journals.seed_study['seeds']} seeds.", "",
              f"![Fig. 4]({fig}/fig4_journal.png)", "",
              "### Fig. 5: Model I against the DEM (P_l, P_n)", "",
              f"![Fig. 5]({fig}/fig5_model1.png)", "",
              "### Fig. 8: Model II against the DEM", "", f"![Fig. 8]({fig}/fig8_model2.png)",
              "",
              "### Fig. 9: n̄ against μ (one vmapped batch, one μ per assembly)", "",
              f"![Fig. 9]({fig}/fig9_friction.png)" if f9 else "(no friction sweep)", "",
              "### Fig. 10: Model III against the DEM, both readings", "",
              f"![Fig. 10]({fig}/fig10_model3.png)", "",
              "### Deficit angles", "", f"![deficits]({fig}/deficit_angles.png)", "",
              *(["### Fabric and force network", "",
                 "Contact directions with the fit (1 + a_c cos 2(θ − θ_c))/2π; P(f/⟨f⟩) "
                 "with its exponential tail.", "", f"![fabric]({fig}/fabric.png)", ""]
                if r.fabric else []),
              "### The quasi-static limit", ""]
    lines += _notes.limit_notes(s, r, {n: limit_record(r, n) for n in LIMIT_ESTIMATORS})
    if r.limit and r.limit.inertial_number:
        lines += ["", f"![limit]({fig}/quasistatic_limit.png)"]
    root = Path(sections_root)
    for folder, heading in SECTIONS:
        sec = root / folder / "section.md"
        if not sec.exists():
            continue
        text = sec.read_text().strip()
        extra = []
        for png in sorted((root / folder).glob("*.png")):
            rel = os.path.relpath(png, out)
            if f"]({png.name})" in text:  # the section's own link, relative to its folder
                text = text.replace(f"]({png.name})", f"]({rel})")
            else:
                extra.append(f"![{png.stem}]({rel})")
        lines += ["", f"## {heading}", "", text, ""] + extra
    lines += ["", "## Files", "",
              "`summary.json` (these numbers for machines), `analysis.json` (every figure's "
              "numbers; `granjax reproduce --report-only` rebuilds summary.json and this "
              "report from it), `figures/` (PNG, CSV and JSON per figure).", ""]
    text = "\n".join(lines) + "\n"
    from granjax import io

    io.atomic_write_text(path, text)
    return text

