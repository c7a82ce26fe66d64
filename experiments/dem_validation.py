"""DEM validation statistics of a biaxial run: a run folder -> summary.json + figure.

Reads a run folder written by ``granjax shear`` (or a LAMMPS run converted to the same files):

- ``history.csv`` (columns ``granjax.runs.HISTORY_COLUMNS``; one row per assembly per 1e-3 of
  strain) -- q/p and porosity against strain;
- the snapshots' topology: ``analysis/analysis.json`` of ``granjax analyze`` when present
  (``--analysis``), otherwise computed here from ``snapshots/*.npz`` with the same library
  calls (``granjax.topology``: iterated rattler removal, islands dropped);
- ``compaction.json`` and ``run.json`` when present (packing fraction, servo error).

Statistics, each per assembly and then mean ± standard error (std / sqrt(B), ddof = 1) over
the B assemblies:

- peak: the strain of the maximum of q/p (raw history rows) and that maximum;
- critical state: q/p and porosity averaged over the paper's snapshot window
  [--window-lo, --window-hi] = ``granjax.runs.WINDOW`` (16-25 %);
- onset of the critical state: the first strain from which the running mean (centred
  window --smooth = 0.02 of strain) stays within a band around the tail mean (tail
  [--tail-lo, end] = [0.20, 0.25]) up to the last strain where the window fits; the band
  is max(--band-std = 2 x the standard deviation of the raw values over the tail,
  --band-frac = 5 % of the change from the start to the tail mean); for q/p from its peak,
  for porosity from strain 0 (:func:`granjax.analysis.settle_strain`); the onset is the later
  of the two. Per assembly (mean ± s.e.) and on the batch-mean curve (jackknife standard
  error, :func:`granjax.analysis.jackknife_sem`: leave-one-assembly-out up to 20
  assemblies). The onset depends on this criterion (a 1-std band gives later, less stable
  onsets): quote it with its definition;
- topology of the snapshots at strains in the window: load-bearing coordination n̄ (rattlers
  and islands removed) and rattler fraction, per assembly pooled over its snapshots
  (n̄ = 2 ΣM / ΣN_lb), and pooled over all (the paper's ergodic average);
- the inertial number (history column) and, if present, the compacted state.

Run:  python experiments/dem_validation.py --run runs/paper8 --out results/dem_validation
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from granjax import io, lammps, runs
from granjax.analysis import jackknife_sem, mean_sem, settle_strain
from granjax.dem.scene import Scene
from granjax.runs import WINDOW


def mean_se(values) -> dict:
    """``{"mean", "se", "n"}`` of the finite values (:func:`granjax.analysis.mean_sem`), None
    where undefined (no value; one value for the standard error)."""
    v = np.asarray(values, dtype=float).ravel()
    n = int(np.isfinite(v).sum())
    mean, se = mean_sem(v)
    return {"mean": mean if n else None, "se": se if n > 1 else None, "n": n}


def onset(qp, por, strain, tail_lo, width, k_std=2.0, frac=0.05):
    """The critical-state onset of one q/p and porosity curve: :func:`granjax.analysis.
    settle_strain` of q/p from its peak and of the porosity from strain 0, the later of the
    two, and the standard deviations of both over the tail (strain >= ``tail_lo``)."""
    peak = int(np.argmax(qp))
    s_q = settle_strain(qp, strain, peak, tail_lo, width, k_std, frac)
    s_p = settle_strain(por, strain, 0, tail_lo, width, k_std, frac)
    tail = strain >= tail_lo - 1e-12
    return {
        "peak_index": peak,
        "onset_q_over_p": s_q,
        "onset_porosity": s_p,
        "onset": max(s_q, s_p),
        "fluct_q_over_p": float(qp[tail].std(ddof=1)),
        "fluct_porosity": float(por[tail].std(ddof=1)),
    }


def topology_entries(run: Path, analysis: Path | None) -> list[dict]:
    """Per snapshot: assembly, strain, particles, load_bearing, contacts, n̄, rattler fraction."""
    entries = []
    if analysis is not None and analysis.exists():
        for g in json.loads(analysis.read_text())["graphs"]:
            try:
                a, s = runs.parse_snapshot_name(g["source"])
            except ValueError:
                raise ValueError(f"{analysis}: unexpected snapshot name {g['source']!r}") from None
            entries.append(
                {
                    "assembly": a,
                    "strain": s,
                    **{
                        k: g[k]
                        for k in (
                            "particles",
                            "load_bearing",
                            "contacts",
                            "mean_coordination",
                            "rattler_fraction",
                        )
                    },
                }
            )
        return entries
    from granjax import topology

    for path in runs.snapshot_files(run):
        a, s = runs.parse_snapshot_name(path.name)
        graph = topology.load_bearing_graph(topology.read_snapshot(path))
        st = topology.graph_statistics(graph, topology.faces(graph))
        entries.append(
            {
                "assembly": a,
                "strain": s,
                "particles": st.particles,
                "load_bearing": st.load_bearing,
                "contacts": st.contacts,
                "mean_coordination": st.mean_coordination,
                "rattler_fraction": st.rattler_fraction,
            }
        )
    return entries


def window_entries(entries: list[dict], lo: float, hi: float) -> list[dict]:
    """The entries of snapshots at strains in [lo, hi]."""
    return [e for e in entries if lo - 1e-9 <= e["strain"] <= hi + 1e-9]


def pooled_by_assembly(entries: list[dict]) -> dict[int, list[int]]:
    """Per assembly: [particles, load-bearing particles, load-bearing contacts] summed over
    its snapshots (the counts behind n̄ = 2 ΣM / ΣN_lb and the rattler fraction)."""
    per_a: dict[int, list[int]] = {}
    for e in entries:
        d = per_a.setdefault(e["assembly"], [0, 0, 0])
        d[0] += e["particles"]
        d[1] += e["load_bearing"]
        d[2] += e["contacts"]
    return per_a


def per_assembly_topology(entries: list[dict]) -> tuple[list[float], list[float]]:
    """(n̄, rattler fraction) of each assembly, pooled over its snapshots in ``entries``."""
    per_a = pooled_by_assembly(entries)
    nbar = [2 * m / nlb if nlb else np.nan for _, nlb, m in per_a.values()]
    ratt = [1 - nlb / n for n, nlb, _ in per_a.values()]
    return nbar, ratt


def topology_summary(entries: list[dict], lo: float, hi: float) -> dict:
    sel = window_entries(entries, lo, hi)
    if not sel:
        return {"snapshots": 0}
    per_a = pooled_by_assembly(sel)
    nbar, ratt = per_assembly_topology(sel)
    tot = np.sum(list(per_a.values()), axis=0)
    return {
        "snapshots": len(sel),
        "strains": sorted({e["strain"] for e in sel}),
        "assemblies": len(per_a),
        "mean_coordination": mean_se(nbar),
        "rattler_fraction": mean_se(ratt),
        "pooled_mean_coordination": float(2 * tot[2] / tot[1]),
        "pooled_rattler_fraction": float(1 - tot[1] / tot[0]),
    }


def summarise(
    run: Path,
    analysis: Path | None,
    lo=WINDOW[0],
    hi=WINDOW[1],
    tail_lo=0.20,
    smooth=0.02,
    band_std=2.0,
    band_frac=0.05,
) -> dict:
    from granjax.analysis import read_curves

    cur = read_curves(run / runs.HISTORY)  # read by column names, last duplicate row kept
    strain, ids, qp, por = cur.strain, cur.assemblies, cur.q_over_p, cur.porosity
    win = (strain >= lo - 1e-9) & (strain <= hi + 1e-9)
    per = []
    for b, a in enumerate(ids):
        o = onset(qp[b], por[b], strain, tail_lo, smooth, band_std, band_frac)
        per.append(
            {
                "assembly": int(a),
                "peak_strain": float(strain[o["peak_index"]]),
                "peak_q_over_p": float(qp[b, o["peak_index"]]),
                "onset_strain": o["onset"],
                "onset_q_over_p_strain": o["onset_q_over_p"],
                "onset_porosity_strain": o["onset_porosity"],
                "critical_q_over_p": float(qp[b, win].mean()) if win.any() else None,
                "critical_porosity": float(por[b, win].mean()) if win.any() else None,
            }
        )
    mq, mp = qp.mean(0), por.mean(0)
    o = (
        onset(mq, mp, strain, tail_lo, smooth, band_std, band_frac)
        if strain[-1] >= tail_lo
        else None
    )
    jack = None
    if o is not None and ids.size > 2:  # jackknife s.e. of the batch-mean-curve statistics

        def kept(keep):
            x = onset(qp[keep].mean(0), por[keep].mean(0), strain, tail_lo, smooth, band_std,
                      band_frac)
            return {"peak_strain": strain[x["peak_index"]],
                    "peak_q_over_p": qp[keep].mean(0).max(), "onset_strain": x["onset"],
                    "onset_q_over_p_strain": x["onset_q_over_p"],
                    "onset_porosity_strain": x["onset_porosity"]}

        names = ("peak_strain", "peak_q_over_p", "onset_strain", "onset_q_over_p_strain",
                 "onset_porosity_strain")
        jack = {f"{name}_se": jackknife_sem(lambda k, name=name: kept(k)[name],
                                                     ids.size)
                for name in names}
    out = {
        "run": str(run),
        "assemblies": int(ids.size),
        "final_strain": float(strain[-1]),
        "inertial_number": mean_se(np.unique(cur.inertial_number)),
        "window": [lo, hi],
        "tail_from": tail_lo,
        "smooth_width": smooth,
        "band_std": band_std,
        "band_frac": band_frac,
        "peak_strain": mean_se([p["peak_strain"] for p in per]),
        "peak_q_over_p": mean_se([p["peak_q_over_p"] for p in per]),
        "onset_strain": mean_se([p["onset_strain"] for p in per]),
        "critical_q_over_p": mean_se([p["critical_q_over_p"] for p in per]),
        "critical_porosity": mean_se([p["critical_porosity"] for p in per]),
        "batch_mean_curve": None
        if o is None
        else {
            "peak_strain": float(strain[o["peak_index"]]),
            "peak_q_over_p": float(mq.max()),
            "onset_strain": o["onset"],
            "onset_q_over_p_strain": o["onset_q_over_p"],
            "onset_porosity_strain": o["onset_porosity"],
            "fluct_q_over_p": o["fluct_q_over_p"],
            "fluct_porosity": o["fluct_porosity"],
            "jackknife": jack,
        },
        "initial_porosity": mean_se(por[:, 0]),
        "per_assembly": per,
    }
    entries = topology_entries(run, analysis)
    out["topology_critical"] = topology_summary(entries, lo, hi)
    out["topology_compacted"] = topology_summary(entries, 0.0, 0.0)
    for name in (runs.COMPACTION, runs.RUN_RECORD):
        if (run / name).exists():
            data = json.loads((run / name).read_text())
            if name == runs.COMPACTION:
                out["compaction"] = {
                    k: mean_se([d[k] for d in data])
                    for k in (
                        "packing_fraction",
                        "contacts_per_disk",
                        "mean_overlap_over_mean_radius",
                        "pressure_over_target",
                        "steps",
                    )
                }
            else:
                out["servo_error_mean"] = data.get("servo_error_mean")
                out["servo_error_max"] = data.get("servo_error_max")
    return out, (strain, qp, por)


# --- the LAMMPS peer on the same scene (../shared/peers/lammps), converted to a run folder ---

PEER = Path(__file__).resolve().parents[2] / "shared" / "peers" / "lammps"
SNAPSHOT_STRAINS = (0.0, *Scene().snapshot_strains)


def lammps_shear_input(rate: float, targets: list[tuple[float, int]], record: int) -> str:
    """The peer's shear.in, plus: timestep reset, a history print every ``record`` steps, and
    segmented runs ending at each snapshot step with a ``run 0`` that writes the two dumps."""
    src = (PEER / "shear.in").read_text()
    head, tail = src.split("run               ${nsteps}")
    head = head.replace(
        "read_restart      ${restart}\n", "read_restart      ${restart}\nreset_timestep    0\n"
    )
    lines = [
        head,
        "compute           pid all property/local patom1 patom2 cutoff radius",
        "compute           pf all pair/local fx fy fz p1 p2 p3 p4 cutoff radius",
        f'fix               hist all print {record} "$(step) $(v_pxx:%.17g) $(v_pyy:%.17g)'
        ' $(v_phi:%.17g) $(v_zmean:%.17g) $(lx:%.17g) $(ly:%.17g)" file hist.txt screen no',
    ]
    done = 0
    for strain, step in targets:
        if step > done:
            lines.append(f"run               {step - done}")
            done = step
        tag = f"{strain:.5f}"
        lines += [
            f"dump              atoms all custom 1 atoms_{tag}.dump id radius x y",
            "dump_modify       atoms sort id format float %.17g",
            f"dump              pairs all local 1 pairs_{tag}.dump c_pid[1] c_pid[2] "
            "c_pf[1] c_pf[2] c_pf[3] c_pf[4] c_pf[5] c_pf[6] c_pf[7]",
            "dump_modify       pairs format float %.17g colname 1 patom1 colname 2 patom2 "
            "colname 3 fx colname 4 fy colname 5 fz colname 6 p1 colname 7 p2 colname 8 p3 "
            "colname 9 p4",
            "run               0",
            "undump            atoms",
            "undump            pairs",
        ]
    return "\n".join(lines) + "\n" + tail


def run_lammps(
    lmp: Path,
    work: Path,
    seeds,
    rate: float,
    dtfac: float,
    strain: float,
    snapshots=SNAPSHOT_STRAINS,
    record_strain: float = 1e-3,
) -> dict:
    """Compact (peer's prep.in) and shear (peer's shear.in + dumps) one assembly per seed, then
    write ``work/history.csv`` and ``work/snapshots/`` like ``granjax shear`` (the formats of
    ``granjax.runs``).

    ``rate`` is LAMMPS's true strain per step (``x trate``); the engineering strain after n
    steps is 1 - exp(-rate n), so snapshot steps are round(-ln(1 - s) / rate) and the history
    grid is every round(record_strain / rate) steps (the same steps for every assembly)."""
    import math
    import shutil
    import subprocess
    import time

    env = lammps.lammps_env(lmp)
    targets = sorted(
        {(s, int(round(-math.log1p(-s) / rate))) for s in snapshots if s <= strain + 1e-12},
        key=lambda t: t[1],
    )
    final = int(round(-math.log1p(-strain) / rate))
    if targets[-1][1] < final:
        targets.append((strain, final))
    record = max(1, int(round(record_strain / rate)))
    d_mean = Scene().mean_diameter  # the peer's mixture is the paper's
    dt = dtfac * math.sqrt(math.pi / 4)
    inertial_true = rate / dt * d_mean * math.sqrt(1.0 / 2e-4)
    rows, cost = [], []
    (work / runs.SNAPSHOTS).mkdir(parents=True, exist_ok=True)
    for k, seed in enumerate(seeds):
        d = work / f"a{k:03d}"
        d.mkdir(parents=True, exist_ok=True)
        for name in ("common.in", "prep.in"):
            shutil.copy(PEER / name, d / name)
        (d / "shear_val.in").write_text(lammps_shear_input(rate, targets, record))
        t0 = time.time()
        subprocess.run(
            [sys.executable, str(PEER / "gen_init.py"), "--seed", str(seed), "-o", "init.data"],
            cwd=d,
            check=True,
            env=env,
        )
        lammps.run_lammps(["-in", "prep.in"], lmp=lmp, cwd=d, log="prep.log",
                          variables={"dtfac": dtfac})
        t1 = time.time()
        lammps.run_lammps(["-in", "shear_val.in"], lmp=lmp, cwd=d, log="shear.log",
                          variables={"dtfac": dtfac, "nsteps": 0, "erate_step": rate})
        t2 = time.time()
        cost.append(
            {"assembly": k, "seed": int(seed), "prep_wall_s": t1 - t0, "shear_wall_s": t2 - t1}
        )
        h = np.loadtxt(d / "hist.txt", comments="#", ndmin=2)
        seen = set()
        for step, pxx, pyy, phi, z, _lx, _ly in h:
            if step in seen:
                continue
            seen.add(step)
            e = -math.expm1(-rate * step)
            rows.append(
                [
                    k,
                    round(e, 9),
                    pxx,
                    pyy,
                    0.5 * (pxx + pyy),
                    (pxx - pyy) / (pxx + pyy),
                    1 - phi,
                    z,
                    inertial_true,
                ]
            )
        for s, step in targets:
            if s not in snapshots:
                continue
            (snap,) = lammps.from_lammps(
                d / f"atoms_{s:.5f}.dump",
                d / f"pairs_{s:.5f}.dump",
                meta={
                    "assembly": k,
                    "seed": int(seed),
                    "strain": s,
                    "step": step,
                    "rate_true": rate,
                    "dtfac": dtfac,
                },
            )
            io.write_snapshot(work / runs.SNAPSHOTS / runs.snapshot_name(k, s), **snap)
    rows.sort(key=lambda r: (r[1], r[0]))
    runs.write_history(work / runs.HISTORY, np.array(rows).reshape(-1, len(runs.HISTORY_COLUMNS)))
    info = {
        "lmp": str(lmp),
        "seeds": list(map(int, seeds)),
        "rate_true_per_step": rate,
        "dtfac": dtfac,
        "dt": dt,
        "record_steps": record,
        "targets": targets,
        "inertial_number_true_rate": inertial_true,
        "cost": cost,
    }
    io.atomic_write_json(work / "lammps.json", info)
    return info


def figure(strain, qp, por, summary, path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    b = qp.shape[0]
    for ax, y, name in ((axes[0], qp, "q/p"), (axes[1], por, "porosity")):
        m, sd = y.mean(0), y.std(0, ddof=1) if b > 1 else np.zeros(y.shape[1])
        ax.fill_between(strain, m - sd, m + sd, alpha=0.3, label="± 1 std over assemblies")
        ax.fill_between(
            strain, m - sd / np.sqrt(b), m + sd / np.sqrt(b), alpha=0.5, label="± 1 s.e."
        )
        ax.plot(strain, m, lw=1.2, label=f"mean of {b} assemblies")
        ax.axvspan(*summary["window"], color="0.9", zorder=-1)
        ax.set_ylabel(name)
    bm = summary.get("batch_mean_curve")
    if bm:
        for ax in axes:
            ax.axvline(bm["peak_strain"], ls=":", c="k", lw=0.8)
            ax.axvline(bm["onset_strain"], ls="--", c="k", lw=0.8)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[1].set_xlabel("compressive strain 1 - Lx/Lx0")
    axes[0].set_title(
        f"{label}: I = {summary['inertial_number']['mean']:.2g} "
        "(dotted: peak, dashed: critical-state onset; grey: snapshot window)",
        fontsize=8,
    )
    buf = __import__("io").BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    io.atomic_write_bytes(path, buf.getvalue())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, required=True, help="run folder (history.csv, snapshots/)")
    p.add_argument("--out", type=Path, default=Path("results/dem_validation"))
    p.add_argument(
        "--analysis",
        type=Path,
        default=None,
        help="analysis.json of granjax analyze (default: RUN/analysis/analysis.json)",
    )
    p.add_argument("--label", default="granjax")
    p.add_argument("--window-lo", type=float, default=WINDOW[0])
    p.add_argument("--window-hi", type=float, default=WINDOW[1])
    p.add_argument("--tail-lo", type=float, default=0.20)
    p.add_argument("--smooth", type=float, default=0.02)
    p.add_argument("--band-std", type=float, default=2.0)
    p.add_argument("--band-frac", type=float, default=0.05)
    p.add_argument(
        "--lammps",
        type=Path,
        default=None,
        help="run the LAMMPS peer first (path of its lmp binary) into --run",
    )
    p.add_argument("--lammps-seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    p.add_argument(
        "--lammps-rate",
        type=float,
        default=1.25e-6,
        help="LAMMPS x trate per step (true strain); 1.25e-6 = granjax's true rate "
        "at strain 0.2 for increment 1e-6",
    )
    p.add_argument("--lammps-dtfac", type=float, default=0.1, help="dt in sqrt(m_min/kn)")
    p.add_argument("--lammps-strain", type=float, default=0.25)
    args = p.parse_args(argv)
    if args.lammps is not None:
        info = run_lammps(
            args.lammps,
            args.run,
            args.lammps_seeds,
            args.lammps_rate,
            args.lammps_dtfac,
            args.lammps_strain,
        )
        print(f"lammps: {json.dumps(info['cost'])}")
    analysis = args.analysis or args.run / "analysis" / "analysis.json"
    summary, (strain, qp, por) = summarise(
        args.run,
        analysis,
        args.window_lo,
        args.window_hi,
        args.tail_lo,
        args.smooth,
        args.band_std,
        args.band_frac,
    )
    summary["label"] = args.label
    summary["analysis"] = str(analysis) if analysis.exists() else "computed from snapshots"
    args.out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out / "summary.json", summary)
    figure(strain, qp, por, summary, args.out / "stress_porosity.png", args.label)
    t = summary["topology_critical"]

    def fmt(d, f="{:.4g}"):
        return (
            "n/a"
            if d["mean"] is None
            else (f.format(d["mean"]) + " ± " + ("n/a" if d["se"] is None else f.format(d["se"])))
        )

    print(
        f"{args.label}: {summary['assemblies']} assemblies to strain {summary['final_strain']},"
        f" I = {summary['inertial_number']['mean']:.3g}"
    )
    print(f"  peak q/p {fmt(summary['peak_q_over_p'])} at strain {fmt(summary['peak_strain'])}")
    print(
        f"  critical-state onset per assembly {fmt(summary['onset_strain'])}; batch-mean curve:"
        f" {json.dumps(summary['batch_mean_curve'])}"
    )
    print(
        f"  critical q/p {fmt(summary['critical_q_over_p'])}, porosity "
        f"{fmt(summary['critical_porosity'])}"
    )
    if t.get("snapshots"):
        print(
            f"  n̄ {fmt(t['mean_coordination'])} (pooled {t['pooled_mean_coordination']:.4f}),"
            f" rattlers {fmt(t['rattler_fraction'])} (pooled "
            f"{t['pooled_rattler_fraction']:.4f}) over {t['snapshots']} snapshots"
        )
    print(f"  -> {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
