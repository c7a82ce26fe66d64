"""``DIR/summary.json`` (the numbers for machines) and ``DIR/report.md`` (for people)."""

from __future__ import annotations

import math
import os
from pathlib import Path

from granjax.reproduce._results import PAPER, json_ready

#: The keys of summary.json (issue 6), besides the ``_sem`` companions.
SUMMARY_KEYS = (
    "mean_coordination", "rattler_fraction", "mean_valence", "peak_strain", "critical_strain",
    "q_over_p_critical", "porosity_critical", "journal_entropy", "journal_entropy_seed_spread",
    "model1_entropy", "model2_mean_coordination", "friction_sweep", "distances",
    "model3_reading", "scale", "mean_coordination_limit", "rattler_fraction_limit",
    "journal_entropy_limit", "deficit_small_deg", "deficit_large_deg", "wall_seconds",
    "version",
)
#: DEM statistics, each with a ``<key>_sem`` beside it.
SEM_KEYS = (
    "mean_coordination", "rattler_fraction", "mean_valence", "peak_strain", "critical_strain",
    "q_over_p_critical", "porosity_critical", "journal_entropy", "mean_coordination_limit",
    "rattler_fraction_limit", "journal_entropy_limit", "deficit_small_deg", "deficit_large_deg",
    "distances",
)
#: Sections another study may leave for the report: (folder under results/, heading).
SECTIONS = (("speed_accuracy", "Speed and accuracy"), ("sensitivity", "Sensitivities"),
            ("stability", "Solver stability"))


def build_summary(r: dict) -> dict:
    """summary.json from the collected results ``r`` (see :func:`granjax.reproduce.reproduce`)."""
    from granjax import __version__, analysis

    main = r["main"]
    st = main.stats
    s = {}
    for key, name in (("mean_coordination", "mean_coordination"),
                      ("rattler_fraction", "rattler_fraction")):
        s[key], s[key + "_sem"] = analysis.mean_sem(getattr(st, name))
    s["mean_valence"], s["mean_valence_sem"] = r["mean_valence"]
    f3 = r["fig3"]
    for key in ("peak_strain", "critical_strain", "q_over_p_critical", "porosity_critical"):
        s[key], s[key + "_sem"] = f3[key], f3[key + "_sem"]
    f4 = r["fig4"]
    s["journal_entropy"], s["journal_entropy_sem"] = f4["journal_entropy"], f4[
        "journal_entropy_sem"]
    s["journal_entropy_seed_spread"] = f4["seed_study"]["relative_spread"]
    s["model1_entropy"] = f4["model1_entropy"]
    s["model2_mean_coordination"] = r["fig8"]["model2_mean_coordination"]
    f9 = r.get("fig9")
    s["friction_sweep"] = ({"friction": f9["friction"], "dem": f9["dem"],
                            "dem_sem": f9["dem_sem"], "model2": f9["model2"],
                            "inertial_number": f9["inertial_number"]} if f9 else
                           {"friction": [], "dem": [], "dem_sem": [], "model2": []})
    t2 = r["table2"]
    s["distances"], s["distances_sem"] = t2["distances"], t2["distances_sem"]
    s["model3_reading"] = t2["model3_reading"]
    s["scale"] = r["scale"]
    lim = r.get("limit") or {}
    for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
        fit = (lim.get(name) or {}).get("fit")
        s[name + "_limit"] = fit["x0"] if fit else None
        s[name + "_limit_sem"] = fit["x0_sem"] if fit else None
    d = r["deficits"]
    for key in ("deficit_small_deg", "deficit_large_deg"):
        s[key], s[key + "_sem"] = d[key], d[key + "_sem"]
    s["wall_seconds"] = r["wall_seconds"]
    s["version"] = __version__
    return json_ready(s)


def _pm(m, s, digits=3, pct=False) -> str:
    if m is None or (isinstance(m, float) and not math.isfinite(m)):
        return "—"
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    if s is None or (isinstance(s, float) and not math.isfinite(s)):
        return f"{k * m:.{digits}f}{unit}"
    return f"{k * m:.{digits}f} ± {k * s:.{digits}f}{unit}"


def _diff(ours, sem, paper) -> str:
    if ours is None or paper is None:
        return ""
    d = ours - paper
    if sem:
        return f"{d:+.3f} ({abs(d) / sem:.0f} s.e.)" if sem > 0 else f"{d:+.3f}"
    return f"{d:+.3f}"


def write_report(path: str | os.PathLike, s: dict, r: dict, *, sections_root="results") -> str:
    """Writes report.md (every figure; the quantity | paper | granjax | note table)."""
    path = Path(path)
    out = path.parent
    sc = s["scale"]
    I = sc["inertial_number"]  # noqa: E741
    It = f"I = {I:.2g}"
    lim = r.get("limit") or {}
    title = f"{r['scale_name']} scale"
    if r["plan"].main.external:
        title += f", main run `{r['plan'].main.external}`"
    lines = [f"# granjax reproduce — {title}", ""]
    lines += [
        f"Kuhn, *Dense granular flow at the critical state: maximum entropy and topological "
        f"disorder*, reproduced by granjax {s['version']}. Main run: {sc['assemblies']} "
        f"assemblies × {sc['disks']} disks (the paper's scene: 468 disks of d = 1 and 208 of "
        f"d = 1.5, μ = 0.5, kt = kn, p = 2e-4 kn), strain increment {sc['increment']:g} per step,"
        f" dt = {sc['dt']:.4g}, to {100 * sc['strain']:.0f} % strain: inertial number "
        f"**{It}**. {r['main_note']}", "",
        f"Wall time: {s['wall_seconds']:.0f} s in all ({r['wall_note']}).", "",
    ]
    lines += ["## Summary: the paper's numbers beside ours", "",
              "Every DEM figure is mean ± standard error over assemblies (jackknife over "
              "assemblies for the strains read off the mean curve, for H_l and for Table 2), "
              "at the inertial number given; *limit* = extrapolated to I → 0 "
              "(below).", "",
              "| quantity | paper | granjax | note |", "|---|---|---|---|"]

    def limit_txt(name, pct=False):
        fit = (lim.get(name) or {}).get("fit")
        if not fit:
            return "limit: not available"
        return (f"limit I → 0: {_pm(fit['x0'], fit['x0_sem'], pct=pct, digits=1 if pct else 3)}"
                f" (fit over I = {min(fit['inertial_number']):.2g}–"
                f"{max(fit['inertial_number']):.2g})")

    gap = (s["model1_entropy"] - s["journal_entropy"]) if s["journal_entropy"] else None
    f9 = r.get("fig9") or {}
    rows = [
        ("load-bearing n̄", "3.23", _pm(s["mean_coordination"], s["mean_coordination_sem"]),
         f"{It}; {_diff(s['mean_coordination'], s['mean_coordination_sem'], 3.23)}; "
         f"{limit_txt('mean_coordination')}"),
        ("mean valence l̄", "5.24", _pm(s["mean_valence"], s["mean_valence_sem"]),
         f"{It}; = 2n̄/(n̄ − 2) on every graph"),
        ("rattler fraction", "≈ 11 %", _pm(s["rattler_fraction"], s["rattler_fraction_sem"],
                                           1, True),
         f"{It}; {limit_txt('rattler_fraction', pct=True)}"),
        ("peak strain", "2 %", _pm(s["peak_strain"], s["peak_strain_sem"], 1, True),
         f"{It}; max of the 11-point running mean of the assembly-mean q/p"),
        ("critical strain", "16–18 %", _pm(s["critical_strain"], s["critical_strain_sem"], 1,
                                           True),
         f"{It}; q/p within ±10 % and solid fraction within ±0.002 of their 16–25 % means"),
        ("q/p at the critical state", "—", _pm(s["q_over_p_critical"],
                                               s["q_over_p_critical_sem"]), It),
        ("porosity at the critical state", "—", _pm(s["porosity_critical"],
                                                    s["porosity_critical_sem"], 4), It),
        ("H_l measured (journals)", "3.191", _pm(s["journal_entropy"], s["journal_entropy_sem"]),
         f"{It}; {r['fig4']['journals']} journals pooled; {limit_txt('journal_entropy')}"),
        ("H_l predicted (Model I at the run's n̄)", "3.306 (at n̄ 3.23)",
         _pm(s["model1_entropy"], None),
         f"gap predicted − measured {gap:.3f} (paper 0.115)" if gap is not None else ""),
        ("seed spread of H_l (50 seeds, one graph)", "< 0.5 %",
         _pm(s["journal_entropy_seed_spread"], None, 2, True),
         f"relative std over {r['fig4']['seed_study']['seeds']} seeds on "
         f"{r['fig4']['seed_study']['snapshot']}"),
        ("Model II n̄ at μ = 0.5", "3.40", _pm(s["model2_mean_coordination"], None),
         "the model alone (no DEM input)"),
        ("n̄(μ) trend", "falls with μ; Model II above the DEM except at μ ≈ 0.1",
         (f"DEM slope {f9['dem_slope']:.3f}, Model II {f9['model2_slope']:.3f} per unit μ"
          if f9.get("dem_slope") is not None else "—"),
         (f"I = {f9['inertial_number']:.2g}, {f9['assemblies_per_friction']} assemblies per μ; "
          f"DEM falls monotonically: {f9['dem_falls']}") if f9 else "no sweep"),
        ("deficit angle, small particles", "162°", _pm(s["deficit_small_deg"],
                                                       s["deficit_small_deg_sem"], 1) + "°",
         f"{It}; n ≥ 3 only: {r['deficits']['small_n_ge_3']:.1f}°"),
        ("deficit angle, large particles", "172°", _pm(s["deficit_large_deg"],
                                                       s["deficit_large_deg_sem"], 1) + "°",
         f"{It}; n ≥ 3 only: {r['deficits']['large_n_ge_3']:.1f}°"),
    ]
    for k, name in (("model1", "Model I"), ("model2", "Model II"), ("model3", "Model III")):
        note = It
        if k == "model3":
            other = "spread" if s["model3_reading"] == "cell" else "cell"
            note += (f"; reading `{s['model3_reading']}` (closer to the DEM; `{other}`: "
                     f"{_pm(r['table2']['all']['model3_' + other], None, 4)})")
        ex = r["table2"]["excluded_mass"][k]
        if ex > 0:
            note += (f"; the DEM has no particle where the model puts {100 * ex:.2f} % of its "
                     "mass (left out of the sum, which is otherwise infinite)")
        rows.append((f"Table 2: distance of {name}", f"{PAPER['distances'][k]}",
                     _pm(s["distances"][k], s["distances_sem"][k], 4), note))
    d = {k: (math.inf if v is None else v) for k, v in s["distances"].items()}
    order = d["model1"] > d["model2"] > d["model3"]
    rows.append(("Table 2 order", "I > II > III", "I > II > III" if order else
                 " > ".join(sorted(d, key=d.get, reverse=True)), "reproduced" if order else
                 "NOT reproduced"))
    for row in rows:
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Where we differ from the paper, and why", ""]
    lines += r["differences"]
    lines += ["", "## Scale", ""] + r["scale_notes"]
    fig = "figures"
    lines += ["", "## Figures", "",
              "### Fig. 1: particle graphs", "",
              "Rattlers red, small voids (l = 3, 4) orange, large voids (l ≥ 6) green.", "",
              f"![initial]({fig}/fig1a_initial.png) ![steady]({fig}/fig1b_steady.png) "
              f"![detail]({fig}/fig1c_detail.png)", "",
              "### Fig. 3: stress and porosity", "",
              f"![Fig. 3]({fig}/fig3_stress_porosity.png)", "",
              "### Fig. 4: journal probabilities P_{l,ΔM} (l = 5, 7) against Model I", "",
              "Bars: the journals of all critical-state graphs pooled; boxes: one graph, "
              "50 seeds.", "", f"![Fig. 4]({fig}/fig4_journal.png)", "",
              "### Fig. 5: Model I against the DEM (P_l, P_n)", "",
              f"![Fig. 5]({fig}/fig5_model1.png)", "",
              "### Fig. 8: Model II against the DEM", "", f"![Fig. 8]({fig}/fig8_model2.png)",
              "",
              "### Fig. 9: n̄ against μ (one vmapped batch, one μ per assembly)", "",
              f"![Fig. 9]({fig}/fig9_friction.png)" if f9 else "(no friction sweep)", "",
              "### Fig. 10: Model III against the DEM, both readings", "",
              f"![Fig. 10]({fig}/fig10_model3.png)", "",
              "### Deficit angles", "", f"![deficits]({fig}/deficit_angles.png)", "",
              "### The quasi-static limit", ""]
    lines += r["limit_notes"]
    if lim.get("inertial_number") is not None and len(lim["inertial_number"]):
        lines += ["", f"![limit]({fig}/quasistatic_limit.png)"]
    if (out / "notes.md").exists():  # the builder's own notes on this folder
        lines += ["", "## Notes on this build", "", (out / "notes.md").read_text().strip(), ""]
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
        lines += ["", f"## {heading} (from `{sec}`)", "", text, ""] + extra
    lines += ["", "## Files", "",
              "`summary.json` (these numbers for machines), `figures/` (PNG, CSV and JSON per "
              "figure), `runs/` (the shear folders: snapshots, history.csv, checkpoints; not "
              "committed).", ""]
    text = "\n".join(lines) + "\n"
    from granjax import io

    io.atomic_write_text(path, text)
    return text
