"""The prose of report.md that depends on the numbers: where we differ from the paper and
why, what the scale costs, and the quasi-static fits. Every statement is computed from the
run's own numbers or quotes a measurement of this project (BENCHMARKS.md)."""

from __future__ import annotations

from granjax.reproduce._chain import RATE, plan
from granjax.scales import SCALES


def _f(x, d=3):
    """A number, or "—" for None (NaN/inf were cleaned to None)."""
    return "—" if x is None else f"{x:.{d}f}"


def add_notes(r: dict, s: dict, known) -> None:
    """Fills r["main_note"], r["differences"], r["scale_notes"], r["limit_notes"]."""
    p = r["plan"]
    sc = s["scale"]
    inertial = sc["inertial_number"]
    ext = p.main.external
    r["main_note"] = (f"The main run is the existing shear folder `{ext}` (not rerun); the "
                      "friction sweep and the inertial-number series were run here; the main "
                      "run's own compute time is not in the wall time below."
                      if ext else "All runs were made by this command.")
    lim = r.get("limit") or {}

    def fit(name):
        return (lim.get(name) or {}).get("fit")

    nb, nbs = s["mean_coordination"], s["mean_coordination_sem"]
    known_txt = "; ".join(f"{c} at I = {i:.2g}: n̄ {n:.3f}, rattlers {100 * q:.1f} %"
                          for c, i, n, q in known)
    diffs = []
    fn = fit("mean_coordination")
    lim_txt = (f" Our own I series extrapolates to n̄ = {fn['x0']:.3f} ± {fn['x0_sem']:.3f} "
               f"as I → 0 ({3.23 - fn['x0']:+.3f} from the paper)." if fn else "")
    diffs.append(
        f"- **n̄ and the rattler fraction**: n̄ = {_f(nb)} ± {_f(nbs)} is {3.23 - nb:.3f} below "
        f"the paper's 3.23 and the rattler fraction {100 * s['rattler_fraction']:.1f} % is "
        f"{100 * s['rattler_fraction'] - 11:+.1f} points from its ≈ 11 %, at I = {inertial:.2g}. "
        "We believe the cause is the inertial number: the paper's numbers are a quasi-static "
        "limit and both statistics move with I (this project's measurements on the paper's "
        f"scene: {known_txt}; n̄ rises and the rattlers fall as I → 0, and granjax and LAMMPS "
        f"agree at equal I).{lim_txt} Nothing in the scene was tuned to close the gap.")
    gap = s["model1_entropy"] - s["journal_entropy"]
    diffs.append(
        f"- **H_l**: measured {s['journal_entropy']:.3f} ± {s['journal_entropy_sem']:.3f} "
        f"against the paper's 3.191 ({s['journal_entropy'] - 3.191:+.3f}). H_l grows as n̄ "
        "falls (more, larger voids: l̄ = 2n̄/(n̄ − 2)), so the lower n̄ above raises it; "
        "the paper's finding is the gap to Model I at the same n̄: "
        f"{s['model1_entropy']:.3f} − {s['journal_entropy']:.3f} = {gap:.3f} here against "
        "0.115 in the paper (the journals are more ordered than Model I in both).")
    d = s["distances"]
    diffs.append(
        f"- **Table 2**: {_f(d['model1'])} / {_f(d['model2'])} / {_f(d['model3'], 4)} against "
        "0.268 / 0.077 / 0.019. Model II does not use the DEM's n̄ (its own n̄ is "
        f"{s['model2_mean_coordination']:.2f}), so its distance grows as the DEM's n̄ falls "
        "below the paper's; Models I and III are solved at the measured n̄. "
        f"Model III's reading `{s['model3_reading']}` is the one closer to the DEM here.")
    df = r["deficits"]
    diffs.append(
        f"- **Deficit angles**: {s['deficit_small_deg']:.1f}° (small) and "
        f"{s['deficit_large_deg']:.1f}° (large) against 162° and 172°, over every "
        "load-bearing particle (n = 2 included, as 2π − 2θ, Model II's convention); over "
        f"particles with n ≥ 3 only: {df['small_n_ge_3']:.1f}° and {df['large_n_ge_3']:.1f}°. "
        "The paper does not say which particles it averaged; fewer contacts (lower n̄) mean "
        "larger deficits.")
    diffs.append(
        f"- **Peak and critical strains**: peak {100 * s['peak_strain']:.1f} % (paper 2 %): "
        "q/p rises to a broad plateau within the first per cent, so the maximum of the "
        "smoothed mean curve sits anywhere on it; critical strain "
        f"{100 * s['critical_strain']:.1f} % (paper 16–18 %) by the ±10 % / ±0.002 band rule, "
        "a definition rather than a measurement (its jackknife s.e. shows how much one "
        "assembly moves it).")
    f9 = r.get("fig9")
    if f9:
        diffs.append(
            f"- **n̄(μ)**: the DEM's n̄ falls with μ at {f9['dem_slope']:.3f} per unit μ "
            f"(monotonic: {f9['dem_falls']}), Model II's at {f9['model2_slope']:.3f}. The "
            f"sweep runs at I = {f9['inertial_number']:.2g} and its n̄ carry that I (Model II "
            "has no I): the DEM's values sit below the quasi-static ones by about as much as "
            "the main run's n̄ does at the same I.")
    elif r.get("sweep_failed"):
        diffs.append(f"- **n̄(μ)**: the friction sweep failed: {r['sweep_failed']}")
    r["differences"] = diffs

    paper = SCALES["paper"]
    pp = plan(paper)
    cost_paper = sum(pp.cost().values())
    cost_here = sum(p.cost().values())
    notes = [
        f"This report: scale `{p.scale.name}`, main run {sc['assemblies']} assemblies at "
        f"increment {sc['increment']:g} (I = {inertial:.2g}); the paper: 168 assemblies at "
        f"1e-6 (granjax's I = {pp.scene().inertial_number():.2g} at dt = 0.1 t_c).",
        "",
        f"Cost: this plan is {cost_here:.2e} particle-steps (compaction included), the paper "
        f"scale {cost_paper:.2e} (≈ {cost_paper / RATE / 3600:.1f} h at {RATE:.0e} "
        "particle-steps/s on two CPU cores; `granjax reproduce --scale paper` runs it in "
        "resumable chunks of 32 assemblies and prints this estimate first).",
        "",
    ]
    if sc["increment"] > 1.5e-6:
        fac = sc["increment"] / 1e-6
        notes.append(
            f"What the {p.scale.name} scale costs in accuracy: its main increment is {fac:.0f}× "
            f"the paper's, so I is {fac:.0f}× higher, and the critical-state topology moves "
            "with I: the main-run n̄, rattler fraction and H_l are NOT paper-increment values "
            "(granjax at the paper's increment, 8 assemblies, I = 9.2e-4: n̄ 3.116 ± 0.005, "
            f"16.5 ± 0.2 % rattlers). With {sc['assemblies']} assemblies instead of 168 the "
            f"standard errors are about {(168 / sc['assemblies']) ** 0.5:.1f}× the paper "
            "scale's.")
        lo = None
        if lim and len(lim["inertial_number"]):
            k = int(min(range(len(lim["inertial_number"])),
                        key=lambda j: lim["inertial_number"][j]))
            lo = (lim["inertial_number"][k], lim["assemblies"][k],
                  lim["mean_coordination"]["mean"][k], lim["rattler_fraction"]["mean"][k],
                  lim["journal_entropy"]["mean"][k])
        if lo and lo[0] < 0.5 * inertial:
            notes.append(
                f"Its own I series measures the cost: at I = {lo[0]:.2g} ({lo[1]} assemblies) "
                f"n̄ = {lo[2]:.3f}, rattlers {100 * lo[3]:.1f} %, H_l = {lo[4]:.3f}, against "
                f"the main run's {nb:.3f}, {100 * s['rattler_fraction']:.1f} % and "
                f"{s['journal_entropy']:.3f} at I = {inertial:.2g}.")
        notes.append("")
    if ext and p.scale.limit_increments:
        notes.append(
            f"Missing relative to the paper scale: the main run has {sc['assemblies']} "
            "assemblies instead of 168 (standard errors about "
            f"{(168 / sc['assemblies']) ** 0.5:.1f}× larger); the sweep and the I series use "
            f"scale `{p.scale.name}`'s settings (increments "
            f"{', '.join(f'{x:g}' for x in p.scale.limit_increments)}).")
    if (r.get("limit_failed") or {}):
        for k, v in r["limit_failed"].items():
            notes.append(f"- run `{k}` failed loudly and is left out of the fits: {v}")
    r["scale_notes"] = notes

    ln = []
    if not lim:
        ln.append("No inertial-number series in this plan.")
    else:
        ln.append(
            f"Runs at {len(lim['inertial_number'])} inertial numbers "
            f"({', '.join(f'{i:.2g}' for i in lim['inertial_number'])}; span "
            f"{lim['span_decades']:.1f} decades; assemblies "
            f"{', '.join(str(a) for a in lim['assemblies'])}), each statistic fitted by least "
            "squares of x(I) = x0 + a·I^b weighted by 1/s.e.², b in [0.1, 3]; x0 ± bootstrap "
            "std over assemblies (1000 resamples).")
        ln += ["", "| statistic | x0 (I → 0) | a | b | rms residual | data (I: mean ± s.e.) |",
               "|---|---|---|---|---|---|"]
        for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
            e = lim.get(name) or {}
            data = ", ".join(f"{i:.2g}: {m:.4f} ± {(sd or 0):.4f}" for i, m, sd in zip(
                lim["inertial_number"], e.get("mean", []), e.get("sem", []), strict=False))
            fitd = e.get("fit")
            if fitd:
                ln.append(f"| {name} | {fitd['x0']:.4f} ± {fitd['x0_sem']:.4f} | "
                          f"{fitd['a']:.3g} | {fitd['b']:.2f} | {fitd['residual']:.2g} | "
                          f"{data} |")
            else:
                ln.append(f"| {name} | — ({e.get('error')}) | | | | {data} |")
        paper_of = {"mean_coordination": 3.23, "rattler_fraction": 0.11,
                    "journal_entropy": 3.191}
        cross = []
        for name, ref in paper_of.items():
            fitd = (lim.get(name) or {}).get("fit")
            if not fitd or fitd["a"] == 0:
                continue
            ratio = (ref - fitd["x0"]) / fitd["a"]
            if ratio > 0:
                cross.append(f"{name} reaches the paper's {ref} at I ≈ "
                             f"{ratio ** (1 / fitd['b']):.2g}")
        if cross:
            ln += ["", "Read the other way, the fitted curves reach the paper's values at a "
                   "finite inertial number: " + "; ".join(cross) + " — where the paper's "
                   "(unstated) I would lie if our scene and its differ only in I."]
        for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
            fitd = (lim.get(name) or {}).get("fit")
            if fitd and (fitd["b"] < 0.1 + 1e-3 or fitd["b"] > 3.0 - 1e-3):
                ln += ["", f"The fit of {name} put b at the edge of its range "
                       f"({fitd['b']:.2f}): the data do not constrain the power law, and its x0 "
                       "is not a measurement."]
        if lim["inertial_number"] and min(lim["inertial_number"]) > 5e-4:
            lo = min(lim["inertial_number"])
            ln += ["", f"Caution: the smallest I of the series is {lo:.2g}; the extrapolation"
                   " to I → 0 reaches far below the data, so x0 depends on the assumed form "
                   "x0 + a·I^b more than its bootstrap s.e. says."]
    r["limit_notes"] = ln
