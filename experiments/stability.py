"""Where methods fail: a stability map of the toolkit's methods, each failure as the toolkit
detects and reports it.

1. DEM time step (:mod:`granjax.dem`): ``make_params`` refuses a dt above
   ``Scene.stability_limit`` (a :class:`DEMError` before any step); above that check
   (bypassed with ``params._replace(dt=…)``) the script shears one of the paper's packings
   for a few thousand steps at each dt / t_c and bisects for the step where the energy blows
   up, recording the :class:`DEMError` the run raises there (overlap or non-finite state).
2. Newton on the dual (:func:`granjax.entropy.maxent_voids`), damped and undamped, over
   (n̄, l_max) and the distance of the start from the solution; the error raised by a failed
   solve (``throw=True``) and by an infeasible target.
3. Model II's scalable method (``packing_prior(method="transfer")``) against its resolution
   (bins), vs exact enumeration, for the paper's mixture and for the exact-zero case (six
   equal disks around a seventh).
4. The journal (:mod:`granjax.topology`) on graphs with wrapping faces and in tiny cells:
   what ``faces`` reports and what ``journal`` raises.

Writes ``results/stability/``: ``summary.json`` (per method: the boundary found and the
message the toolkit raised there), ``stability.png``, ``section.md``.

Run:  python experiments/stability.py [--steps 3000]
      python experiments/stability.py --section-only   # section.md from summary.json alone
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import stability_map  # noqa: E402  (a sibling script: this script's folder is on sys.path)

from granjax import entropy, io, packings, plotting, topology  # noqa: E402
from granjax.dem import DEMError, Scene, driver  # noqa: E402
from granjax.topology import testing  # noqa: E402

REFERENCE = "runs/paper8"
#: Newton sweep: n̄ values over the feasible range, start directions per distance |λ0|.
NEWTON_POINTS = 60
NEWTON_DIRECTIONS = 8


@dataclasses.dataclass(frozen=True)
class Config:
    reference: str = REFERENCE
    steps: int = 3000
    dt_ratios: tuple[float, ...] = (0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.4, 1.6)
    bisections: int = 5
    radii: tuple[float, ...] = (0.3, 1.0, 2.0, 3.0, 5.0, 10.0, 30.0)
    bounds: tuple[int, ...] = (8, 14, 20)
    bins: tuple[int, ...] = (16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192)
    transfer_tolerance: float = 1e-6
    cells: tuple[int, ...] = (1, 2, 3, 4, 6)
    out: str = "results"


# -- 1. DEM time step ------------------------------------------------------------------------

def _dt_run(eng, state, params, ratio: float, steps: int) -> dict:
    t_c = params.time_unit
    scene = Scene()
    p = params._replace(dt=ratio * t_c,
                        smoothing=jnp.minimum(1.0, ratio / scene.servo_time) * jnp.ones_like(t_c))
    ke = []
    done = 0
    t0 = time.perf_counter()

    def on_chunk(k, s, summary):
        nonlocal done
        done = k
        ke.append(float(np.max(summary.kinetic)) / scene.n_disks)

    try:
        driver.run_until(eng, state, p, steps, stage="shear", on_chunk=on_chunk)
        err = None
    except DEMError as e:
        err = {"message": str(e), "quantity": e.quantity, "step": e.step,
               "value": None if e.value is None else float(np.max(e.value))}
    return {"dt_ratio": ratio, "kinetic_per_disk": ke, "error": err,
            "steps": done, "seconds": time.perf_counter() - t0}


def accuracy_check() -> dict:
    """The accuracy boundary of the time step: what ``make_params`` says just above
    :data:`granjax.dem.scene.ACCURACY_LIMIT` (a TimeStepBiasWarning: stable, biased) and that
    it says nothing at the limit itself."""
    import warnings

    from granjax.dem.scene import ACCURACY_LIMIT, TimeStepBiasWarning

    kw = dict(friction=np.ones(1), normal_stiffness=np.ones(1), stiffness_ratio=np.ones(1),
              stage="shear")
    out = {"dt_ratio_biased_above": ACCURACY_LIMIT}
    for key, ratio in (("warning_at_limit", ACCURACY_LIMIT), ("warning", 0.4)):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            driver.make_params(Scene(dt_ratio=ratio), **kw)
        hits = [str(x.message) for x in w if issubclass(x.category, TimeStepBiasWarning)]
        out[key] = hits[0] if hits else None
    return out


def dem_time_step(cfg: Config) -> dict:
    scene = Scene()
    try:
        driver.make_params(Scene(dt_ratio=0.6), friction=np.ones(1), normal_stiffness=np.ones(1),
                           stiffness_ratio=np.ones(1), stage="shear")
        check = None
    except DEMError as e:
        check = str(e)
    files = [p for _, p in packings.strain_zero_files(cfg.reference)][:1]
    asm = packings.from_snapshots(scene, files)
    eng = driver.engine_for(scene, "biaxial")
    params = driver.make_params(scene, friction=asm.friction,
                                normal_stiffness=asm.normal_stiffness,
                                stiffness_ratio=asm.stiffness_ratio, stage="shear")
    state = asm.state.set(box0=asm.state.box)
    runs = []
    for r in cfg.dt_ratios:
        runs.append(_dt_run(eng, state, params, r, cfg.steps))
        e = runs[-1]["error"]
        print(f"dt {r:.3f} t_c: {'blew up: ' + e['message'] if e else 'ok'}", flush=True)
    ok = [x["dt_ratio"] for x in runs if x["error"] is None]
    bad = [x["dt_ratio"] for x in runs if x["error"] is not None]
    lo = max([r for r in ok if not bad or r < min(bad)], default=None)
    hi = min(bad) if bad else None
    if lo is not None and hi is not None:
        for _ in range(cfg.bisections):
            mid = 0.5 * (lo + hi)
            x = _dt_run(eng, state, params, mid, cfg.steps)
            runs.append(x)
            print(f"dt {mid:.4f} t_c: {'blew up' if x['error'] else 'ok'}", flush=True)
            if x["error"] is None:
                lo = mid
            else:
                hi = mid
    runs.sort(key=lambda x: x["dt_ratio"])
    first = next((x for x in runs if x["dt_ratio"] == hi), None)
    return {
        "method": "DEM velocity Verlet, dt against the critical time step",
        "boundary": {"dt_ratio_stable": lo, "dt_ratio_blows_up": hi,
                     "steps": cfg.steps, "stability_limit_checked": scene.stability_limit()},
        "error": first["error"]["message"] if first else None,
        "check_error": check,
        "accuracy": accuracy_check(),
        "runs": runs,
    }


# -- 2. Newton, damped and undamped ---------------------------------------------------------

def newton(cfg: Config) -> dict:
    cases = []
    for bound in cfg.bounds:
        for method in ("newton", "newton-undamped"):
            row = {"l_max": bound, "method": method, "radius": [], "converged_fraction": [],
                   "iterations_max": []}
            c = stability_map.Config(points=NEWTON_POINTS, radii=cfg.radii,
                                     directions=NEWTON_DIRECTIONS)
            ns, lam0, conv, its, res, kinds = stability_map.sweep("voids", bound, method, c)
            nd = NEWTON_DIRECTIONS
            for k, r in enumerate(cfg.radii):  # starts: the default, then nd per radius
                far = conv[:, 1 + nd * k: 1 + nd * (k + 1)]
                far_its = its[:, 1 + nd * k: 1 + nd * (k + 1)]
                row["radius"].append(r)
                row["converged_fraction"].append(float(far.mean()))
                row["iterations_max"].append(int(far_its[far].max()) if far.any() else None)
            row["default_start_converged"] = float(conv[:, 0].mean())
            fails = [r for r, f in zip(row["radius"], row["converged_fraction"], strict=True)
                     if f < 1.0]
            row["boundary_radius"] = min(fails) if fails else None
            cases.append(row)
            print(f"newton {method:16s} l_max={bound}: converged {row['converged_fraction']} "
                  f"-> boundary |lambda0| = {row['boundary_radius']}", flush=True)
    try:
        entropy.maxent_voids(3.23, l_max=14, method="newton-undamped", initial=[30.0, 0.0])
        raised = None
    except RuntimeError as e:
        raised = str(e)
    try:
        entropy.maxent_voids(2.5, l_max=8)
        infeasible = None
    except ValueError as e:
        infeasible = str(e)
    undamped = [c for c in cases if c["method"] == "newton-undamped"]
    damped = [c for c in cases if c["method"] == "newton"]
    return {
        "method": "Newton on the convex dual (Model I voids), damped and undamped",
        "boundary": {
            "damped": "no failure found" if all(c["boundary_radius"] is None for c in damped)
            else {c["l_max"]: c["boundary_radius"] for c in damped},
            "undamped_smallest_failing_start_radius": {c["l_max"]: c["boundary_radius"]
                                                       for c in undamped},
        },
        "error": raised,
        "infeasible_target_error": infeasible,
        "cases": cases,
    }


# -- 3. Model II transfer operator -----------------------------------------------------------

#: The transfer study's mixtures: name -> (diameters, number fractions).
MIXTURES = {
    "paper mixture (1.0, 1.5)": (np.array([1.0, 1.5]), np.array([468, 208]) / 676),
    "three sizes (1.0, 1.25, 1.5)": (np.array([1.0, 1.25, 1.5]), np.ones(3) / 3),
    "equal disks (six around a seventh)": (np.array([1.0]), np.array([1.0])),
}


def transfer(cfg: Config) -> dict:
    rows = []
    for name, (d, f) in MIXTURES.items():
        exact = np.asarray(entropy.packing_prior(d, f, 0.5, method="exact").marginal)
        errs = []
        for b in cfg.bins:
            t = np.asarray(entropy.packing_prior(d, f, 0.5, method="transfer", bins=b).marginal)
            errs.append(float(np.max(np.abs(t - exact))))
        ok = [b for b, e in zip(cfg.bins, errs, strict=True) if e <= cfg.transfer_tolerance]
        rows.append({"case": name, "bins": list(cfg.bins), "max_abs_error": errs,
                     "bins_for_tolerance": min(ok) if ok else None})
        print(f"transfer {name}: errors {np.array2string(np.asarray(errs), precision=1)}",
              flush=True)
    try:
        entropy.packing_prior([1.0, 1.5], [0.5, 0.5], 0.5, method="transfer", bins=8)
        too_coarse = None
    except ValueError as e:
        too_coarse = str(e)
    try:
        entropy.packing_prior([1.0, 1.5], [0.5, 0.5], 0.5, method="transfer",
                              mean_deficit=[2.8, 3.0])
        deficit = None
    except ValueError as e:
        deficit = str(e)
    return {
        "method": "Model II transfer operator over the summed angle, against exact enumeration",
        "boundary": {r["case"]: r["bins_for_tolerance"] for r in rows},
        "tolerance": cfg.transfer_tolerance,
        "error": too_coarse,
        "mean_deficit_error": deficit,
        "cases": rows,
    }


# -- 4. The journal on wrapping faces and tiny cells ----------------------------------------

def _journal_case(label: str, snap: dict) -> dict:
    out = {"case": label, "particles": int(len(snap["positions"])),
           "contacts": int(len(snap["contacts"]))}
    try:
        s = topology.read_snapshot(snap)
        g = topology.load_bearing_graph(s)
        f = topology.faces(g)
        out.update(nodes=int(g.num_nodes), faces=int(f.num_faces),
                   wrapping_faces=int(f.wrapping_faces), cellular=bool(f.cellular))
        j = topology.journal(f, num_faces=max(1, f.num_faces - f.wrapping_faces),
                             reading="lifted")
        out.update(outcome="journal", entries=int(len(j.entries)),
                   pseudo=int(np.sum(j.pseudo)))
    except topology.JournalError as e:
        out.update(outcome="JournalError", error=str(e))
    except ValueError as e:
        out.update(outcome="ValueError", error=str(e))
    return out


def journal(cfg: Config) -> dict:
    rows = []
    for kind in ("square", "triangular"):
        for n in cfg.cells:
            if kind == "triangular" and n % 2:
                continue  # the triangular lattice needs an even number of rows
            rows.append(_journal_case(f"{kind} {n}x{n}",
                                      testing.lattice(kind, n, n, jitter=0.0, bond=1.05)))
    # one row of touching disks around the torus: both faces wrap
    n = 8
    pos = np.stack([np.arange(n) + 0.5, np.full(n, 2.5)], 1)
    i = np.arange(n)
    ring = testing.snapshot_dict(
        np.diag([float(n), 5.0]), pos, np.full(n, 0.5),
        np.stack([np.minimum(i, (i + 1) % n), np.maximum(i, (i + 1) % n)], 1),
        np.array([[0, 0]] * (n - 1) + [[-1, 0]]))
    rows.append(_journal_case("ring of 8 around the torus (wrapping faces)", ring))
    for r in rows:
        print(f"journal {r['case']:45s} {r.get('outcome')}: {r.get('error', '')[:100]}",
              flush=True)
    good = [r["case"] for r in rows if r.get("outcome") == "journal"]
    badr = [r for r in rows if r.get("outcome") != "journal"]
    return {
        "method": "journal (spiral construction) on the periodic graph lifted to the plane",
        "boundary": {"works": good, "fails": [r["case"] for r in badr]},
        "error": badr[0].get("error") if badr else None,
        "errors": {r["case"]: r.get("error") for r in badr},
        "cases": rows,
    }


def _plot(doc: dict, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    d = doc["dem_time_step"]
    for x in d["runs"]:
        ke = max(x["kinetic_per_disk"]) if x["kinetic_per_disk"] else np.nan
        mark = "rx" if x["error"] else "go"
        ax[0, 0].semilogy([x["dt_ratio"]], [ke if np.isfinite(ke) and ke > 0 else 1e-16],
                          mark)
    ax[0, 0].axvline(d["boundary"]["stability_limit_checked"], color="0.4", ls="--",
                     label="make_params limit 2/√12")
    if d["boundary"]["dt_ratio_blows_up"]:
        ax[0, 0].axvline(d["boundary"]["dt_ratio_blows_up"], color="r", ls=":",
                         label="blow-up (DEMError)")
    ax[0, 0].set_xlabel("dt / t_c")
    ax[0, 0].set_ylabel("max kinetic energy per disk before the end or the error")
    ax[0, 0].set_title(f"DEM time step ({d['boundary']['steps']} steps; x = DEMError)")
    ax[0, 0].legend(fontsize=8)
    for c in doc["newton"]["cases"]:
        ax[0, 1].semilogx(c["radius"], c["converged_fraction"],
                          "o-" if c["method"] == "newton" else "s--",
                          label=f"{c['method']} l_max={c['l_max']}")
    ax[0, 1].set_xlabel("|λ0| of the start")
    ax[0, 1].set_ylabel("converged fraction over n̄")
    ax[0, 1].set_title("Newton on the dual (voids)")
    ax[0, 1].legend(fontsize=7)
    for c in doc["model2_transfer"]["cases"]:
        ax[1, 0].loglog(c["bins"], np.maximum(c["max_abs_error"], 1e-17), "o-", label=c["case"])
    ax[1, 0].axhline(doc["model2_transfer"]["tolerance"], color="0.4", ls="--")
    ax[1, 0].set_xlabel("bins over [0, 2π]")
    ax[1, 0].set_ylabel("max |P_n transfer − P_n exact|")
    ax[1, 0].set_title("Model II transfer operator")
    ax[1, 0].legend(fontsize=8)
    rows = doc["journal"]["cases"]
    ax[1, 1].axis("off")
    text = "\n".join(f"{r['case']}: {r.get('outcome')}" + (
        f" ({r.get('entries')} faces)" if r.get("outcome") == "journal" else "") for r in rows)
    ax[1, 1].text(0, 1, "journal on tiny cells / wrapping faces\n\n" + text, va="top",
                  family="monospace", fontsize=8)
    plotting.save_png(fig, out / "stability.png")
    plt.close(fig)


def _observed_order(bins, errors) -> float:
    """The convergence order -d log(error) / d log(bins) over the two finest grids."""
    return float(-np.log(errors[-1] / errors[-2]) / np.log(bins[-1] / bins[-2]))


def _closing_set_probability(fractions) -> np.ndarray:
    """P_D^7 per size: the probability of a disk of each size with six neighbours of its own
    size (the neighbour set that closes exactly), for independent sizes drawn by number."""
    return np.asarray(fractions, float) ** 7


def write_section(doc: dict, path: Path, speed_accuracy: dict | None = None) -> str:
    """results/stability/section.md (markdown, relative links), from the stored numbers
    alone: this study's ``doc`` (summary.json) and, for the accuracy remarks, the
    speed–accuracy study's summary.json (``None``: not stated). Returns the text."""
    sa_rows = {r["setting"]: r for r in (speed_accuracy or {}).get("rows", [])
               if "error" not in r}
    dt_bias = ((speed_accuracy or {}).get("comparisons") or {}).get(
        "inc4e-06_dt0.4_float64_b8 - inc1e-06_dt0.1_float64_b8")
    sa_dts = sorted({r["dt_ratio"] for r in sa_rows.values()})
    lines = ["## Where methods fail (stability map)", "", "```sh",
             "python experiments/stability.py   # writes results/stability/", "```", "",
             "![stability map](stability.png)", ""]
    d = doc.get("dem_time_step")
    if d:
        b = d["boundary"]
        lines += [
            "### DEM time step against the critical one",
            "",
            f"`make_params` refuses dt above `Scene.stability_limit()` = "
            f"{b['stability_limit_checked']:.4f} t_c"
            + (" (2/√12: the rotational mode of a small disk with six contacts, the strictest "
               "plausible bound)" if abs(b["stability_limit_checked"] - 2 / np.sqrt(12)) < 1e-9
               else "") + ", before any step:",
            "",
            f"> {d['check_error']}",
            "",
            f"Past that check (`params._replace(dt=…)`), one of the paper's packings (the "
            f"reference's assembly 0, compacted, μ = 0.5, increment 1e-6) sheared for "
            f"{b['steps']} steps at each dt / t_c, then bisected: **stable at dt = "
            f"{_f(b['dt_ratio_stable'])} t_c, blows up at {_f(b['dt_ratio_blows_up'])} t_c** "
            f"({b['dt_ratio_blows_up'] / b['stability_limit_checked']:.2f} × the enforced "
            "limit). There the run stops with:" if b["dt_ratio_blows_up"] else
            "no blow-up found in the range scanned.",
            "",
            f"> {d['error']}" if d["error"] else "",
            "",
            "| dt / t_c | outcome | max kinetic energy per disk (every 256 steps) | steps run |",
            "|---|---|---|---|",
        ]
        for x in d["runs"]:
            ke = f"{max(x['kinetic_per_disk']):.2e}" if x["kinetic_per_disk"] else "—"
            out = (f"DEMError ({x['error']['quantity']}, step {x['error']['step']})"
                   if x["error"] else "ok")
            steps = x["error"]["step"] if x["error"] else x["steps"]
            lines.append(f"| {x['dt_ratio']:.4f} | {out} | {ke} | {steps} |")
        safe = [x for x in d["runs"] if not x["error"] and x["kinetic_per_disk"]]
        lo = min(safe, key=lambda x: x["dt_ratio"])
        hi = max(safe, key=lambda x: x["dt_ratio"])
        ratio = (b["dt_ratio_blows_up"] / b["stability_limit_checked"]
                 if b["dt_ratio_blows_up"] else float("nan"))
        failed = [x for x in d["runs"] if x["error"]]
        ke = {x["dt_ratio"]: max(x["kinetic_per_disk"]) for x in safe}
        rises = max(ke[hi["dt_ratio"]], 1e-300) > 10 * ke[lo["dt_ratio"]]
        text = ""
        if np.isfinite(ratio):
            text = (f"The measured boundary lies {100 * (ratio - 1):+.0f} % from the enforced "
                    "limit" + (": the enforced bound is close to the real one" if
                               abs(ratio - 1) < 0.1 else "") + ". ")
        text += (f"The energy {'rises' if rises else 'does not rise tenfold'} as dt approaches "
                 f"the boundary (max kinetic energy per disk {ke[lo['dt_ratio']]:.1e} at dt "
                 f"{lo['dt_ratio']:g}, {ke[hi['dt_ratio']]:.1e} at {hi['dt_ratio']:g}). ")
        if failed:
            kinds = sorted({x["error"]["quantity"] for x in failed})
            text += (f"Above the boundary the {' / '.join(kinds)} check stops every run within "
                     f"{max(x['error']['step'] for x in failed)} steps; the error names the "
                     "assembly, the step and the quantity. ")
        if sa_dts:
            below = max(sa_dts) < (b["dt_ratio_blows_up"] or np.inf) and max(
                sa_dts) < b["stability_limit_checked"]
            text += (f"The time steps of the speed–accuracy study ({min(sa_dts):g}–"
                     f"{max(sa_dts):g} t_c) lie {'below both' if below else 'not all below'}")
            top = max(sa_dts)
            if top in ke and 0.2 in ke:
                text += (f"; the max kinetic energy at {top:g} is {ke[top] / ke[0.2]:.1f}× that "
                         "at 0.2")
            text += ". "
        if dt_bias:
            m, se = dt_bias["nbar"]
            i_paper = sa_rows.get("inc1e-06_dt0.1_float64_b8", {}).get("inertial_number")
            text += ("Stable is not accurate: at dt 0.4 the critical-state n̄ differs by "
                     f"{m:+.3f} ± {se:.3f} at equal inertial number"
                     + (f" (I = {i_paper:.1e})" if i_paper else "")
                     + " (the speed–accuracy section). ")
        text += ("Close to the boundary the growth is slow, so the boundary is for this many "
                 "steps (a longer run could fail slightly lower).")
        lines += ["", text, ""]
        acc = d.get("accuracy")
        if acc:
            lines += [
                f"The accuracy boundary: above dt = {acc['dt_ratio_biased_above']:g} t_c "
                "(`granjax.dem.scene.ACCURACY_LIMIT`, from the speed–accuracy study) "
                "`make_params` runs but warns (`TimeStepBiasWarning`; at the limit itself: "
                + ("none" if acc["warning_at_limit"] is None else "a warning") + "):",
                "",
                f"> {acc['warning']}",
                "",
            ]
    n = doc["newton"]
    lines += ["### Newton on the dual, damped and undamped", "",
              f"Model I voids, n̄ over the whole feasible range ({NEWTON_POINTS} values), "
              f"starts at distance |λ0| from the origin in {NEWTON_DIRECTIONS} directions "
              "(`experiments/"
              "stability_map.py` holds the full sweep over starts and methods):", "",
              "| method | l_max | " + " | ".join(
                  f"|λ0| = {r:g}" for r in n["cases"][0]["radius"]) + " |",
              "|---|---|" + "---|" * len(n["cases"][0]["radius"])]
    for c in n["cases"]:
        lines.append(f"| {c['method']} | {c['l_max']} | " + " | ".join(
            f"{100 * f:.0f} %" for f in c["converged_fraction"]) + " |")
    lines += ["", f"Damped Newton: {n['boundary']['damped']}. Undamped Newton fails from "
              "starts as near as |λ0| = " + ", ".join(
                  f"{v} (l_max {k})" for k, v in
                  n["boundary"]["undamped_smallest_failing_start_radius"].items())
              + "; a failed solve with `throw=True` raises:", "", f"> {n['error']}", "",
              "and a target outside the support fails before any iteration:", "",
              f"> {n['infeasible_target_error']}", ""]
    t = doc["model2_transfer"]
    lines += ["### Model II: the transfer operator against its resolution", "",
              "max |P_n(transfer) − P_n(exact)| at μ = 0.5:", "",
              "| case | " + " | ".join(str(b) for b in t["cases"][0]["bins"]) + " | bins for "
              f"{t['tolerance']:g} |",
              "|---|" + "---|" * (len(t["cases"][0]["bins"]) + 1)]
    for c in t["cases"]:
        lines.append(f"| {c['case']} | " + " | ".join(f"{e:.1e}" for e in c["max_abs_error"])
                     + f" | {c['bins_for_tolerance'] or 'not reached'} |")
    import inspect

    default_bins = inspect.signature(entropy.packing_prior).parameters["bins"].default
    orders = {c["case"]: _observed_order(c["bins"], c["max_abs_error"]) for c in t["cases"]}
    first = all(abs(o - 1) < 0.2 for o in orders.values())
    at_default = {c["case"]: dict(zip(c["bins"], c["max_abs_error"], strict=True)).get(
        default_bins) for c in t["cases"]}
    probs = []
    for name, (_, f) in MIXTURES.items():
        if name in orders:
            probs.append(f"{np.max(_closing_set_probability(f)):.2g} for {name} (its "
                         f"commonest size, fraction {np.max(f):.2f})")
    paper_case = next((c for c in t["cases"] if c["case"].startswith("paper")), None)
    rare = min(at_default, key=lambda k: at_default[k] if at_default[k] is not None else np.inf)
    para = ("The error falls as 1/bins (first order) in every case once the grid is fine "
            if first else "The observed order over the two finest grids is " + ", ".join(
                f"{o:.2f} ({k})" for k, o in orders.items()) + "; ")
    para += ("(observed order over the two finest grids " + ", ".join(
        f"{o:.2f}" for o in orders.values()) + "), " if first else "")
    para += ("because every mixture contains a neighbour set that closes exactly: six disks of "
             "the inner disk's own size around it (Σθ = 2π), whose zero gap the transfer "
             "operator smears over one grid cell. Its constant scales with that set's "
             "probability, P_D^7: " + ", ".join(probs) + ".")
    if paper_case and at_default.get(paper_case["case"]) is not None:
        b_last, e_last = paper_case["bins"][-1], paper_case["max_abs_error"][-1]
        need = b_last * e_last / t["tolerance"]  # first order: error ∝ 1/bins
        para += (f" So on the paper's own mixture the transfer method is off by "
                 f"{at_default[paper_case['case']]:.1e} at the default {default_bins} bins and "
                 f"needs ~{need:.0e} bins for {t['tolerance']:g} (first order from the finest "
                 f"grid); the error at the default grid is smallest where that set is rare "
                 f"({rare}: {at_default[rare]:.1e}).")
    lines += ["", para + " "
              "`method='auto'` keeps exact enumeration for up to four sizes at the default "
              "n_cap, which avoids the issue for the paper's scene. The toolkit does not "
              "detect the smearing at run time (no error is raised: a stated, measured error "
              "is all it has); it refuses a grid that is too coarse and pre-knowledge it "
              "cannot honour:", "",
              f"> {t['error']}", "", f"> {t['mean_deficit_error']}", ""]
    j = doc["journal"]
    lines += ["### The journal on wrapping faces and tiny cells", "",
              "| graph | particles | contacts | faces (wrapping) | outcome |",
              "|---|---|---|---|---|"]
    for c in j["cases"]:
        out = c.get("outcome")
        if out == "journal":
            out = f"journal of {c['entries']} faces ({c['pseudo']} pseudo)"
        else:
            out = f"{out}: {c.get('error', '')}"
        lines.append(f"| {c['case']} | {c['particles']} | {c['contacts']} | "
                     f"{c.get('faces', '—')} ({c.get('wrapping_faces', '—')}) | {out} |")
    works = [c for c in j["cases"] if c.get("outcome") == "journal"]
    fails = [c for c in j["cases"] if c.get("outcome") != "journal"]
    smallest = min(works, key=lambda c: c["particles"]) if works else None
    para = (f"The smallest cell that works is {smallest['case']} ({smallest['particles']} "
            "particles): a pair that touches through two images is two contacts with "
            "different shifts, and the lifted graph is a proper tiling. " if smallest else
            "No cell gave a journal. ")
    if fails:
        para += ("Refused, with the messages above: " + "; ".join(
            f"{c['case']} ({c.get('faces', 0)} faces, {c.get('wrapping_faces', 0)} wrapping)"
            for c in fails) + ".")
        names = {c["case"] for c in fails}
        if "square 1x1" in names:
            para += (" A 1 × 1 cell (a disk touching only its own images) has no contact "
                     "i < j in the snapshot format, hence no edges and no real face.")
        if any(c.get("wrapping_faces") and c.get("faces") == c.get("wrapping_faces")
               for c in fails):
            para += " A ring that wraps the torus has only wrapping faces."
        para += (" `faces` reports them (`wrapping_faces`, `cellular`); every case of the "
                 "table returned.")
    lines += ["", para, ""]
    text = "\n".join(lines) + "\n"
    io.atomic_write_text(path, text)
    return text


def _f(x):
    return "—" if x is None else f"{x:.4f}"


def _speed_accuracy(results: Path) -> dict | None:
    """results/speed_accuracy/summary.json, if the study has been analysed."""
    import json

    f = results / "speed_accuracy" / "summary.json"
    return json.loads(f.read_text()) if f.exists() else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default=REFERENCE)
    ap.add_argument("--steps", type=int, default=Config.steps)
    ap.add_argument("--out", default=Config.out)
    ap.add_argument("--skip-dem", action="store_true", help="models and topology only")
    ap.add_argument("--section-only", action="store_true",
                    help="rewrite section.md (and the figure) from an existing summary.json")
    args = ap.parse_args(argv)
    if args.section_only:
        import json

        out = Path(args.out) / "stability"
        doc = json.loads((out / "summary.json").read_text())
        if "dem_time_step" in doc and "accuracy" not in doc["dem_time_step"]:
            # added after the DEM scan was run: the check itself needs no DEM run
            doc["dem_time_step"]["accuracy"] = accuracy_check()
            io.atomic_write_json(out / "summary.json", doc)
        _plot(doc, out)
        write_section(doc, out / "section.md", _speed_accuracy(Path(args.out)))
        return
    cfg = Config(reference=args.reference, steps=args.steps, out=args.out)
    out = Path(cfg.out) / "stability"
    doc = {"journal": journal(cfg), "model2_transfer": transfer(cfg), "newton": newton(cfg)}
    if not args.skip_dem:
        doc["dem_time_step"] = dem_time_step(cfg)
    doc = {k: doc[k] for k in ("dem_time_step", "newton", "model2_transfer", "journal")
           if k in doc}
    doc["config"] = dataclasses.asdict(cfg)
    io.atomic_write_json(out / "summary.json", doc)
    if "dem_time_step" in doc:
        _plot(doc, out)
    write_section(doc, out / "section.md", _speed_accuracy(Path(cfg.out)))
    print(f"wrote {out}/summary.json")


if __name__ == "__main__":
    main()
