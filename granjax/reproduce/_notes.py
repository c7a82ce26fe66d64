"""The prose of report.md: every sentence a function of the summary and the typed results
(:class:`~granjax.reproduce._records.Reproduction`).

Each verdict is a record of :func:`granjax.reproduce._verdicts.verdict` kept in the summary's
``verdicts`` (looked up here by its statistic's name) and phrased with its z: above or below
only at |z| >= :data:`RESOLVED`, otherwise "consistent with"; identities are labelled as
identities. The paper's values come from :mod:`granjax.paper`. Nothing here names a machine,
a person or the history of a build: the command, the scale and the costs only.
"""

from __future__ import annotations

import math

from granjax import paper
from granjax.reproduce._verdicts import RESOLVED, find, phrase, resolved, ztext

__all__ = ["RESOLVED"]

#: The estimators, named once for the report.
ESTIMATORS = (
    "Estimators: n̄ and l̄ are ratios of sums over every window snapshot of every assembly "
    "(so that l̄ = 2n̄/(n̄ − 2) holds as on each graph), H_l is that of the journals of all "
    "graphs pooled (Eq. Hl), the rattler fraction, q/p, porosity and deficits are means over "
    "assemblies, the peak and critical strains are found per assembly and averaged; the friction "
    "sweep's n̄ per μ and the speed–accuracy study's n̄ are means over assemblies (not ratios "
    "of sums), so they are compared only with themselves. Standard "
    "errors: std/√B for means over assemblies, the delete-a-group jackknife over assemblies "
    "(≤ 20 groups; `granjax.analysis.jackknife_sem`) for every other statistic, the I → 0 "
    "limits' inputs included; *limit* = x0 of x0 + a·I^b with b fixed by a model comparison "
    "(below), ± its statistical and exponent error, with the model-form systematic beside it. "
    "Verdicts: above or below only at |z| ≥ 2 combined s.e. (z quoted), otherwise "
    "consistent with; identities are labelled as such.")


def fmt(x, d: int = 3) -> str:
    """A number, or "—" for None/NaN."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{d}f}"


def _ok(x) -> bool:
    return x is not None and not (isinstance(x, float) and not math.isfinite(x))


def pm(m, s, digits: int = 3, pct: bool = False) -> str:
    """"m ± s" (per cent with ``pct``), "m" without s.e., "—" without m."""
    if not _ok(m):
        return "—"
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    if not _ok(s):
        return f"{k * m:.{digits}f}{unit}"
    return f"{k * m:.{digits}f} ± {k * s:.{digits}f}{unit}"


def versus(s: dict, name: str, digits: int = 3, pct: bool = False,
           what: str = "the paper's") -> str:
    """The phrase of the verdict record ``name`` of the summary: "0.119 below the paper's 3.23
    (z = −107)", or "consistent with the paper's 3.23 (z = +1.2)"."""
    rec = find(s, name)
    if rec is None:
        return f"{what} value: no verdict for {name} in this analysis"
    return phrase(rec, digits, pct, what)


def valence_identity(s: dict) -> str:
    """The reported l̄ against 2 n̄ / (n̄ − 2) of the reported n̄: an identity of the pooled
    sums (Euler's relation on each torus graph), labelled as one."""
    rec = find(s, "mean_valence")
    if rec is None or rec["value"] is None:
        return "l̄ = 2n̄/(n̄ − 2): not checkable here"
    d = rec["value"] - rec["reference"]
    if abs(d) <= 1e-9 * abs(rec["reference"]):
        return (f"= 2n̄/(n̄ − 2) of the reported n̄ ({rec['reference']:.4f}): an identity of "
                "the pooled sums (Euler's relation), not a test")
    return (f"2n̄/(n̄ − 2) of the reported n̄ is {rec['reference']:.4f} ({d:+.2g}: not one "
            "pooled sum; an identity on each graph)")


def peak_note(s: dict) -> str:
    """The peak strain's definition, its plateau and where the paper's value lies on it."""
    pl = s.get("peak_plateau")
    txt = "per assembly (maximum of its 11-point running mean of q/p), mean ± s.e."
    if not pl:
        return txt + "; no plateau in this analysis"
    w1, w2 = pl["within_1pct"], pl["within_2pct"]
    txt += (f"; the mean curve is within 1 % of its peak q/p over {100 * w1[0]:.1f}–"
            f"{100 * w1[1]:.1f} % strain and within 2 % over {100 * w2[0]:.1f}–"
            f"{100 * w2[1]:.1f} %")
    inside = w2[0] <= paper.PEAK_STRAIN <= w2[1]
    txt += (f", an interval that {'contains' if inside else 'does not contain'} the paper's "
            f"{100 * paper.PEAK_STRAIN:.0f} %")
    rec = find(s, "peak_strain")
    if rec is not None:
        txt += f"; the mean is {phrase(rec, 1, True)}"
    return txt


def critical_note(s: dict, r) -> str:
    """The critical strain's rule, how many assemblies settle, the mean-curve rule beside it,
    and the comparison with the paper's range."""
    f3 = r.stress
    lo, hi = paper.CRITICAL_STRAIN
    rng = f"{100 * lo:.0f}–{100 * hi:.0f} %"
    txt = ("per assembly: the later strain from which the running mean (0.02 of strain) of q/p "
           "(from its peak) and of the porosity stay within max(2 std, 5 % of the change) of "
           "their tail (≥ 20 %) means")
    if f3.critical_strain_settled is not None:
        txt += f"; {f3.critical_strain_settled} of {f3.assemblies} assemblies settle"
    c = s.get("critical_strain")
    rec = find(s, "critical_strain")
    if _ok(c) and rec is not None:
        txt += f"; {phrase(rec, 1, True)}"
    mc = f3.critical_strain_mean_curve
    if mc is None and not _ok(c):  # older analyses: the mean-curve rule's strain only
        mc = f3.critical_strain
    if _ok(mc):
        where = "inside" if lo <= mc <= hi else "outside"
        txt += (f"; the mean-curve rule (q/p within ±10 %, solid fraction within ±0.002 of the "
                f"16–25 % means): {100 * mc:.1f} % ({where} the paper's {rng}; one curve, no "
                "s.e.)")
    return txt


def entropy_gap_note(s: dict) -> str:
    """The gap Model I − measured H_l (its s.e. the measured H_l's statistical and systematic
    errors), phrased by its verdict, beside the paper's."""
    rec = find(s, "entropy_gap")
    if rec is None or rec["value"] is None:
        return ""
    g = rec["value"]
    pg = paper.entropy_gap()
    if not resolved(rec):
        what = "the journals are as disordered as Model I within the errors (gap unresolved)"
        same = False
    elif g > 0:
        what, same = "the journals are more ordered than Model I", pg > 0
    else:
        what, same = "the journals are less ordered than Model I", pg < 0
    errs = ("H_l's statistical and systematic errors" if s.get("journal_entropy_systematic")
            else "H_l's statistical error only")
    return (f"gap predicted − measured {g:+.3f} ({ztext(rec)}, {errs}): {what}, "
            f"{'as' if same else 'unlike'} in the paper ({pg:+.3f})")


def constraint_note(s: dict, name: str) -> str:
    """A journal mean against Eq. (avgli) or (avgMi) at the reported n̄: on a complete torus
    journal both hold by Euler's relation for any order of faces, so the row is labelled an
    identity (it checks the journal's bookkeeping, not the paper)."""
    rec = find(s, name)
    if rec is None or rec["value"] is None:
        return "not in this analysis"
    return (f"Eq. at the reported n̄: {rec['reference']:.4f}; "
            + phrase(rec, 4, what="it:").replace("it: ", ""))


def below_bound(s: dict, name: str, what: str) -> str:
    """A measured seed spread against the paper's bound, with the s.e. of a standard
    deviation (:func:`granjax.reproduce._verdicts.std_se`)."""
    rec = find(s, name)
    if rec is None or rec["value"] is None:
        return f"{what}: not in this analysis"
    x, b = rec["value"], rec["reference"]
    se = f" ± {100 * rec['se']:.2f}" if rec["se"] is not None else ""
    word = {"above the bound": "above", "below the bound": "below",
            "consistent with the bound": "consistent with"}.get(rec["words"], rec["words"])
    return (f"{what} {100 * x:.2f}{se} % (s.e. of a standard deviation, std/√(2(n − 1))); "
            f"{word} the paper's bound {100 * b:g} % ({x / b:.1f}× it, {ztext(rec)})")


def friction_cells(f9, s: dict) -> tuple[str, str]:
    """(granjax cell, note) of the n̄(μ) row: slopes, monotonicity and, per μ, Model II − DEM
    by its verdict (the pooled within-μ s.e.)."""
    from granjax.reproduce._verdicts import pooled_sweep_se

    if not f9:
        return "—", "no sweep"
    above, below, tie = [], [], []
    for m in f9.friction:
        rec = find(s, f"friction_sweep.mu={m:g}")
        w = rec["words"] if rec else "no value"
        (above if w == "above" else below if w == "below" else tie).append(m)
    falls = all(b < a for a, b in zip(f9.dem, f9.dem[1:], strict=False))
    cell = (f"DEM slope {f9.dem_slope:.3f}, Model II {f9.model2_slope:.3f} per unit μ; "
            f"DEM {'falls' if falls else 'does not fall'} monotonically")
    se, dof = pooled_sweep_se(f9.dem_sem, f9.assemblies_per_friction)

    def lst(x):
        return ", ".join(f"{v:g}" for v in x) if x else "none"

    note = (f"I = {f9.inertial_number:.2g}, {f9.assemblies_per_friction} assemblies per "
            f"μ; s.e. per μ pooled over the levels ({fmt(se, 4)}, {dof} dof; each level's own "
            f"has {f9.assemblies_per_friction - 1}); Model II above the DEM (z ≥ 2) at μ = "
            f"{lst(above)}; below at {lst(below)}; consistent at {lst(tie)}")
    return cell, note


def order_cells(s: dict) -> tuple[str, str]:
    """(granjax cell, note) of the Table 2 order row, each step by its verdict."""
    d = s["distances"]
    if any(not _ok(d.get(k)) for k in ("model1", "model2", "model3")):
        return "—", "a distance is missing"
    order = sorted(d, key=d.get, reverse=True)
    names = {"model1": "I", "model2": "II", "model3": "III"}
    steps, ok = [], True
    for label, a, b in (("I_minus_II", "model1", "model2"), ("II_minus_III", "model2", "model3")):
        rec = find(s, f"table2_order.{label}")
        ok = ok and rec is not None and rec["words"] == "above"
        steps.append(f"{names[a]} − {names[b]} = {d[a] - d[b]:+.4f}"
                     + (f" ({ztext(rec)})" if rec else ""))
    strict = d["model1"] > d["model2"] > d["model3"]
    head = ("reproduced, each step at z ≥ 2" if ok else
            "in the paper's order, a step unresolved" if strict else "NOT reproduced")
    return " > ".join(names[k] for k in order), head + ": " + "; ".join(steps)


def build_lines(s: dict, r, rec: dict) -> list[str]:
    """The command, the main run's origin and the wall time."""
    cmd = f"granjax reproduce --scale {r.scale_name}"
    ext = bool(rec.get("main_run"))
    if ext:
        cmd += " --main-run RUN"
    lines = [f"Made by `{cmd}`" + (
        " (the main run an existing shear folder, not rerun; the sweep and the I series run "
        "by the command; the main run's compute time is not in the wall time below)."
        if ext else " (every run made by the command).")]
    cost = rec.get("cost_particle_steps") or {}
    if cost:
        lines[-1] += (f" Cost: {sum(cost.values()):.2e} particle-steps, "
                      f"{s['wall_seconds']:.0f} s of wall time in "
                      f"{(r.wall_note or '').split(':')[0] or 'one call'}.")
    else:
        lines[-1] += f" Wall time {s['wall_seconds']:.0f} s."
    return lines


def limit_phrase(s: dict, name: str, pct: bool = False) -> str:
    """"x0 ± se (exponent b; model-form systematic …)" of a statistic's I → 0 limit."""
    lim = (s.get("limit") or {}).get(name)
    if not lim:
        return "no I → 0 limit in this analysis"
    k = 100.0 if pct else 1.0
    d = 1 if pct else 3
    unit = " %" if pct else ""
    return (f"{k * lim['x0']:.{d}f} ± {k * lim['se']:.{d}f}{unit} (b = {lim['exponent']:g}, "
            f"{lim['dof']} dof; model-form systematic {k * lim['model_systematic']:.{d}f})")


def limit_verdict(s: dict, name: str, pct: bool = False) -> str:
    """Whether the inertial number can account for the gap to the paper: the one rule of both
    reports, the verdict of the limit (total error: statistical, exponent and model form)
    against the paper's value."""
    rec = find(s, f"limit.{name}")
    if rec is None or rec["value"] is None:
        return ""
    k = 100.0 if pct else 1.0
    d = 1 if pct else 3
    unit = " points" if pct else ""
    gap = rec["value"] - rec["reference"]
    txt = (f"The I → 0 limit is {limit_phrase(s, name, pct)}, {k * gap:+.{d}f}{unit} from the "
           f"paper ({ztext(rec)} with every error in quadrature): ")
    if rec["z"] is None:
        return txt + "no error, no verdict."
    if resolved(rec):
        return txt + (f"the inertial number cannot account for all of the gap "
                      f"({k * abs(gap):.{d}f}{unit} remain at I → 0).")
    return txt + "consistent with the paper, so the inertial number can account for the gap."


def _gap_sentence(name: str, label: str, s: dict, low: dict | None, pct: bool = False) -> str:
    """How the gap to the paper moves from the main run to the lowest I, and whether the
    limit closes it (:func:`limit_verdict`)."""
    k = 100.0 if pct else 1.0
    d = 1 if pct else 3
    unit = " points" if pct else ""
    ours, se = s.get(name), s.get(name + "_sem")
    if not _ok(ours):
        return f"{label}: no value in this analysis."
    inertial = s["scale"]["inertial_number"]
    ref = find(s, name)["reference"]
    txt = (f"{label} {pm(ours, se, d, pct)} at I = {inertial:.2g} is "
           f"{versus(s, name, d, pct)}.")
    if low and _ok(low.get(name)) and low["inertial_number"] < inertial:
        g_main, g_low = ours - ref, low[name] - ref
        move = "narrows" if abs(g_low) < abs(g_main) else "widens"
        txt += (f" At the lowest I measured ({low['inertial_number']:.2g}) it is "
                f"{pm(low[name], low.get(name + '_sem'), d, pct)}: the gap {move} from "
                f"{k * g_main:+.{d}f} to {k * g_low:+.{d}f}{unit}.")
    lv = limit_verdict(s, name, pct)
    return txt + (" " + lv if lv else "")


def differences(s: dict, r, low: dict | None) -> list[str]:
    """The "where we differ" list."""
    out = [
        "- **n̄**: " + _gap_sentence("mean_coordination", "n̄", s, low),
        "- **Rattler fraction**: " + _gap_sentence("rattler_fraction", "the rattler fraction",
                                                   s, low, True),
    ]
    h, hs = s.get("journal_entropy"), s.get("journal_entropy_sem")
    if _ok(h):
        txt = (f"- **H_l**: {pm(h, hs)} (statistical) is {versus(s, 'journal_entropy')}; "
               f"{entropy_systematic_note(s)} {_notes_gap(s)}")
        if low and _ok(low.get("journal_entropy")):
            txt += (f" At the lowest I ({low['inertial_number']:.2g}): "
                    f"{pm(low['journal_entropy'], low.get('journal_entropy_sem'))}, "
                    f"{versus(s, 'lowest_inertial.journal_entropy')}.")
        lv = limit_verdict(s, "journal_entropy")
        out.append(txt + (" " + lv if lv else ""))
    d, ds = s["distances"], s.get("distances_sem") or {}
    cells = order_cells(s)
    txt = ("- **Table 2**: " + "; ".join(
        f"Model {n} {pm(d[k], ds.get(k), 4)}, {versus(s, 'distances.' + k, 4)}"
        for k, n in (("model1", "I"), ("model2", "II"), ("model3", "III")))
        + f"; order {cells[0]} ({cells[1]}). Model II has no n̄ input (its own n̄ is "
        f"{s['model2_mean_coordination']:.2f}); Models I and III are solved at the reported "
        "n̄, and Model III is the `" + s["model3_reading"] + "` reading.")
    if low and low.get("distances"):
        ld = low["distances"]
        txt += (f" At the lowest I ({low['inertial_number']:.2g}): " + " / ".join(
            fmt(ld[k], 4) for k in ("model1", "model2", "model3")) + ", order "
            + " > ".join({"model1": "I", "model2": "II", "model3": "III"}[k]
                         for k in sorted(ld, key=ld.get, reverse=True)) + ".")
    out.append(txt)
    df = r.deficits
    by = df.by_coordination or {}
    ns = sorted(int(n) for n in by if "small" in by[n])
    trend = ""
    if len(ns) >= 2:
        first, last = by[str(ns[0])]["small"], by[str(ns[-1])]["small"]
        trend = (f" The small particles' mean deficit {'falls' if last < first else 'rises'} "
                 f"from {first:.1f}° at n = {ns[0]} to {last:.1f}° at n = {ns[-1]}.")
    out.append(
        f"- **Deficit angles**: {pm(s['deficit_small_deg'], s['deficit_small_deg_sem'], 1)}° "
        f"(small), {versus(s, 'deficit_small_deg', 1)}, "  # noqa: E501
        f"and {pm(s['deficit_large_deg'], s['deficit_large_deg_sem'], 1)}° (large), "
        f"{versus(s, 'deficit_large_deg', 1)}; "  # noqa: E501
        "over every load-bearing particle, n = 2 included as 2π − 2θ (this project's "
        f"convention; the paper does not state one); over n ≥ 3 only: {df.small_n_ge_3:.1f}° "
        f"and {df.large_n_ge_3:.1f}°." + trend
        + (f" At the lowest I ({low['inertial_number']:.2g}): "
           f"{fmt(low['deficit_small_deg'], 1)}° and {fmt(low['deficit_large_deg'], 1)}°."
           if low and _ok(low.get("deficit_small_deg")) else ""))
    out.append(f"- **Peak strain**: {pm(s.get('peak_strain'), s.get('peak_strain_sem'), 1, True)}"
               f" against the paper's {100 * paper.PEAK_STRAIN:.0f} %: {peak_note(s)}.")
    out.append(f"- **Critical strain**: "
               f"{pm(s.get('critical_strain'), s.get('critical_strain_sem'), 1, True)}: "
               f"{critical_note(s, r)}.")
    f9 = r.sweep
    if f9:
        cell, note = friction_cells(f9, s)
        out.append(f"- **n̄(μ)**: {cell}; {note}. The paper: Model II above the DEM except at "
                   f"μ ≈ {paper.MODEL2_CROSSING_FRICTION}. The sweep carries its own I "
                   f"({f9.inertial_number:.2g}); Model II has none.")
    elif r.sweep_failed:
        out.append(f"- **n̄(μ)**: the friction sweep failed: {r.sweep_failed}")
    return out


def _notes_gap(s: dict) -> str:
    return entropy_gap_note(s) + "."


def entropy_systematic_note(s: dict) -> str:
    """H_l's systematic error (the terminus rule, the forced entries) where the summary has
    it, or the statement that it is not in this analysis."""
    h = s.get("journal_entropy_systematic")
    if not h:
        return ("its systematic error (terminus rule, forced entries) is not in this "
                "analysis;")
    return (f"systematic ± {h['total']:.3f} (terminus rule last-new − run-end "
            f"{h['terminus']:+.3f}, forced entries out − in {h['forced']:+.3f}, measured on "
            f"{h['source']}; in quadrature with the statistical error in H_l's verdicts);")


def scale_notes(s: dict, r, rec: dict, low: dict | None) -> list[str]:
    """What this scale is against the paper's, and what it costs in accuracy."""
    from granjax.reproduce._chain import RATE, plan
    from granjax.scales import SCALES

    sc = s["scale"]
    pp = plan(SCALES["paper"])
    cost_paper = sum(pp.cost().values())
    cost_here = sum((rec.get("cost_particle_steps") or {}).values())
    notes = [
        f"This report: scale `{r.scale_name}`, main run {sc['assemblies']} assemblies at "
        f"increment {sc['increment']:g} (I = {sc['inertial_number']:.2g}); the paper: "
        f"{paper.ASSEMBLIES} assemblies at {paper.INCREMENT:g} (granjax's I = "
        f"{pp.scene().inertial_number():.2g} there).", "",
        f"Cost: this plan is {cost_here:.2e} particle-steps (compaction included), the paper "
        f"scale {cost_paper:.2e} (≈ {cost_paper / RATE / 3600:.1f} h at {RATE:.0e} "
        "particle-steps/s; `granjax reproduce --scale paper` prints this estimate first and "
        "runs in resumable chunks).", "",
    ]
    if sc["assemblies"] < paper.ASSEMBLIES:
        notes.append(f"With {sc['assemblies']} assemblies instead of {paper.ASSEMBLIES} the "
                     "standard errors are about "
                     f"{(paper.ASSEMBLIES / sc['assemblies']) ** 0.5:.1f}× the paper scale's.")
    if low and low["inertial_number"] < sc["inertial_number"] and _ok(
            low.get("mean_coordination")):
        notes.append(
            f"What the main run's I costs, from the I series: at I = {low['inertial_number']:.2g}"
            f" ({low['assemblies']} assemblies) n̄ = {fmt(low['mean_coordination'])}, rattlers "
            f"{pm(low.get('rattler_fraction'), None, 1, True)}, H_l = "
            f"{fmt(low.get('journal_entropy'))}, against the main run's "
            f"{fmt(s['mean_coordination'])}, {pm(s['rattler_fraction'], None, 1, True)} and "
            f"{fmt(s['journal_entropy'])} at I = {sc['inertial_number']:.2g}.")
    lim = r.limit
    if lim and lim.assemblies:
        others = [b for b, i in zip(lim.assemblies, lim.inertial_number, strict=True)
                  if abs(i - sc["inertial_number"]) > 1e-9 * sc["inertial_number"]]
        if others:
            span = (f"{min(others)}" if min(others) == max(others)
                    else f"{min(others)}–{max(others)}")
            notes.append(f"The I series' other runs have {span} assemblies each.")
    for k, v in (r.limit_failed or {}).items():
        notes.append(f"- run `{k}` failed loudly and is left out of the fits: {v}")
    return notes


def limit_notes(s: dict, r, recs: dict) -> list[str]:
    """The I series table: per statistic the runs' values with their own s.e., the limit of
    :func:`granjax.analysis.limit_estimate` (the exponent's model comparison, its profile,
    the second functional form) and its verdict (``recs``: the
    :class:`~granjax.reproduce._records.LimitStatistic` per statistic)."""
    from granjax.analysis import LIMIT_EXPONENT_RANGE, LIMIT_EXPONENTS

    lim = r.limit
    if not lim:
        return ["No inertial-number series in this plan."]
    inertial = lim.inertial_number
    few = [f"{i:.2g}" for i, b in zip(inertial, lim.assemblies, strict=True) if b < 3]
    ln = [f"Runs at {len(inertial)} inertial numbers "
          f"({', '.join(f'{i:.2g}' for i in inertial)}; span {lim.span_decades:.1f} decades; "
          f"assemblies {', '.join(str(b) for b in lim.assemblies)}). Each statistic is fitted "
          "by x(I) = x0 + a·I^b with two free parameters (x0, a): b is fixed by a model "
          "comparison of b = " + " and b = ".join(f"{b:g}" for b in LIMIT_EXPONENTS)
          + " (the smaller χ², each with the same two parameters, so also the smaller AIC), "
          "leaving runs − 2 degrees of freedom; a free b with three parameters would leave "
          "one or none. Each run enters with its own jackknife s.e. (weights 1/s.e.²; the "
          "covariance then equals the jackknife variance of x0), scaled by √(χ²/dof) where "
          "that exceeds 1. The exponent's uncertainty: the largest shift of x0 as b runs over "
          f"χ²(b) ≤ χ²_min + 1 within [{LIMIT_EXPONENT_RANGE[0]:g}, "
          f"{LIMIT_EXPONENT_RANGE[1]:g}], added in quadrature. The model-form systematic: x0 "
          "of a second form x0/(1 + c·I^b) at the same b, the difference reported beside it "
          "and added in quadrature for the verdict."]
    if few:
        ln[-1] += (f" The runs at I = {', '.join(few)} have fewer than 3 assemblies: no "
                   "jackknife s.e. (it needs 3 groups), so every fit that uses them is "
                   "unweighted and its s.e. comes from the fit's residuals (runs − 2 dof), "
                   "not from the assemblies.")
    ln += ["", "| statistic (estimator) | x0 (I → 0) ± s.e. | b (χ² of b = "
           + ", ".join(f"{b:g}" for b in LIMIT_EXPONENTS) + ") | b interval | dof | "
           "statistical / exponent / model-form | verdict against the paper | "
           "data (I: value ± s.e.) |", "|---|---|---|---|---|---|---|---|"]
    for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
        e = recs.get(name)
        est = (s.get("limit") or {}).get(name)
        if not e:
            ln.append(f"| {name} | — (not in this analysis with the main run's estimator) "
                      "| | | | | | |")
            continue
        data = ", ".join(f"{i:.2g}: {fmt(m, 4)} ± {fmt(sd, 4)}" for i, m, sd in zip(
            inertial, e.mean or [], e.sem or [], strict=False))
        if not est:
            ln.append(f"| {name} ({e.estimator}) | — | | | | | | {data} |")
            continue
        rec = find(s, f"limit.{name}")
        chis = ", ".join(f"{v['chi2']:.2g}" for v in est["candidates"].values())
        bi = est["exponent_interval"]
        edge = (" (reaches the range's edge: b unconstrained there)"
                if bi[0] <= LIMIT_EXPONENT_RANGE[0] + 1e-9
                or bi[1] >= LIMIT_EXPONENT_RANGE[1] - 1e-9 else "")
        ln.append(f"| {name} ({e.estimator}) | {pm(est['x0'], est['se'], 4)} | "
                  f"{est['exponent']:g} ({chis}) | {bi[0]:.2f}–{bi[1]:.2f}{edge} | "
                  f"{est['dof']} | {est['stat_se']:.4f} / {est['exponent_se']:.4f} / "
                  f"{est['model_systematic']:.4f} | {phrase(rec, 4) if rec else '—'} | "
                  f"{data} |")
    return ln
