"""The sensitivity study: exact derivatives through the models, forward-mode derivatives
through the DEM against finite differences, and an optax calibration; one summary file.

1. Model gradients: the implicit derivatives of ``experiments/sensitivity_models.py``
   (d n̄_II/dμ, d P_n^II/d(size ratio), d P_n^III/dμ, d P_n^III/dn̄, and with pre-knowledge)
   against central differences of two solves, float64.
2. DEM gradients (:mod:`granjax.sensitivity`): ``jax.jvp`` of q/p, q/p0 and the solid
   fraction with respect to μ over horizons of 10 … 10,000 shear steps of the paper's scene
   (the reference run's packings, increment 1e-6, dt 0.1 t_c, float64), checked against
   central differences of two runs at μ ± h, from the compacted state (strain 0) and from
   the critical state (the reference's final checkpoint, strain 25 %); a scan of h at the
   shorter horizons shows the round-off / truncation trade-off behind the chosen h.
3. Calibration (:func:`granjax.entropy.fit_friction`): the effective friction μ_eff for which
   Model II's P_n is closest (Table 2's distance) to the reference run's critical-state P_n,
   with optax's adam.

Writes ``results/sensitivity/``: ``summary.json`` (``model_gradients``,
``dem_gradients``, ``meaningful_horizon_steps``, ``calibration``; more detail beside them),
``dem_gradients.png``, ``fd_step.png``, ``calibration.png``, ``section.md``.

Run:  python experiments/sensitivity.py [--assemblies 4] [--max-horizon 10000]
      python experiments/sensitivity.py --section-only   # section.md from summary.json alone
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import sensitivity_models  # noqa: E402  (a sibling script: this script's folder is on sys.path)

from granjax import analysis, entropy, io, packings, plotting, sensitivity  # noqa: E402
from granjax.dem import Scene, driver  # noqa: E402

REFERENCE = "runs/paper8"
LABELS = {"q_over_p": "q/p", "q": "q/p0", "solid_fraction": "solid fraction"}


@dataclasses.dataclass(frozen=True)
class Config:
    reference: str = REFERENCE
    assemblies: int = 4
    horizons: tuple[int, ...] = (10, 30, 100, 300, 1000, 3000, 10000)
    critical_max_horizon: int = 3000
    step: float = 1e-6
    scan_steps: tuple[float, ...] = (1e-4, 1e-5, 1e-7, 1e-8)
    scan_max_horizon: int = 1000
    tolerance: float = 0.01
    calibration_steps: int = 300
    out: str = "results"


def model_gradients() -> list[dict]:
    doc = sensitivity_models.run(sensitivity_models.Config())
    rows = []
    for r in doc["derivatives"]:
        ad = np.asarray(r["exact"], float)
        fd = np.asarray(r["finite_difference"], float)
        rows.append({
            "name": r["quantity"], "autodiff": ad.tolist(), "finite_difference": fd.tolist(),
            "rel_error": float(np.max(np.abs(ad - fd)) / np.max(np.abs(fd))),
        })
    return rows


def dem_start(cfg: Config, start: str):
    """(engine, state, params) of the shear stage from the compacted or critical state."""
    scene = Scene()
    eng = driver.engine_for(scene, "biaxial")
    if start == "compacted":
        files = [p for _, p in packings.strain_zero_files(cfg.reference)][: cfg.assemblies]
        asm = packings.from_snapshots(scene, files)
        params = driver.make_params(scene, friction=asm.friction,
                                    normal_stiffness=asm.normal_stiffness,
                                    stiffness_ratio=asm.stiffness_ratio, stage="shear")
        return eng, asm.state.set(box0=asm.state.box), params
    state, params, info, _ = driver.read_checkpoint(Path(cfg.reference, "checkpoint.npz"), eng)
    take = lambda t: jax.tree_util.tree_map(lambda x: x[: cfg.assemblies], t)  # noqa: E731
    return eng, take(state), take(params)


def dem_gradients(cfg: Config) -> dict:
    out = {}
    for start, hmax in (("compacted", max(cfg.horizons)), ("critical", cfg.critical_max_horizon)):
        eng, state, params = dem_start(cfg, start)
        hs = [h for h in cfg.horizons if h <= hmax]
        t0 = time.perf_counter()
        tan = sensitivity.run(eng, state, params, hs, tangent=True)
        t_tan = time.perf_counter() - t0
        t0 = time.perf_counter()
        comp = sensitivity.compare(eng, state, params, hs, cfg.step, tangent_run=tan)
        t_fd = time.perf_counter() - t0
        scan = {}
        if start == "compacted":
            short = [h for h in hs if h <= cfg.scan_max_horizon]
            part = sensitivity.Trajectory(
                np.asarray(short), {q: v[: len(short)] for q, v in tan.values.items()},
                {q: v[: len(short)] for q, v in tan.tangents.items()})
            for h in cfg.scan_steps:
                c = sensitivity.compare(eng, state, params, short, h, tangent_run=part)
                scan[h] = c
            scan[cfg.step] = sensitivity.Comparison(
                comp.horizons[: len(short)], {q: v[: len(short)] for q, v in comp.autodiff.items()},
                {q: v[: len(short)] for q, v in comp.finite_difference.items()},
                {q: v[: len(short)] for q, v in comp.rel_error.items()}, cfg.step,
                {q: v[: len(short)] for q, v in comp.values.items()})
        out[start] = {"comparison": comp, "scan": scan, "seconds_tangent": t_tan,
                      "seconds_fd": t_fd,
                      "strain0": float(np.asarray(state.step)[0]) * 1e-6}
        print(f"DEM {start}: jvp {t_tan:.0f} s, two FD runs {t_fd:.0f} s", flush=True)
        for q in sensitivity.QUANTITIES:
            print(f"  {q:15s} rel error {np.array2string(comp.rel_error[q], precision=1)}")
    return out


def calibration(cfg: Config) -> dict:
    stats = analysis.run_statistics(cfg.reference)
    p = stats.coordination_distribution()
    p_dem = p[2:]
    fr = np.array([468, 208]) / 676
    fit = entropy.fit_friction(p_dem, np.array([1.0, 1.5]), fr, model="model2", start=0.5,
                               steps=cfg.calibration_steps)
    prior = entropy.packing_prior(np.array([1.0, 1.5]), fr, fit.friction)
    plain = entropy.packing_prior(np.array([1.0, 1.5]), fr, 0.5)
    return {
        "fit": fit, "p_dem": p_dem, "nbar_dem": float(np.sum(np.arange(p.size) * p)),
        "nbar_fit": float(prior.mean), "nbar_mu05": float(plain.mean),
        "inertial_number": float(stats.inertial_number[0]),
    }


def _plots(cfg: Config, dem: dict, cal: dict, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True, sharey=True)
    for ax, start in zip(axes, ("compacted", "critical"), strict=True):
        c = dem[start]["comparison"]
        for q in sensitivity.QUANTITIES:
            ax.loglog(c.horizons, np.maximum(c.rel_error[q], 1e-12), "o-", label=LABELS[q])
        ax.axhline(cfg.tolerance, color="0.4", ls="--", lw=0.8)
        ax.set_xlabel("horizon (shear steps, increment 1e-6)")
        ax.set_title(f"from the {start} state (strain {dem[start]['strain0']:.2f})")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel(f"rel. error jvp vs central FD (h = {cfg.step:g})")
    axes[0].legend()
    plotting.save_png(fig, out / "dem_gradients.png")
    plt.close(fig)

    scan = dem["compacted"]["scan"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True, sharey=True)
    for ax, q in zip(axes, sensitivity.QUANTITIES, strict=True):
        for h in sorted(scan):
            c = scan[h]
            ax.loglog(c.horizons, np.maximum(c.rel_error[q], 1e-12), "o-", label=f"h = {h:g}")
        ax.set_title(LABELS[q])
        ax.set_xlabel("horizon (steps)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("rel. error jvp vs FD")
    axes[0].legend(fontsize=8)
    plotting.save_png(fig, out / "fd_step.png")
    plt.close(fig)

    fit = cal["fit"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    axes[0].semilogy(fit.history, label="Table 2 distance")
    ax2 = axes[0].twinx()
    ax2.plot(fit.friction_history, color="C1", label="μ")
    axes[0].set_xlabel("adam step")
    axes[0].set_ylabel("distance (nats)")
    ax2.set_ylabel("μ_eff", color="C1")
    n = np.arange(2, 2 + cal["p_dem"].size)
    axes[1].plot(n, cal["p_dem"], "ko", label=f"DEM (I = {cal['inertial_number']:.1e})")
    k = min(fit.marginal.size, n.size + 2)
    axes[1].plot(np.arange(2, 2 + k), fit.marginal[:k], "s-", label=f"Model II, μ_eff = "
                 f"{fit.friction:.3f}")
    plain = entropy.packing_prior(np.array([1.0, 1.5]), np.array([468, 208]) / 676, 0.5)
    axes[1].plot(np.arange(2, 2 + k), np.asarray(plain.marginal)[:k], "^--",
                 label="Model II, μ = 0.5")
    axes[1].set_xlabel("coordination n")
    axes[1].set_ylabel("P_n")
    axes[1].legend()
    plotting.save_png(fig, out / "calibration.png")
    plt.close(fig)


def _scan(d: dict, h: float, horizon: int) -> str:
    sc = d["fd_step_scan_compacted"]
    k = sc["horizons"].index(horizon) if horizon in sc["horizons"] else None
    row = sc["rel_error"].get(f"{h:g}")
    if k is None or row is None:
        return "not scanned"
    return "rel. error " + ", ".join(f"{LABELS[q]} {row[q][k]:.0e}" for q in row)


def _agreeing_steps(d: dict) -> dict[int, list[float]]:
    """Per horizon of the FD-step scan (compacted start), the steps h whose finite difference
    agrees with the jvp within the meaningful-horizon tolerance for every quantity."""
    sc = d["fd_step_scan_compacted"]
    tol = d["meaningful_horizon_tolerance"]
    out = {}
    for k, hz in enumerate(sc["horizons"]):
        out[int(hz)] = sorted(float(h) for h, row in sc["rel_error"].items()
                              if all(row[q][k] <= tol for q in row))
    return out


def write_section(doc: dict, path: Path) -> str:
    """results/sensitivity/section.md (markdown, relative links to the PNGs), from the
    stored numbers of summary.json alone (``doc``). Returns the text."""
    from granjax import paper

    d = doc["details"]
    cfg = d["config"]
    cal = doc["calibration"]
    dc = d["calibration"]
    mcfg = sensitivity_models.Config()
    lines = [
        "## Sensitivity: exact derivatives through the models and the DEM",
        "",
        "```sh",
        "python experiments/sensitivity.py   # writes results/sensitivity/ (summary.json, PNGs)",
        "```",
        "",
        "### Through the models (implicit differentiation of every Newton solve)",
        "",
        f"Float64, against central differences of two solves (step {mcfg.fd_step:g}), at "
        f"μ = {mcfg.friction:g}, n̄ = {mcfg.mean_coordination:g}, size ratio "
        f"{paper.DIAMETER_RATIO:g} (`experiments/sensitivity_models.py`); rel. error = "
        "max |autodiff − FD| / max |FD|:",
        "",
        "| derivative | rel. error |",
        "|---|---|",
    ]
    for r in doc["model_gradients"]:
        lines.append(f"| {r['name']} | {r['rel_error']:.1e} |")
    comp = {}
    for r in doc["dem_gradients"]:
        comp.setdefault(r["name"], []).append(r)
    hs = sorted({r["horizon_steps"] for r in doc["dem_gradients"]})
    lines += [
        "",
        "### Through the DEM (forward mode, `jax.jvp` along μ)",
        "",
        f"`granjax.sensitivity`: the jvp of the shear stage of the paper's scene "
        f"({cfg['assemblies']} of the reference run's packings, "
        f"{paper.DISKS_SMALL + paper.DISKS_LARGE} disks, increment {paper.INCREMENT:g}, "
        "dt 0.1 t_c, float64) with respect to each assembly's μ = 0.5, carried chunk by chunk "
        "with the state's tangent, against central differences of two runs at μ ± h, "
        f"h = {cfg['step']:g}. Outputs: q/p, q/p0 (deviatoric stress over the target p) and "
        "the solid fraction (which moves through the servo on the cell height); the contact "
        "count is piecewise constant (derivative zero) and not differentiated. Two starts: "
        "the compacted state (strain 0, the shear stage's first steps) and the critical state "
        "(the reference's final checkpoint at 25 % strain). The engine needed no change: "
        "`integrator.pair_geometry` already avoids jax-md's custom JVP on fractional "
        "coordinates.",
        "",
        "![jvp against FD over the horizon](dem_gradients.png)",
        "",
        "| quantity (start) | " + " | ".join(str(h) for h in hs) + " |",
        "|---|" + "---|" * len(hs),
    ]
    for name, rs in comp.items():
        by = {r["horizon_steps"]: r["rel_error"] for r in rs}
        lines.append(f"| {name} | " + " | ".join(
            f"{by[h]:.1e}" if h in by else "" for h in hs) + " |")
    mh = d["meaningful_horizon_steps_by_start"]
    lines += [
        "",
        f"(Rel. error per horizon in steps; max over the {cfg['assemblies']} assemblies of "
        "|jvp − FD| over the largest |FD|, the denominator floored at the difference's "
        "rounding level eps·|f|/h.)",
        "",
        f"**Meaningful horizon: {doc['meaningful_horizon_steps']} steps** from the compacted "
        f"state, {mh.get('critical')} steps from the critical state: the largest horizon up "
        "to which every quantity's jvp agrees with the finite difference within "
        f"{d['meaningful_horizon_tolerance']:.0%} (`summary.json`: "
        "`meaningful_horizon_steps`, the compacted start). At the paper's increment that is "
        f"{doc['meaningful_horizon_steps'] * paper.INCREMENT:.0e} of strain. Beyond it the two "
        "disagree "
        "because the flow map is only piecewise smooth: contacts open, close, start and stop "
        "sliding (and a closing contact's normal force jumps from 0 to its dashpot's c_n|v_n|, "
        "a discontinuity, not only a kink), and a difference of width 2h averages over every "
        "such event inside ±h while "
        "the jvp differentiates the branch the run is on; the tangent then also grows with "
        "the flow's chaos. A derivative of a critical-state statistic with respect to μ must "
        "come from a sweep (one batch, one μ per assembly), not from autodiff through the run.",
        "",
        _choice_of_h(doc),
        "",
        _horizon_paragraph(doc),
        "",
        "![FD step scan](fd_step.png)",
        "",
        "### Calibration with optax",
        "",
        "`granjax.entropy.fit_friction`: the effective friction of Model II's squirt limit "
        "(α = 4 arctan μ for n = 2) fitted, by adam on μ = softplus(θ), to the reference run's "
        f"critical-state P_n (I = {dc['inertial_number']:.1e}, its graphs pooled), minimising "
        f"Table 2's distance Σ P_model ln(P_model / P_DEM): **μ_eff = {cal['value']:.3f}**, "
        f"loss {cal['loss_initial']:.4f} → {cal['loss_final']:.4f} nats in {cal['steps']} "
        f"steps (converged: {dc['converged']}). Model II's n̄ moves from "
        f"{dc['nbar_model_at_mu_0.5']:.3f} at μ = 0.5 to {dc['nbar_model_at_fit']:.3f} at "
        f"μ_eff; the DEM's is {dc['nbar_dem']:.3f}.",
        "",
        _plausible(doc),
        "",
        "![calibration](calibration.png)",
        "",
    ]
    # the cost of the runs (wall seconds and the machine's load) is in summary.json and
    # BENCHMARKS.md, not in the section
    text = "\n".join(lines) + "\n"
    io.atomic_write_text(path, text)
    return text


def _choice_of_h(doc: dict) -> str:
    """The FD-step paragraph, from the step scan."""
    d = doc["details"]
    cfg = d["config"]
    agree = _agreeing_steps(d)
    hs = sorted(agree)
    eps = float(np.finfo(np.float64).eps)
    sf = [abs(x) for r in doc["dem_gradients"] if r["name"].startswith("d solid_fraction")
          and "compacted" in r["name"] and r["horizon_steps"] == min(hs)
          for x in r["finite_difference"]]

    every = sorted(float(h) for h in d["fd_step_scan_compacted"]["rel_error"])

    def which(hz):
        a = agree[hz]
        if not a:
            return "no h agrees"
        if a == every:
            return "every h scanned agrees"
        if len(a) == 1:
            return f"only h = {a[0]:.0e} agrees"
        if a == [h for h in every if h <= max(a)]:
            return f"only h ≤ {max(a):.0e} agrees"
        if a == [h for h in every if h >= min(a)]:
            return f"only h ≥ {min(a):.0e} agrees (the smaller ones rounding-limited)"
        return "h = " + ", ".join(f"{x:.0e}" for x in a) + " agree"

    parts = [f"at {hz} steps {which(hz)}" for hz in hs]
    mh = doc["meaningful_horizon_steps"]
    works = [h for h in agree.get(mh, [])]
    text = ("Choice of h: the difference's error is rounding, ~eps·|f|·G/h (G the flow's "
            "amplification of a rounding error), plus truncation ~h²·|f⁽³⁾|/6, plus the events "
            "inside ±h (their number grows with h and with the horizon). The scan (compacted "
            f"start, horizons up to {cfg['scan_max_horizon']}; agreement within "
            f"{d['meaningful_horizon_tolerance']:.0%} in every quantity): " + "; ".join(parts))
    if agree.get(max(hs)):
        text += f" ({_scan(d, min(agree[max(hs)]), max(hs))} at h = {min(agree[max(hs)]):g})"
    text += "."
    if sf and min(every) not in agree[min(hs)]:
        text += (f" In the first {min(hs)} steps the solid fraction moves by "
                 f"~{np.median(sf):.0e} per unit μ, so the smallest h are rounding-limited.")
    text += (f" h = {cfg['step']:g} (eps^(1/3)·μ = {eps ** (1 / 3) * 0.5:.0e}) is "
             + (f"the largest step that works to {mh} steps" if works and cfg["step"] == max(
                 works) else f"the step used; the steps that work to {mh} steps are "
                 + (", ".join(f"{x:g}" for x in works) or "none"))
             + ", and the reported horizon is for it.")
    return text


def _horizon_paragraph(doc: dict) -> str:
    """What the jvp means past the meaningful horizon, from the scan and the long runs."""
    d = doc["details"]
    cfg = d["config"]
    agree = _agreeing_steps(d)
    ok = [hz for hz, a in sorted(agree.items()) if a]
    ranges = ", ".join(f"~{max(agree[hz]):.0e} at {hz} steps" for hz in ok)
    comp = [r for r in doc["dem_gradients"] if "compacted" in r["name"]]
    far = max(r["horizon_steps"] for r in comp) if comp else None
    worst = max((r["rel_error"] for r in comp if r["horizon_steps"] == far), default=None)
    text = ""
    if ok:
        text += (f"So the jvp itself stays the exact derivative of the branch the run is on for "
                 f"at least {max(ok)} steps (some h agrees there); what shrinks with the "
                 "horizon is the range of μ over which that derivative predicts the response "
                 f"(the largest agreeing h): {ranges}.")
    if worst is not None and worst > 1:
        text += (f" By {far:,} steps the tangent differs from the finite difference by "
                 f"~{worst:.0e} times the difference's size (the flow's instability compounded "
                 "over the events).")
    text += (f" The meaningful horizon is therefore stated with its h: "
             f"{doc['meaningful_horizon_steps']} steps for perturbations of {cfg['step']:g} "
             "in μ.")
    return text


def _plausible(doc: dict) -> str:
    """The reading of the fitted friction, from the calibration's numbers."""
    from granjax import paper

    cal, dc = doc["calibration"], doc["details"]["calibration"]
    drop = 1 - cal["loss_final"] / cal["loss_initial"]
    mu = cal["value"]
    gap = dc["nbar_model_at_fit"] - dc["nbar_dem"]
    text = ("Plausible? The value is "
            + (f"a possible friction coefficient (between 0 and 1; the DEM's is "
               f"{paper.FRICTION})" if 0 < mu < 1 else "outside (0, 1), not a friction "
               "coefficient a disk could have")
            + f"; the fit {'barely helps' if drop < 0.1 else 'helps'}: the loss falls by "
            f"{100 * drop:.0f} %, and Model II's n̄ ends {gap:+.2f} from the DEM's. Friction "
            "enters Model II only through the n = 2 weight, so one friction "
            + ("cannot bend its P_n to this DEM histogram" if drop < 0.1 else
               "moves its P_n this far")
            + f", which is itself at I = {dc['inertial_number']:.1e} (n̄ "
            f"{dc['nbar_dem']:.2f} against the paper's {paper.MEAN_COORDINATION}; see the "
            "speed–accuracy section). Read μ_eff as the distance-optimal squirt gap, not as a "
            "measurement of μ.")
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default=REFERENCE)
    ap.add_argument("--assemblies", type=int, default=Config.assemblies)
    ap.add_argument("--max-horizon", type=int, default=max(Config.horizons))
    ap.add_argument("--out", default=Config.out)
    ap.add_argument("--section-only", action="store_true",
                    help="rewrite section.md from an existing summary.json")
    args = ap.parse_args(argv)
    if args.section_only:
        import json

        out = Path(args.out) / "sensitivity"
        write_section(json.loads((out / "summary.json").read_text()), out / "section.md")
        return
    cfg = Config(reference=args.reference, assemblies=args.assemblies, out=args.out,
                 horizons=tuple(h for h in Config.horizons if h <= args.max_horizon))
    out = Path(cfg.out) / "sensitivity"
    load0 = os.getloadavg()[0]
    models = model_gradients()
    for r in models:
        print(f"model {r['name']:34s} rel error {r['rel_error']:.1e}")
    cal = calibration(cfg)
    fit = cal["fit"]
    print(f"calibration: mu_eff = {fit.friction:.4f}, loss {fit.history[0]:.4g} -> {fit.loss:.4g}")
    dem = dem_gradients(cfg)
    rows = []
    for start in ("compacted", "critical"):
        c = dem[start]["comparison"]
        for q in sensitivity.QUANTITIES:
            for k, h in enumerate(c.horizons):
                rows.append({
                    "name": f"d {q} / d mu ({start} state)", "horizon_steps": int(h),
                    "autodiff": c.autodiff[q][k].tolist(),
                    "finite_difference": c.finite_difference[q][k].tolist(),
                    "rel_error": float(c.rel_error[q][k]),
                })
    horizon = {s: sensitivity.meaningful_horizon(dem[s]["comparison"].horizons,
                                                 dem[s]["comparison"].rel_error, cfg.tolerance)
               for s in dem}
    scan = {f"{h:g}": {q: v.tolist() for q, v in c.rel_error.items()}
            for h, c in dem["compacted"]["scan"].items()}
    doc = {
        "model_gradients": models,
        "dem_gradients": rows,
        "meaningful_horizon_steps": horizon["compacted"],
        "calibration": {
            "parameter": "effective friction mu_eff of Model II (squirt limit), fitted to the "
                         "reference run's critical-state P_n",
            "value": fit.friction, "loss_initial": float(fit.history[0]),
            "loss_final": float(fit.loss), "steps": int(fit.history.size - 1),
        },
        "details": {
            "config": dataclasses.asdict(cfg),
            "meaningful_horizon_tolerance": cfg.tolerance,
            "meaningful_horizon_steps_by_start": horizon,
            "fd_step_scan_compacted": {"horizons": dem["compacted"]["scan"][cfg.step]
                                       .horizons.tolist(), "rel_error": scan},
            "seconds": {s: {"tangent": dem[s]["seconds_tangent"], "fd": dem[s]["seconds_fd"]}
                        for s in dem},
            "load_average_start": load0, "load_average_end": os.getloadavg()[0],
            "values": {s: {q: v.tolist() for q, v in dem[s]["comparison"].values.items()}
                       for s in dem},
            "calibration": {
                "converged": bool(fit.converged), "p_dem": cal["p_dem"].tolist(),
                "p_model": np.asarray(fit.marginal).tolist(), "nbar_dem": cal["nbar_dem"],
                "nbar_model_at_fit": cal["nbar_fit"], "nbar_model_at_mu_0.5": cal["nbar_mu05"],
                "inertial_number": cal["inertial_number"],
                "loss_history": np.asarray(fit.history).tolist(),
                "friction_history": np.asarray(fit.friction_history).tolist(),
            },
        },
    }
    io.atomic_write_json(out / "summary.json", doc)
    _plots(cfg, dem, cal, out)
    write_section(doc, out / "section.md")
    print(f"meaningful horizon: {horizon}; wrote {out}/summary.json and PNGs")


if __name__ == "__main__":
    main()
