"""The prose of report.md: every sentence a function of the summary and the typed results
(:class:`~granjax.reproduce._records.Reproduction`).

Each statement is phrased from the sign and the size of a computed difference and quotes its
standard error (a difference within :data:`RESOLVED` standard errors is called unresolved);
the paper's values come from :mod:`granjax.paper`. Nothing here names a machine, a person or
the history of a build: the command, the scale and the costs only.
"""

from __future__ import annotations

import math

from granjax import paper
from granjax.reproduce._records import limit_record

#: Differences smaller than this many standard errors are reported as unresolved.
RESOLVED = 2.0

#: The estimators, named once for the report.
ESTIMATORS = (
    "Estimators: n̄ and l̄ are ratios of sums over every window snapshot of every assembly "
    "(so that l̄ = 2n̄/(n̄ − 2) holds as on each graph), H_l is that of the journals of all "
    "graphs pooled (Eq. Hl), the rattler fraction, q/p, porosity and deficits are means over "
    "assemblies, the peak and critical strains are found per assembly and averaged. Standard "
    "errors: std/√B for means over assemblies, the delete-a-group jackknife over assemblies "
    "(≤ 20 groups; `granjax.analysis.jackknife_sem`) for every other statistic, the I → 0 "
    "limits included; *limit* = x0 of x0 + a·I^b fitted over the I series (below), shown with "
    "its range over the fit ranges and the lowest I measured directly.")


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


def _sig(d: float, se) -> float | None:
    return abs(d) / se if _ok(se) and se > 0 else None


def versus(ours, sem, ref, digits: int = 3, pct: bool = False, what: str = "the paper's") -> str:
    """"0.119 below the paper's 3.23 (107 s.e.)", or "within 1.2 s.e. of …"."""
    if not _ok(ours) or ref is None:
        return f"{what} {ref}: no value here"
    k = 100.0 if pct else 1.0
    unit = " points" if pct else ""
    d = ours - ref
    z = _sig(d, sem)
    r = f"{k * ref:g}{' %' if pct else ''}"
    if z is not None and z < RESOLVED:
        return f"within {z:.1f} s.e. of {what} {r}"
    side = "above" if d > 0 else "below"
    tail = f" ({z:.0f} s.e.)" if z is not None else ""
    return f"{k * abs(d):.{digits}f}{unit} {side} {what} {r}{tail}"


def valence_identity(nb, lb) -> str:
    """Whether the reported l̄ equals 2 n̄ / (n̄ − 2) of the reported n̄."""
    if not (_ok(nb) and _ok(lb)) or nb <= 2:
        return "l̄ = 2n̄/(n̄ − 2): not checkable here"
    pred = paper.mean_valence_of(nb)
    d = lb - pred
    if abs(d) <= 1e-9 * abs(pred):
        return f"= 2n̄/(n̄ − 2) of the reported n̄ ({pred:.4f}; pooled sums)"
    return f"2n̄/(n̄ − 2) of the reported n̄ is {pred:.4f} ({d:+.2g}: not one pooled sum)"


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
    txt += (f", which {'holds' if inside else 'does not hold'} the paper's "
            f"{100 * paper.PEAK_STRAIN:.0f} %")
    return txt


def _range_side(x, lo, hi) -> str:
    if x < lo:
        return "below"
    if x > hi:
        return "above"
    return "within"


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
    if _ok(c):
        txt += f"; {_range_side(c, lo, hi)} the paper's {rng}"
    mc = f3.critical_strain_mean_curve
    if mc is None and not _ok(c):  # older analyses: the mean-curve rule's strain only
        mc = f3.critical_strain
    if _ok(mc):
        txt += (f"; the mean-curve rule (q/p within ±10 %, solid fraction within ±0.002 of the "
                f"16–25 % means): {100 * mc:.1f} %, {_range_side(mc, lo, hi)} it")
    return txt


def entropy_gap_note(s: dict) -> str:
    """The gap Model I − measured H_l, phrased by its sign, beside the paper's."""
    g = (s["model1_entropy"] - s["journal_entropy"]) if _ok(s.get("journal_entropy")) else None
    if g is None:
        return ""
    pg = paper.entropy_gap()
    z = _sig(g, s.get("journal_entropy_sem"))
    if z is not None and z < RESOLVED:
        what = "the journals are as disordered as Model I (gap unresolved)"
    elif g > 0:
        what = "the journals are more ordered than Model I"
    else:
        what = "the journals are less ordered than Model I"
    same = (g > 0) == (pg > 0) and not (z is not None and z < RESOLVED)
    return (f"gap predicted − measured {g:+.3f}{f' ({z:.0f} s.e.)' if z is not None else ''}: "
            f"{what}, {'as' if same else 'unlike'} in the paper ({pg:+.3f})")


def constraint_note(value, sem, target) -> str:
    """A journal mean against its constraint at the reported n̄."""
    if not _ok(value) or target is None:
        return "not in this analysis"
    return f"constraint at the reported n̄: {target:.4f}; " + versus(
        value, sem, target, 4, what="it:").replace("it: ", "")


def below_bound(x, bound: float, what: str) -> str:
    """Whether a measured spread stays below the paper's bound."""
    if not _ok(x):
        return f"{what}: not in this analysis"
    return (f"{what}; {'below' if x < bound else 'above'} the paper's bound "
            f"({x / bound:.1f}× it)")


def friction_cells(f9) -> tuple[str, str]:
    """(granjax cell, note) of the n̄(μ) row: slopes, monotonicity and where Model II lies
    above the DEM."""
    if not f9:
        return "—", "no sweep"
    mu, dem, sem, m2 = f9.friction, f9.dem, f9.dem_sem, f9.model2
    above, below, tie = [], [], []
    for m, d, se, p in zip(mu, dem, sem, m2, strict=True):
        z = _sig(p - d, se)
        (tie if z is not None and z < RESOLVED else above if p > d else below).append(m)
    falls = all(b < a for a, b in zip(dem, dem[1:], strict=False))
    cell = (f"DEM slope {f9.dem_slope:.3f}, Model II {f9.model2_slope:.3f} per unit μ; "
            f"DEM {'falls' if falls else 'does not fall'} monotonically")

    def lst(x):
        return ", ".join(f"{v:g}" for v in x) if x else "none"

    note = (f"I = {f9.inertial_number:.2g}, {f9.assemblies_per_friction} assemblies per "
            f"μ; Model II above the DEM at μ = {lst(above)}; below at {lst(below)}; within "
            f"{RESOLVED:.0f} s.e. at {lst(tie)}")
    return cell, note


def order_cells(s: dict) -> tuple[str, str]:
    """(granjax cell, note) of the Table 2 order row, each step with its s.e."""
    d = s["distances"]
    se = s.get("distances_sem") or {}
    if any(not _ok(d.get(k)) for k in ("model1", "model2", "model3")):
        return "—", "a distance is missing"
    order = sorted(d, key=d.get, reverse=True)
    names = {"model1": "I", "model2": "II", "model3": "III"}
    steps = []
    for a, b in (("model1", "model2"), ("model2", "model3")):
        diff = d[a] - d[b]
        comb = math.hypot(se.get(a) or 0.0, se.get(b) or 0.0)
        z = diff / comb if comb > 0 else None
        steps.append(f"{names[a]} − {names[b]} = {diff:+.4f}"
                     + (f" ({z:+.0f} s.e.)" if z is not None else ""))
    ok = d["model1"] > d["model2"] > d["model3"]
    return (" > ".join(names[k] for k in order),
            ("reproduced" if ok else "NOT reproduced") + ": " + "; ".join(steps))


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


def _gap_sentence(name: str, label: str, s: dict, r, low: dict | None, ref: float,
                  pct: bool = False) -> str:
    """How the gap to the paper moves from the main run to the lowest I and the limit, and
    whether the limit closes it."""
    k = 100.0 if pct else 1.0
    d = 1 if pct else 3
    unit = " points" if pct else ""
    ours, se = s.get(name), s.get(name + "_sem")
    if not _ok(ours):
        return f"{label}: no value in this analysis."
    inertial = s["scale"]["inertial_number"]
    txt = (f"{label} {pm(ours, se, d, pct)} at I = {inertial:.2g} is "
           f"{versus(ours, se, ref, d, pct)}.")
    if low and _ok(low.get(name)) and low["inertial_number"] < inertial:
        g_main, g_low = ours - ref, low[name] - ref
        move = "narrows" if abs(g_low) < abs(g_main) else "widens"
        txt += (f" At the lowest I measured ({low['inertial_number']:.2g}) it is "
                f"{pm(low[name], low.get(name + '_sem'), d, pct)}: the gap {move} from "
                f"{k * g_main:+.{d}f} to {k * g_low:+.{d}f}{unit}.")
    x0 = s.get(name + "_limit")
    rec = limit_record(r, name)
    sp = (rec.spread if rec else None) or {}
    if _ok(x0):
        err = math.hypot(s.get(name + "_limit_sem") or 0.0, 0.5 * (sp.get("spread") or 0.0))
        gap = x0 - ref
        txt += (f" The I → 0 fit gives {k * x0:.{d}f}"
                + (f" ({k * sp['lo']:.{d}f}–{k * sp['hi']:.{d}f} over the fit ranges)"
                   if sp.get("x0") else "") + f", {k * gap:+.{d}f}{unit} from the paper: ")
        if err > 0 and abs(gap) <= RESOLVED * err:
            txt += ("within the extrapolation's uncertainty, so the inertial number can "
                    "account for the gap.")
        else:
            txt += ("outside the extrapolation's uncertainty, so the inertial number does "
                    f"not account for all of it ({k * abs(gap):.{d}f}{unit} remain).")
    return txt


def differences(s: dict, r, low: dict | None) -> list[str]:
    """The "where we differ" list."""
    out = [
        "- **n̄**: " + _gap_sentence("mean_coordination", "n̄", s, r, low,
                                    paper.MEAN_COORDINATION),
        "- **Rattler fraction**: " + _gap_sentence("rattler_fraction", "the rattler fraction",
                                                   s, r, low, paper.RATTLER_FRACTION, True),
    ]
    h, hs = s.get("journal_entropy"), s.get("journal_entropy_sem")
    if _ok(h):
        txt = (f"- **H_l**: {pm(h, hs)} is {versus(h, hs, paper.JOURNAL_ENTROPY)}; "
               f"{_notes_gap(s)}")
        if low and _ok(low.get("journal_entropy")):
            txt += (f" At the lowest I ({low['inertial_number']:.2g}): "
                    f"{pm(low['journal_entropy'], low.get('journal_entropy_sem'))}, "
                    f"{versus(low['journal_entropy'], low.get('journal_entropy_sem'), paper.JOURNAL_ENTROPY)}.")  # noqa: E501
        out.append(txt)
    d, ds = s["distances"], s.get("distances_sem") or {}
    cells = order_cells(s)
    txt = ("- **Table 2**: " + "; ".join(
        f"Model {n} {pm(d[k], ds.get(k), 4)}, {versus(d[k], ds.get(k), paper.DISTANCES[k], 4)}"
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
        f"(small), {versus(s['deficit_small_deg'], s['deficit_small_deg_sem'], paper.DEFICIT_SMALL_DEG, 1)}, "  # noqa: E501
        f"and {pm(s['deficit_large_deg'], s['deficit_large_deg_sem'], 1)}° (large), "
        f"{versus(s['deficit_large_deg'], s['deficit_large_deg_sem'], paper.DEFICIT_LARGE_DEG, 1)}; "  # noqa: E501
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
        cell, note = friction_cells(f9)
        out.append(f"- **n̄(μ)**: {cell}; {note}. The paper: Model II above the DEM except at "
                   f"μ ≈ {paper.MODEL2_CROSSING_FRICTION}. The sweep carries its own I "
                   f"({f9.inertial_number:.2g}); Model II has none.")
    elif r.sweep_failed:
        out.append(f"- **n̄(μ)**: the friction sweep failed: {r.sweep_failed}")
    return out


def _notes_gap(s: dict) -> str:
    return entropy_gap_note(s) + "."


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
    """The I series table: per statistic the fit, its range over fit ranges and the data
    (``recs``: the :class:`~granjax.reproduce._records.LimitStatistic` per statistic)."""
    lim = r.limit
    if not lim:
        return ["No inertial-number series in this plan."]
    inertial = lim.inertial_number
    ln = [f"Runs at {len(inertial)} inertial numbers "
          f"({', '.join(f'{i:.2g}' for i in inertial)}; span {lim.span_decades:.1f} decades; "
          f"assemblies {', '.join(str(b) for b in lim.assemblies)}), each statistic fitted "
          "by least squares of x(I) = x0 + a·I^b weighted by 1/s.e.², b in [0.1, 3]; x0 ± its "
          "jackknife s.e. over the assemblies of every run; *over fit ranges*: x0 refitted on "
          "every range of ≥ 3 contiguous runs.", "",
          "| statistic (estimator) | x0 (I → 0) | x0 over fit ranges | a | b | rms residual | "
          "data (I: value ± s.e.) |", "|---|---|---|---|---|---|---|"]
    for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
        e = recs.get(name)
        if not e:
            ln.append(f"| {name} | — (not in this analysis with the main run's estimator) "
                      "| | | | | |")
            continue
        data = ", ".join(f"{i:.2g}: {fmt(m, 4)} ± {fmt(sd, 4)}" for i, m, sd in zip(
            inertial, e.mean or [], e.sem or [], strict=False))
        fitd = e.fit
        sp = e.spread
        sp_txt = (f"{sp['lo']:.4f}–{sp['hi']:.4f} ({len(sp['x0'])} ranges)"
                  if sp and sp.get("x0") else "—")
        if fitd:
            ln.append(f"| {name} ({e.estimator}) | {pm(fitd['x0'], fitd['x0_sem'], 4)} | "
                      f"{sp_txt} | {fitd['a']:.3g} | {fitd['b']:.2f} | {fitd['residual']:.2g} "
                      f"| {data} |")
        else:
            ln.append(f"| {name} ({e.estimator}) | — ({e.error}) | {sp_txt} | | | | "
                      f"{data} |")
    refs = {"mean_coordination": paper.MEAN_COORDINATION,
            "rattler_fraction": paper.RATTLER_FRACTION, "journal_entropy": paper.JOURNAL_ENTROPY}
    cross = []
    for name, ref in refs.items():
        fitd = recs[name].fit if recs.get(name) else None
        if not fitd or fitd["a"] == 0:
            continue
        ratio = (ref - fitd["x0"]) / fitd["a"]
        if ratio > 0:
            cross.append(f"{name} reaches the paper's {ref} at I ≈ "
                         f"{ratio ** (1 / fitd['b']):.2g}")
    if cross:
        ln += ["", "Read the other way, the fitted curves reach the paper's values at a finite "
               "inertial number: " + "; ".join(cross) + "."]
    for name in refs:
        fitd = recs[name].fit if recs.get(name) else None
        if fitd and (fitd["b"] < 0.1 + 1e-3 or fitd["b"] > 3.0 - 1e-3):
            ln += ["", f"The fit of {name} put b at the edge of its range ({fitd['b']:.2f}): "
                   "the data do not constrain the power law, and its x0 is not a measurement."]
    lo = min(inertial)
    if lo > 5e-4:
        ln += ["", f"The smallest I of the series is {lo:.2g}: x0 depends on the assumed form "
               "x0 + a·I^b, as its range over the fit ranges shows."]
    return ln
