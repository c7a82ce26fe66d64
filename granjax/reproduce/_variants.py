"""The report's rows that come from committed files beside the analysis record: the packings'
indentation (``DIR/compaction/chunk_NNN.json``), the q/p comparison with LAMMPS
(``lammps_q_over_p.json``), the rattler-census, deficit-angle and physics variants
(``DIR/rattler_variants.json``, ``DIR/deficit_variants.json``, ``DIR/physics_variants.json``),
and the n̄(μ) crossing read off the friction sweep.

:func:`attach` reads what exists (:class:`~granjax.reproduce._records.Attached`); every
function after it reads only the typed results (:class:`~granjax.reproduce._records.
Reproduction`), so that ``granjax reproduce --report-only`` rebuilds the rows from the
committed files alone, and a file that is absent gives a row that says "not run".
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from granjax import paper, runs
from granjax.reproduce._notes import RESOLVED, _ok, fmt, pm
from granjax.reproduce._records import Attached

#: The committed LAMMPS q/p comparison (a ``results/reproduce`` file, read from ``DIR`` first).
LAMMPS_FILE = "lammps_q_over_p.json"
#: The variant files of a reproduce folder.
VARIANT_FILES = ("rattler_variants", "deficit_variants", "physics_variants")


def compaction_numbers(out: str | os.PathLike, main_run: str | os.PathLike | None = None
                       ) -> dict | None:
    """Mean ± s.e. over the packings of ``mean_indentation_over_mean_radius``: from the
    compaction markers ``out/compaction/chunk_*.json`` or, without them, from the
    ``compaction.json`` of the main run's folder ``main_run`` (a ``granjax shear`` folder).
    None when neither holds the field."""
    from granjax.analysis import mean_sem

    vals = []
    for f in sorted(Path(out).glob("compaction/chunk_*.json")):
        vals += [pk.get("mean_indentation_over_mean_radius")
                 for pk in json.loads(f.read_text()).get("packings", [])]
    source = "compaction markers"
    if not vals and main_run is not None and (Path(main_run) / "compaction.json").exists():
        vals = [pk.get("mean_indentation_over_mean_radius") for pk in runs.compaction_packings(
            json.loads((Path(main_run) / "compaction.json").read_text()))]
        source = "the main run's compaction.json"
    vals = [float(x) for x in vals if x is not None]
    if not vals:
        return None
    m, s = mean_sem(np.asarray(vals))
    return {"mean_indentation_over_mean_radius": m, "mean_indentation_over_mean_radius_sem": s,
            "packings": len(vals), "source": source}


def attach(out: str | os.PathLike, sections_root: str | os.PathLike = "results"
           ) -> Attached:
    """The committed files beside an analysis: the LAMMPS q/p comparison
    (``out/lammps_q_over_p.json``, else ``sections_root/reproduce/…``) and the variant
    tables of ``out`` (None where absent)."""
    out = Path(out)
    found = {}
    for f in (out / LAMMPS_FILE, Path(sections_root) / "reproduce" / LAMMPS_FILE):
        if f.exists():
            found["lammps"] = json.loads(f.read_text())
            break
    for name in VARIANT_FILES:
        f = out / f"{name}.json"
        if f.exists():
            found[name] = json.loads(f.read_text())
    return Attached(**found)


# -- summary.json ------------------------------------------------------------------------------

def friction_crossing(f9) -> dict | None:
    """Where Model II lies against the DEM over the sweep: μ values above, below and within
    :data:`RESOLVED` s.e., and whether the paper's statement (above at every μ except near
    its lowest, ≈ 0.1) holds."""
    if not f9:
        return None
    above, below, tie = [], [], []
    for m, d, se, p in zip(f9.friction, f9.dem, f9.dem_sem, f9.model2,
                           strict=True):
        z = abs(p - d) / se if _ok(se) and se > 0 else None
        (tie if z is not None and z < RESOLVED else above if p > d else below).append(m)
    near = [m for m in f9.friction
            if abs(m - paper.MODEL2_CROSSING_FRICTION) <= 0.05 + 1e-12]
    holds = bool(near) and all(m in above for m in f9.friction if m not in near) and all(
        m not in above for m in near)
    return {"above": above, "below": below, "within": tie, "near_paper_crossing": near,
            "paper_statement_holds": holds}


def lammps_comparison(lm: dict | None) -> dict | None:
    """granjax's critical-state q/p against LAMMPS's at granjax's I (LAMMPS's series
    interpolated linearly in log I, its s.e. the larger of the two bracketing runs')."""
    if not lm:
        return None
    g = lm["granjax"]
    runs = sorted(lm["lammps"], key=lambda r: r["inertial_number"])
    i = g["inertial_number"]
    xs = [math.log(r["inertial_number"]) for r in runs]
    if not xs[0] <= math.log(i) <= xs[-1]:
        k = 0 if math.log(i) < xs[0] else len(runs) - 1
        q, qs, how = runs[k]["q_over_p"], runs[k]["q_over_p_sem"], "nearest run"
    else:
        k = max(j for j in range(len(xs)) if xs[j] <= math.log(i))
        k = min(k, len(xs) - 2)
        w = (math.log(i) - xs[k]) / (xs[k + 1] - xs[k])
        q = (1 - w) * runs[k]["q_over_p"] + w * runs[k + 1]["q_over_p"]
        qs = max(runs[k]["q_over_p_sem"], runs[k + 1]["q_over_p_sem"])
        how = "interpolated in log I"
    d = g["q_over_p"] - q
    ds = math.hypot(g["q_over_p_sem"], qs)
    return {"inertial_number": i, "granjax": g["q_over_p"], "granjax_sem": g["q_over_p_sem"],
            "lammps": q, "lammps_sem": qs, "lammps_how": how, "difference": d,
            "difference_sem": ds, "lammps_inertial_numbers": [r["inertial_number"] for r in runs],
            "source": lm.get("source", "")}


def summary_extras(r) -> dict:
    """summary.json's keys from :func:`attach`'s files and the sweep: ``compaction_indentation``
    (and ``_sem``), ``q_over_p_lammps``, ``friction_crossing``, ``rattler_variants``,
    ``physics_variants``, ``deficit_variants`` (None where absent)."""
    comp = r.compaction or {}
    s = {"compaction_indentation": comp.get("mean_indentation_over_mean_radius"),
         "compaction_indentation_sem": comp.get("mean_indentation_over_mean_radius_sem"),
         "compaction_packings": comp.get("packings"),
         "q_over_p_lammps": lammps_comparison(r.attached.lammps),
         "friction_crossing": friction_crossing(r.sweep)}
    rv = r.attached.rattler_variants or {}
    s["rattler_variants"] = [{k: v.get(k) for k in ("variant", "rattler_fraction", "sem")}
                             for v in rv.get("variants", [])] or None
    pv = r.attached.physics_variants or {}
    s["physics_variants"] = [{k: v.get(k) for k in (
        "variant", "d_rattler_fraction", "d_rattler_fraction_sem", "d_mean_coordination",
        "d_mean_coordination_sem")} for v in pv.get("variants", [])] or None
    dv = r.attached.deficit_variants or {}
    s["deficit_variants"] = [{k: v.get(k) for k in ("variant", "small_deg", "large_deg")}
                             for v in dv.get("variants", [])] or None
    return s


# -- report rows and sections --------------------------------------------------------------------

def indentation_row(s: dict) -> tuple[str, str, str, str]:
    """The compaction row: the packings' mean indentation against the paper's target."""
    x, se = s.get("compaction_indentation"), s.get("compaction_indentation_sem")
    target = paper.COMPACTION_INDENTATION
    name = "compaction: mean contact indentation / mean radius"
    if not _ok(x):
        return (name, f"{target:g}", "—", "no compaction markers in this analysis (not run "
                "here, or the main run is an existing folder)")
    cell = f"{x:.3g}" + (f" ± {se:.1g}" if _ok(se) else "")
    return (name, f"{target:g}", cell,
            f"{x / target:.2f}× the paper's target (the geometric measure, over the "
            f"{s.get('compaction_packings') or ''} packings); `granjax shear --indentation "
            f"{target:g}` compacts to the pressure that reaches it")


def lammps_row(s: dict) -> tuple[str, str, str, str]:
    """The q/p row against LAMMPS at equal I."""
    c = s.get("q_over_p_lammps")
    name = "critical-state q/p, granjax against LAMMPS at equal I"
    if not c:
        return (name, "—", "—", f"no `{LAMMPS_FILE}`: not compared")
    z = abs(c["difference"]) / c["difference_sem"] if c["difference_sem"] > 0 else None
    verdict = (f"within {z:.1f} s.e." if z is not None and z < RESOLVED else
               f"{z:.1f} s.e. apart" if z is not None else "no s.e.")
    return (name, "—",
            f"{pm(c['granjax'], c['granjax_sem'])} against {pm(c['lammps'], c['lammps_sem'])}",
            f"I = {c['inertial_number']:.2g} (LAMMPS {c['lammps_how']} from its runs at I = "
            + ", ".join(f"{i:.2g}" for i in c["lammps_inertial_numbers"])
            + f"); difference {c['difference']:+.3f} ± {c['difference_sem']:.3f}, {verdict}; "
            "the two codes differ in damping, boundary contacts and strain schedule; "
            f"source: {c['source']}")


def crossing_sentence(s: dict) -> str:
    """Whether the paper's "Model II above the DEM except at μ ≈ 0.1" holds on the sweep."""
    c = s.get("friction_crossing")
    if not c:
        return "no friction sweep: the μ ≈ 0.1 crossing is not checked"

    def lst(x):
        return ", ".join(f"{v:g}" for v in x) if x else "none"

    head = ("the paper's statement holds" if c["paper_statement_holds"] else
            "the paper's statement does not hold")
    return (f"{head}: Model II above the DEM at μ = {lst(c['above'])}; below at "
            f"{lst(c['below'])}; within {RESOLVED:.0f} s.e. at {lst(c['within'])}")


def lowest_table(s: dict, r) -> list[str]:
    """Table 2 and the deficits at the main run and at the lowest-I run, side by side, with
    the change from one to the other in s.e. (the rows that move are the ones set by I)."""
    low = s.get("lowest_inertial") or {}
    lowa = r.lowest.to_json() if r.lowest else {}
    if not low or not low.get("distances"):
        return ["Table 2 and the deficits at the lowest I: the lowest-I run of the series is "
                "the main run or was not analysed for them."]
    sc = s["scale"]
    rows = [("n̄", paper.MEAN_COORDINATION, s["mean_coordination"],
             s.get("mean_coordination_sem"), low.get("mean_coordination"),
             lowa.get("mean_coordination_sem"), 3)]
    for k, n in (("model1", "I"), ("model2", "II"), ("model3", "III")):
        rows.append((f"Table 2: distance of Model {n}", paper.DISTANCES[k], s["distances"][k],
                     (s.get("distances_sem") or {}).get(k), low["distances"][k],
                     (lowa.get("distances_sem") or {}).get(k), 4))
    rows.append(("deficit, small (°)", paper.DEFICIT_SMALL_DEG, s["deficit_small_deg"],
                 s.get("deficit_small_deg_sem"), low.get("deficit_small_deg"),
                 lowa.get("deficit_small_deg_sem"), 1))
    rows.append(("deficit, large (°)", paper.DEFICIT_LARGE_DEG, s["deficit_large_deg"],
                 s.get("deficit_large_deg_sem"), low.get("deficit_large_deg"),
                 lowa.get("deficit_large_deg_sem"), 1))
    out = [f"| quantity | paper | main run (I = {sc['inertial_number']:.2g}) | lowest I "
           f"({low['inertial_number']:.2g}) | change | toward the paper? |",
           "|---|---|---|---|---|---|"]
    for name, ref, m, ms, lo, ls, d in rows:
        if not (_ok(m) and _ok(lo)):
            out.append(f"| {name} | {ref:g} | {pm(m, ms, d)} | {pm(lo, ls, d)} | — | — |")
            continue
        comb = math.hypot(ms or 0.0, ls or 0.0)
        z = (lo - m) / comb if comb > 0 else None
        moved = z is not None and abs(z) >= RESOLVED
        toward = abs(lo - ref) < abs(m - ref)
        out.append(f"| {name} | {ref:g} | {pm(m, ms, d)} | {pm(lo, ls, d)} | "
                   f"{lo - m:+.{d}f}" + (f" ({z:+.1f} s.e.)" if z is not None else "")
                   + f" | {('yes' if toward else 'no') if moved else 'unresolved'} |")
    order = " > ".join({"model1": "I", "model2": "II", "model3": "III"}[k] for k in sorted(
        low["distances"], key=low["distances"].get, reverse=True))
    out += ["", f"Table 2's order at the lowest I: {order}. A row whose change is resolved and "
            "toward the paper is one the inertial number explains at least in part."]
    return out


def _variant_rows(r) -> tuple[list[tuple], dict | None]:
    rv = (r.attached.rattler_variants or {}).get("variants") or []
    pv = r.attached.physics_variants or {}
    base = (pv.get("baseline") or {}) if pv else {}
    rows = []
    default = next((v for v in rv if v.get("default")), None)
    ref = default["rattler_fraction"] if default else None
    for v in rv:
        # paired difference from the default census where the file has it
        d = v.get("d_rattler_fraction",
                  v["rattler_fraction"] - ref if ref is not None else None)
        kind = ("census (reference)" if v.get("default") else
                "census (part of the reference)" if v.get("part_of_default") else "census")
        rows.append((kind, v["variant"], v["rattler_fraction"], v.get("sem"), d,
                     v.get("d_rattler_fraction_sem", v.get("sem")), None, None))
    for v in pv.get("variants", []) if pv else []:
        f = base.get("rattler_fraction")
        rows.append(("physics (superseded: " + v["superseded_by"] + ")"
                     if v.get("superseded_by") else "physics", v["variant"],
                     f + v["d_rattler_fraction"] if _ok(f) else None, None,
                     v["d_rattler_fraction"], v.get("d_rattler_fraction_sem"),
                     v.get("d_mean_coordination"), v.get("d_mean_coordination_sem")))
    return rows, (pv or None)


def variants_section(s: dict, r) -> list[str]:
    """The rattler gap by experiment: one table of the census and the physics variants, then
    which candidates are excluded (Δrattlers within :data:`RESOLVED` s.e. of 0, or less than a
    fifth of the gap to the paper's ≈ 11 %) and which remain."""
    rows, pv = _variant_rows(r)
    rv = r.attached.rattler_variants or {}
    if not rows:
        return ["Census variants: not run. Physics variants: not run "
                "(`experiments/census_variants.py DIR` writes the first; the second is "
                "`DIR/physics_variants.json`)."]
    run = rv.get("run") or (pv or {}).get("run")
    i = rv.get("inertial_number") or (pv or {}).get("inertial_number")
    lo = s.get("lowest_inertial") or {}
    base = (pv or {}).get("baseline") or {}
    measured = next((v["rattler_fraction"] for v in rv.get("variants", []) if v.get("default")),
                    base.get("rattler_fraction", lo.get("rattler_fraction")))
    gap = measured - paper.RATTLER_FRACTION if _ok(measured) else None
    out = [f"At the lowest-I run ({run or 'the I series'}, I = {fmt(i, 6) if i else '—'}): the "
           f"rattler fraction by this project's census is {pm(measured, None, 1, True)}, the "
           f"paper's ≈ {100 * paper.RATTLER_FRACTION:.0f} %"
           + (f" (gap {100 * gap:+.1f} points)" if gap is not None else "") + ". Census "
           "variants are recounts of the same snapshots (Δ against the default census, paired "
           "over the assemblies); physics variants are paired reruns of the same packings"
           + (f" ({pv.get('assemblies')} assemblies, increment {pv.get('increment'):g}, dt "
              f"{pv.get('dt_ratio'):g} t_c: I = {fmt(pv.get('inertial_number'), 6)})"
              if pv else "") + ".", "",
           "| kind | variant | rattler fraction | Δrattlers | Δn̄ | verdict |",
           "|---|---|---|---|---|---|"]
    excluded, remain = [], []
    for kind, name, f, fs, d, ds, dn, dns in rows:
        if kind.startswith("physics (superseded"):
            verdict = ("excluded: a time-step effect, gone at the smaller step of "
                       f"`{kind[len('physics (superseded: '):-1]}`")
            excluded.append(name)
            kind = "physics"
        elif kind != "census" and kind != "physics":
            verdict = "the census the report uses" if kind.endswith("(reference)") else (
                "a part of it, not a candidate")
        elif d is None or not _ok(d):
            verdict = "—"
        else:
            z = abs(d) / ds if _ok(ds) and ds > 0 else None
            small = gap is not None and abs(d) < 0.2 * abs(gap)
            closes = gap is not None and d * gap < 0 and abs(d) >= 0.5 * abs(gap)
            if z is not None and z < RESOLVED:
                verdict = f"excluded: within {z:.1f} s.e. of 0"
                excluded.append(name)
            elif small:
                verdict = (f"excluded: {100 * abs(d):.1f} points, under a fifth of the "
                           f"{100 * abs(gap):.1f}-point gap")
                excluded.append(name)
            elif closes:
                verdict = "remains: closes at least half the gap"
                remain.append(name)
            elif gap is not None and d * gap > 0:
                verdict = "excluded: resolved, but it widens the gap"
                excluded.append(name)
            else:
                verdict = "remains: resolved, part of the gap"
                remain.append(name)
        out.append(f"| {kind} | {name} | {pm(f, fs, 1, True)} | "
                   f"{pm(d, ds, 1, True) if _ok(d) else '—'} | "
                   f"{pm(dn, dns, 3) if _ok(dn) else '—'} | {verdict} |")
    out += ["", "Excluded: " + (", ".join(f"`{x}`" for x in excluded) or "none") + ". "
            "Remaining: " + (", ".join(f"`{x}`" for x in remain) or "none") + ". "
            "Nothing here is tuned to the paper: the report keeps its census and its physics; a "
            "candidate that remains is a difference of protocol the paper's text would have to "
            "state before it is adopted."]
    if not pv:
        out += ["", "Physics variants: not run."]
    if not rv:
        out += ["", "Census variants: not run."]
    return out


def deficit_variants_section(r) -> list[str]:
    """The deficit-angle variants (neighbour sets × n = 2 conventions), the default named."""
    dv = (r.attached.deficit_variants or {}).get("variants") or []
    if not dv:
        return ["Deficit-angle variants: not run (`experiments/census_variants.py DIR`)."]
    out = ["| variant | small (°) | large (°) | against the paper's "
           f"{paper.DEFICIT_SMALL_DEG:.0f}° / {paper.DEFICIT_LARGE_DEG:.0f}° |",
           "|---|---|---|---|"]
    for v in dv:
        out.append(f"| {v['variant']}{' (default)' if v.get('default') else ''} | "
                   f"{fmt(v['small_deg'], 1)} | {fmt(v['large_deg'], 1)} | "
                   f"{v['small_deg'] - paper.DEFICIT_SMALL_DEG:+.1f}° / "
                   f"{v['large_deg'] - paper.DEFICIT_LARGE_DEG:+.1f}° |")
    default = next((v for v in dv if v.get("default")), None)
    nearest = min(dv, key=lambda v: abs(v["small_deg"] - paper.DEFICIT_SMALL_DEG)
                  + abs(v["large_deg"] - paper.DEFICIT_LARGE_DEG))
    dd = (r.attached.deficit_variants or {}).get("default_reason", "")
    out += ["", (f"Default: `{default['variant']}`" + (f" ({dd})" if dd else "") + ". "
                 if default else "")
            + f"Nearest the paper's pair: `{nearest['variant']}`"
            + (" (the default)." if default is nearest else
               " (not the default: a variant is not chosen by its distance to the paper).")]
    return out
