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
from granjax.reproduce._verdicts import find, phrase, resolved, verdict, ztext

#: The committed LAMMPS q/p comparison (a ``results/reproduce`` file, read from ``DIR`` first).
LAMMPS_FILE = "lammps_q_over_p.json"
#: The variant files of a reproduce folder.
VARIANT_FILES = ("rattler_variants", "deficit_variants", "physics_variants")
#: The journal systematics of ``experiments/journal_systematics.py`` (read from ``DIR`` first,
#: then ``sections_root/journal_systematics/summary.json``).
JOURNAL_SYSTEMATICS = "journal_systematics"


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
    for f in (out / f"{JOURNAL_SYSTEMATICS}.json",
              Path(sections_root) / JOURNAL_SYSTEMATICS / "summary.json"):
        if f.exists():
            found["journal_systematics"] = json.loads(f.read_text())
            break
    csv = out / "figures" / "fig4_journal.csv"
    if csv.exists():
        rows = [line.split(",") for line in csv.read_text().splitlines()]
        head = rows[0]
        if "seed_mean" in head:
            il, im, isd = head.index("l"), head.index("delta_m"), head.index("seed_mean")
            found["seed_means"] = {f"{r[il]},{r[im]}": float(r[isd]) for r in rows[1:]
                                   if len(r) == len(head) and r[isd]}
    return Attached(**found)


# -- summary.json ------------------------------------------------------------------------------

def friction_crossing(f9) -> dict | None:
    """Where Model II lies against the DEM over the sweep, each μ by its verdict
    (:func:`granjax.reproduce._verdicts.sweep_verdicts`, the pooled within-μ s.e.): μ values
    above, below and consistent, and whether the paper's statement (above at every μ except
    near its lowest, ≈ 0.1) holds, does not hold (a μ away from 0.1 resolved below, or μ ≈
    0.1 resolved above) or is unresolved at these errors (``paper_statement``)."""
    from granjax.reproduce._verdicts import sweep_verdicts

    if not f9:
        return None
    above, below, tie = [], [], []
    for m, rec in zip(f9.friction, sweep_verdicts(f9), strict=True):
        w = rec["words"]
        (above if w == "above" else below if w == "below" else tie).append(m)
    near = [m for m in f9.friction
            if abs(m - paper.MODEL2_CROSSING_FRICTION) <= 0.05 + 1e-12]
    far = [m for m in f9.friction if m not in near]
    holds = bool(near) and all(m in above for m in far) and all(m not in above for m in near)
    fails = any(m in below for m in far) or any(m in above for m in near)
    return {"above": above, "below": below, "within": tie, "near_paper_crossing": near,
            "paper_statement_holds": holds,
            "paper_statement": "holds" if holds else "does not hold" if fails else "unresolved"}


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

def indentation_rows(s: dict) -> list[tuple[str, str, str, str]]:
    """The compaction rows: the packings' mean indentation against the paper's target, read
    two ways (the whole overlap of a contact, and each disk's share of it, half the overlap):
    the paper's "contact indentation" does not say which."""
    x, se = s.get("compaction_indentation"), s.get("compaction_indentation_sem")
    target = paper.COMPACTION_INDENTATION
    name = "compaction: mean contact indentation / mean radius"
    if not _ok(x):
        return [(name, f"{target:g}", "—", "no compaction markers in this analysis (not run "
                 "here, or the main run is an existing folder)")]
    out = []
    for key, label, k in (("whole_overlap", "read as the whole overlap", 1.0),
                          ("per_disk", "read as each disk's share (half the overlap)", 0.5)):
        rec = find(s, f"compaction_indentation.{key}")
        cell = f"{k * x:.3g}" + (f" ± {k * se:.1g}" if _ok(se) else "")
        out.append((f"{name}, {label}", f"{target:g}", cell,
                    f"{k * x / target:.2f}× the paper's target, "
                    + (phrase(rec, 6) if rec else "no verdict")
                    + f" (over the {s.get('compaction_packings') or ''} packings); one reading "
                    "of the paper's words each, neither a finding alone"))
    return out


def lammps_row(s: dict) -> tuple[str, str, str, str]:
    """The q/p row against LAMMPS at equal I."""
    c = s.get("q_over_p_lammps")
    name = "critical-state q/p, granjax against LAMMPS at equal I"
    rec = find(s, "q_over_p_lammps")
    if not c or rec is None:
        return (name, "—", "—", f"no `{LAMMPS_FILE}`: not compared")
    return (name, "—",
            f"{pm(c['granjax'], c['granjax_sem'])} against {pm(c['lammps'], c['lammps_sem'])}",
            f"I = {c['inertial_number']:.2g} (LAMMPS {c['lammps_how']} from its runs at I = "
            + ", ".join(f"{i:.2g}" for i in c["lammps_inertial_numbers"])
            + f"); difference {c['difference']:+.3f} ± {c['difference_sem']:.3f}: granjax "
            + phrase(rec, 3, what="LAMMPS's")
            + "; granjax's q/p here is that of the comparison's own run (source below), not "
            "this report's main run; the two codes differ in damping, boundary contacts and "
            f"strain schedule; source: {c['source']}")


def crossing_sentence(s: dict) -> str:
    """Whether the paper's "Model II above the DEM except at μ ≈ 0.1" holds on the sweep."""
    c = s.get("friction_crossing")
    if not c:
        return "no friction sweep: the μ ≈ 0.1 crossing is not checked"

    def lst(x):
        return ", ".join(f"{v:g}" for v in x) if x else "none"

    state = c.get("paper_statement") or ("holds" if c["paper_statement_holds"] else
                                         "does not hold")
    head = {"holds": "the paper's statement holds",
            "does not hold": "the paper's statement does not hold",
            "unresolved": "the paper's statement is neither confirmed nor contradicted at "
                          "these errors"}[state]
    return (f"{head}: Model II above the DEM (z ≥ {RESOLVED:g}, pooled within-μ s.e.) at μ = "
            f"{lst(c['above'])}; below at {lst(c['below'])}; consistent at {lst(c['within'])}")


# -- H_l's systematic, the seed-spread floor -------------------------------------------------

def entropy_systematic(r) -> dict | None:
    """H_l's systematic error from the journal systematics file (``journal_systematics``):
    the shift of pooled H_l under the other terminus rule (last-new − run-end) and with the
    closing rule's forced entries left out (out − in), on the same graphs, and their
    quadrature sum ``total``; None where the file is absent."""
    js = r.attached.journal_systematics
    if not js:
        return None
    t, f = js["terminus_shift"], js["forced_shift"]
    return {"terminus": t, "forced": f, "total": math.hypot(t, f), "graphs": js["graphs"],
            "source": js["source"], "forced_fraction": js.get("forced_fraction")}


def seed_persistence(r) -> dict | None:
    """``seed_delta_m_persistence`` from the journal systematics file: the fraction of
    five-sided faces that keep their ΔM between two seeds of one graph, its s.e. over the seed
    pairs, and the fraction random re-drawing predicts; None where the file is absent."""
    js = r.attached.journal_systematics
    if not js:
        return None
    sd = js["seed_study"]
    p = sd["persistence_l5"]
    return {"kept": p["kept"], "kept_sem": p["kept_sem"], "random_redraw": p["random_redraw"],
            "pairs": p["pairs"], "all_faces_kept": sd["persistence_all"]["kept"],
            "all_faces_random_redraw": sd["persistence_all"]["random_redraw"],
            "restricted_default_face": sd["restricted"]["default_face"]["largest"],
            "restricted_default_face_seeds": sd["restricted"]["default_face"]["seeds"],
            "restricted_one_ring": sd["restricted"]["one_ring"]["largest"],
            "restricted_two_rings": sd["restricted"]["two_rings"]["largest"],
            "source": f"one graph of {js['source']}"}


def seed_spread_floor(s: dict, r) -> dict | None:
    """The seed spread of P_5,ΔM that a journal re-drawing each five-sided face's ΔM at random
    for every seed would give: per ΔM, √((1 − q)/(n₅ q)) (binomial), with q the seed study's
    mean P_5,ΔM over its P_5 and n₅ = P_5 × L five-sided faces, L ≈ V (n̄/2 − 1) real faces
    of a torus graph of V = disks × (1 − rattler fraction) load-bearing particles (the main
    run's n̄ and rattler fraction: an estimate for the one graph of the study). None without
    the seed means (``figures/fig4_journal.csv``)."""
    sm = r.attached.seed_means
    spread = (r.journals.seed_study or {}).get("l5_relative_std_of_probabilities") or []
    nb, rf = s.get("mean_coordination"), s.get("rattler_fraction")
    if not sm or not (_ok(nb) and _ok(rf)):
        return None
    p = [sm.get(f"5,{m}") for m in range(1, 5)]
    if any(x is None or x <= 0 for x in p):
        return None
    p5 = sum(p)
    faces = r.scale.disks * (1 - rf) * (nb / 2 - 1)
    floor = [math.sqrt((1 - x / p5) / (faces * x)) for x in p]
    k = max(range(len(spread)), key=lambda j: spread[j] or 0.0) if spread else None
    return {"per_delta_m": floor, "faces": faces, "five_sided_faces": faces * p5,
            "measured": spread or None, "largest_at_delta_m": None if k is None else k + 1,
            "floor_at_largest": None if k is None else floor[k]}


def floor_sentence(s: dict) -> str:
    """The measured P_5,ΔM seed spread beside the random-redraw floor."""
    f = s.get("seed_spread_random_floor")
    if not f or f.get("floor_at_largest") is None:
        return "the random-redraw floor is not in this analysis"
    m = max(x for x in f["measured"] if x is not None)
    return (f"a journal that re-draws each five-sided face's ΔM at random for every seed "
            f"would spread by √((1 − q)/(n₅ q)) = {100 * f['floor_at_largest']:.1f} % at ΔM = "
            f"{f['largest_at_delta_m']} (n₅ ≈ {f['five_sided_faces']:.0f}; "
            + ", ".join(f"{100 * x:.1f}" for x in f["per_delta_m"])
            + f" % for ΔM = 1 … 4): ours, {100 * m:.1f} %, is {m / f['floor_at_largest']:.2f}× "
            f"that floor; the paper's < {100 * paper.SEED_SPREAD_P5:.0f} % needs most faces to "
            "keep their ΔM across seeds. " + persistence_sentence(s))


def persistence_sentence(s: dict) -> str:
    """What the seed experiment on one committed graph says about the two readings."""
    p = s.get("seed_delta_m_persistence")
    if not p:
        return "Whether faces keep their ΔM across seeds is not measured in this analysis."
    rec = find(s, "seed_delta_m_persistence")
    more = rec is not None and resolved(rec) and rec["z"] > 0
    how = ("slightly more often than random re-drawing would" if more else
           "no more often than random re-drawing would")
    txt = (f"Measured on {p['source']}: {100 * p['kept']:.1f} ± {100 * p['kept_sem']:.1f} % "
           f"of the five-sided faces keep their ΔM between two seeds, against "
           f"{100 * p['random_redraw']:.1f} % by random re-drawing ({ztext(rec)}): they keep it "
           f"{how}, far from most faces, so our spiral is at the random-redraw floor and the "
           "paper's < 9 % fits a reading in which most faces keep their ΔM (local seeds, or "
           "another normalisation), not ours.")
    dr = find(s, "seed_spread_p5_default_face_seeds")
    if dr and dr["value"] is not None:
        txt += (f" Seeds restricted to the default face's {p['restricted_default_face_seeds']} "
                f"vertices: {100 * dr['value']:.1f} %, {phrase(dr, 1, True)}; within one and "
                f"two rings of it: {100 * p['restricted_one_ring']:.1f} % and "
                f"{100 * p['restricted_two_rings']:.1f} %.")
    return txt


# -- verdicts of the tables below -------------------------------------------------------------

def table_verdicts(s: dict, r) -> list[dict]:
    """The verdicts of :func:`lowest_table` (``lowest_change.<row>``: lowest-I − main run
    against 0) and of :func:`variants_section` (``variant.<name>``: Δrattlers against 0)."""
    out = []
    for name, _ref, m, ms, lo, ls, _d in _lowest_rows(s, r):
        if _ok(m) and _ok(lo):
            comb = math.hypot(ms or 0.0, ls or 0.0) or None
            out.append(verdict(f"lowest_change.{name}", lo - m, comb, 0.0))
    rows, _pv = _variant_rows(r)
    for kind, name, _f, _fs, d, ds, _dn, _dns in rows:
        if kind in ("census", "physics") and _ok(d):
            out.append(verdict(f"variant.{name}", d, ds if _ok(ds) and ds > 0 else None, 0.0))
    return out


def _lowest_rows(s: dict, r) -> list[tuple]:
    """(name, paper, main, main s.e., lowest, lowest s.e., digits) of :func:`lowest_table`;
    empty when the lowest-I run was not analysed for them."""
    low = s.get("lowest_inertial") or {}
    lowa = r.lowest.to_json() if r.lowest else {}
    if not low or not low.get("distances"):
        return []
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
    return rows


def lowest_table(s: dict, r) -> list[str]:
    """Table 2 and the deficits at the main run and at the lowest-I run, side by side, with
    the change from one to the other by its verdict (the rows that move are the ones set by
    I)."""
    rows = _lowest_rows(s, r)
    low = s.get("lowest_inertial") or {}
    if not rows:
        return ["Table 2 and the deficits at the lowest I: the lowest-I run of the series is "
                "the main run or was not analysed for them."]
    sc = s["scale"]
    out = [f"| quantity | paper | main run (I = {sc['inertial_number']:.2g}) | lowest I "
           f"({low['inertial_number']:.2g}) | change | toward the paper? |",
           "|---|---|---|---|---|---|"]
    for name, ref, m, ms, lo, ls, d in rows:
        rec = find(s, f"lowest_change.{name}")
        if not (_ok(m) and _ok(lo)) or rec is None:
            out.append(f"| {name} | {ref:g} | {pm(m, ms, d)} | {pm(lo, ls, d)} | — | — |")
            continue
        toward = abs(lo - ref) < abs(m - ref)
        out.append(f"| {name} | {ref:g} | {pm(m, ms, d)} | {pm(lo, ls, d)} | "
                   f"{lo - m:+.{d}f} ({ztext(rec)}) | "
                   f"{('yes' if toward else 'no') if resolved(rec) else 'unresolved'} |")
    order = " > ".join({"model1": "I", "model2": "II", "model3": "III"}[k] for k in sorted(
        low["distances"], key=low["distances"].get, reverse=True))
    out += ["", f"Table 2's order at the lowest I: {order}. A row whose change is resolved "
            f"(|z| ≥ {RESOLVED:g}) and toward the paper is one the inertial number explains at "
            "least in part."]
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
            word = ("excluded: a time-step effect, gone at the smaller step of "
                       f"`{kind[len('physics (superseded: '):-1]}`")
            excluded.append(name)
            kind = "physics"
        elif kind != "census" and kind != "physics":
            word = "the census the report uses" if kind.endswith("(reference)") else (
                "a part of it, not a candidate")
        elif d is None or not _ok(d):
            word = "—"
        else:
            rec = find(s, f"variant.{name}")
            small = gap is not None and abs(d) < 0.2 * abs(gap)
            closes = gap is not None and d * gap < 0 and abs(d) >= 0.5 * abs(gap)
            if rec is not None and rec["z"] is not None and not resolved(rec):
                word = f"excluded: consistent with 0 ({ztext(rec)})"
                excluded.append(name)
            elif small:
                word = (f"excluded: {100 * abs(d):.1f} points, under a fifth of the "
                           f"{100 * abs(gap):.1f}-point gap")
                excluded.append(name)
            elif closes:
                word = "remains: closes at least half the gap"
                remain.append(name)
            elif gap is not None and d * gap > 0:
                word = "excluded: resolved, but it widens the gap"
                excluded.append(name)
            else:
                word = "remains: resolved, part of the gap"
                remain.append(name)
        vi = next((v.get("inertial_number") for v in (pv or {}).get("variants", [])
                   if v["variant"] == name), None)
        pi = (pv or {}).get("inertial_number")
        if _ok(vi) and _ok(pi) and abs(vi / pi - 1) > 0.01:
            name = (f"{name} (ran at I = {vi:.2g}, not the baseline's {pi:.2g}: part of its Δ "
                    "is the I shift)")
        out.append(f"| {kind} | {name} | {pm(f, fs, 1, True)} | "
                   f"{pm(d, ds, 1, True) if _ok(d) else '—'} | "
                   f"{pm(dn, dns, 3) if _ok(dn) else '—'} | {word} |")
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
