"""Speed against accuracy of a critical-state study: wall-clock cost against the error of n̄,
the rattler fraction, q/p and P_n, over strain increment, time step, dtype and batch size.

Every setting shears the same packings (the strain-0 snapshots of ``--packings``, a
``granjax shear`` folder, rebuilt by :func:`granjax.packings.from_snapshots`: same seeds, no
compaction differences, no compaction cost) through :func:`granjax.dem.shear` to 25 % strain,
with snapshots at the paper's five strains; its statistics come from
:func:`granjax.analysis.run_statistics` (the implementation the reproduction uses) and its
errors are paired differences, assembly by assembly, against the reference setting (the
finest affordable: increment 1e-7, dt 0.1 t_c, float64, I = 9.2e-5, :data:`REFERENCE_SETTING`,
run by this study like every other). The I -> 0 fit of n̄ and the rattler fraction over the
increment series is :func:`granjax.analysis.quasistatic_limit`.

Two phases (one command each, the first resumable: a setting whose ``timing.json`` exists
is skipped):

  python experiments/speed_accuracy.py run [--settings NAME ...]   # shear, runs/<setting>/
  python experiments/speed_accuracy.py analyze                      # table, chart, section
  python experiments/speed_accuracy.py section                      # section.md from summary.json

Writes ``results/speed_accuracy/``: ``table.csv`` (one row per setting, the columns of
:data:`COLUMNS`), ``speed_accuracy.png``, ``limit.png`` (I -> 0), ``summary.json``,
``section.md``. Run it niced on a shared machine; wall seconds are of the shear stage only
(the packings are reused), compile time included, and the load average is recorded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

#: The packings every setting shears: the paper-increment validation run (8 x 676, seeds 0-7,
#: BENCHMARKS.md "DEM validation"), its strain-0 snapshots.
PACKINGS = "runs/paper8"
SNAPSHOTS = (0.16, 0.18, 0.20, 0.225, 0.25)
COLUMNS = ("setting", "increment", "dt_ratio", "inertial_number", "dtype", "assemblies",
           "wall_seconds", "error_nbar", "error_rattler", "error_q_over_p", "kl_pn", "pareto",
           "error_nbar_sem", "error_rattler_sem", "error_q_over_p_sem", "kl_pn_sem",
           "nbar", "rattler_fraction", "q_over_p", "load_average", "particle_steps", "paired")


@dataclasses.dataclass(frozen=True)
class Setting:
    increment: float
    dt_ratio: float = 0.1
    dtype: str = "float64"
    assemblies: int = 8

    @property
    def name(self) -> str:
        return f"inc{self.increment:.0e}_dt{self.dt_ratio:g}_{self.dtype}_b{self.assemblies}"

    def scene(self):
        from granjax.dem import Scene

        return Scene(increment=self.increment, dt_ratio=self.dt_ratio, dtype=self.dtype,
                     snapshot_strains=SNAPSHOTS)


#: The settings, cheapest first within each group (the run phase goes in this order).
SETTINGS = {
    s.name: s for s in [
        # the increment series at the default dt (the I -> 0 fit; 1e-7 is the reference)
        Setting(1e-4), Setting(4e-5), Setting(2e-5), Setting(1e-5),
        # the time step at increment 1e-5
        Setting(1e-5, dt_ratio=0.05), Setting(1e-5, dt_ratio=0.2), Setting(1e-5, dt_ratio=0.4),
        # dtype and batch size at increment 1e-5
        Setting(1e-5, dtype="float32"), Setting(1e-5, assemblies=4),
        Setting(1e-5, assemblies=2),
        # finer increments
        Setting(4e-6), Setting(4e-6, dt_ratio=0.4),
        # the paper increment's I at half its steps (dt 0.2), and below it at dt 0.4 (batches of 4)
        Setting(2e-6, dt_ratio=0.2, assemblies=4),
        Setting(2e-6, dt_ratio=0.4, assemblies=4),
        Setting(2e-6, assemblies=4),
        # the paper's increment, float64 and float32; the reference (I = 9.2e-5)
        Setting(1e-6), Setting(1e-6, dtype="float32"), Setting(1e-7),
    ]
}
#: Time steps whose statistics differ from those of dt 0.1 t_c at the same I (measured by this
#: study: increment 4e-6 with dt 0.4 t_c, I = 9.2e-4, gives n̄ +0.22 against increment 1e-6
#: at dt 0.1): excluded from the Pareto front and the I -> 0 fits, shown in the chart.
BIASED_DT_RATIOS = (0.4,)
#: The reference: the finest setting (lowest I, float64), 2.5e6 steps per assembly.
REFERENCE_SETTING = Setting(1e-7)
#: The paper's increment at the default dt (the same-I comparison of the dt findings).
PAPER_SETTING = Setting(1e-6)


def run_setting(setting: Setting, runs: Path, packings_from: str = PACKINGS) -> dict:
    """Shear one setting from the packings of ``packings_from``; writes
    runs/<name>/timing.json."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import io, packings
    from granjax.dem import DEMError, shear

    scene = setting.scene()
    files = [p for _, p in packings.strain_zero_files(packings_from)][: setting.assemblies]
    asm = packings.from_snapshots(scene, files)
    out = runs / setting.name
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    try:
        res = shear(scene, asm, snapshots=SNAPSHOTS, out=out, progress=False)
    except DEMError as e:  # a failed setting is a result too (the stability map's subject)
        timing = {"setting": dataclasses.asdict(setting), "error": str(e),
                  "wall_seconds": time.perf_counter() - t0}
        io.atomic_write_json(out / "timing.json", timing)
        return timing
    wall = time.perf_counter() - t0
    timing = {
        "setting": dataclasses.asdict(setting), "wall_seconds": wall,
        "steps": int(round(scene.strain / scene.increment)),
        "load_average_start": load0, "load_average_end": os.getloadavg()[0],
        "inertial_number": float(res.inertial_number[0]), "seeds": list(asm.seeds),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    io.atomic_write_json(out / "timing.json", timing)
    return timing


def main_run(args) -> None:
    runs = Path(args.runs)
    names = args.settings or list(SETTINGS)
    for name in names:
        s = SETTINGS[name]
        if (runs / name / "timing.json").exists():
            print(f"{name}: done, skipped", flush=True)
            continue
        t = run_setting(s, runs, args.packings)
        if "error" in t:
            print(f"{name}: FAILED after {t['wall_seconds']:.1f} s: {t['error']}", flush=True)
            continue
        print(f"{name}: {t['wall_seconds']:.1f} s, I = {t['inertial_number']:.3g}, load "
              f"{t['load_average_start']:.1f}-{t['load_average_end']:.1f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="phase", required=True)
    r = sub.add_parser("run", help="shear the settings (skips finished ones)")
    r.add_argument("--settings", nargs="*", choices=sorted(SETTINGS))
    a = sub.add_parser("analyze", help="table, chart and section from the runs")
    sec = sub.add_parser("section", help="rewrite section.md from summary.json alone (no run)")
    sec.add_argument("--out", default="results")
    for p in (r, a):
        p.add_argument("--runs", default="results/speed_accuracy/runs")
        p.add_argument("--packings", default=PACKINGS,
                       help="granjax shear folder whose strain-0 snapshots every setting shears")
        p.add_argument("--out", default="results")
    a.add_argument("--reference-run", type=Path, default=None,
                   help="a shear folder at the reference setting (default: runs/<reference>)")
    args = ap.parse_args(argv)
    if args.phase == "section":
        section_from_summary(Path(args.out))
        print(f"wrote {args.out}/speed_accuracy/section.md")
    elif args.phase == "run":
        from granjax.cli import use_host_devices

        use_host_devices()  # as granjax shear: one CPU device per core, before JAX starts
        main_run(args)
    else:
        main_analyze(args)


def _paired(x: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the per-assembly differences x - ref (same seeds)."""
    from granjax.analysis import mean_sem

    return mean_sem(np.asarray(x, float) - np.asarray(ref, float)[: len(x)])


def _difference(x, ref, paired: bool) -> tuple[float, float]:
    """x - ref: paired (the same packings, assembly by assembly) or of the means (the two
    standard errors combined in quadrature)."""
    from granjax.analysis import mean_sem

    if paired:
        return _paired(x, ref)
    (mx, sx), (mr, sr) = mean_sem(np.asarray(x, float)), mean_sem(np.asarray(ref, float))
    return mx - mr, float(np.hypot(sx, sr))


def _kl(stats, ref_dist: np.ndarray) -> tuple[float, float]:
    """KL(P_n of the setting || P_n of the reference) and its jackknife s.e. over the
    setting's assemblies."""
    from granjax.analysis import jackknife_sem, kl_divergence

    b = stats.coordination_counts.shape[0]
    kl = kl_divergence(stats.coordination_distribution(), ref_dist)
    sem = jackknife_sem(lambda k: kl_divergence(stats.coordination_distribution(k), ref_dist), b)
    return kl, sem


def pareto_front(cost, error) -> np.ndarray:
    """(K,) bool: not dominated (another point at most as costly and at most as wrong, and
    better in one of the two). NaN errors are never on the front."""
    cost, error = np.asarray(cost, float), np.abs(np.asarray(error, float))
    out = np.zeros(cost.size, bool)
    for k in range(cost.size):
        if not np.isfinite(error[k]):
            continue
        dom = (cost <= cost[k]) & (error <= error[k]) & ((cost < cost[k]) | (error < error[k]))
        out[k] = not np.any(dom & np.isfinite(error))
    return out


def same_packings(run_a, run_b) -> bool:
    """Whether two shear folders start from the same packings (their strain-0 snapshots:
    the same assemblies, positions equal to 1e-12 of the cell)."""
    from granjax import packings

    fa, fb = packings.strain_zero_files(run_a), packings.strain_zero_files(run_b)
    n = min(len(fa), len(fb))
    if n == 0:
        return False
    for (_, a), (_, b) in zip(fa[:n], fb[:n], strict=True):
        with np.load(a) as za, np.load(b) as zb:
            if za["positions"].shape != zb["positions"].shape or not np.allclose(
                    za["positions"], zb["positions"], rtol=0, atol=1e-12 * za["box"].max()):
                return False
    return True


def reference_timing(ref_dir: Path) -> dict:
    """The reference's timing: its ``timing.json`` (run by this study) or, for a run of
    ``granjax reproduce`` (``runs/<run>/part_NNN/done.json``), the sum of its parts' walls."""
    t = ref_dir / "timing.json"
    if t.exists():
        return json.loads(t.read_text())
    parts = sorted(ref_dir.glob("part_*/done.json"))
    if not parts:
        raise FileNotFoundError(f"the reference {ref_dir} has neither timing.json nor "
                                "part_*/done.json: run the reference setting first (or pass a "
                                "finished `granjax reproduce` run as --reference-run)")
    wall = sum(json.loads(p.read_text())["wall_seconds"] for p in parts)
    return {"wall_seconds": wall, "load_average_start": float("nan"),
            "load_average_end": float("nan"), "source": str(ref_dir)}


def table_rows(runs: Path, reference_run: Path | None = None, packings_from: str = PACKINGS
               ) -> tuple[list[dict], dict]:
    """Rows of the table (reference first) and the statistics per setting.

    The reference is ``runs/<REFERENCE_SETTING>`` or ``reference_run`` (a shear folder at
    the reference setting, e.g. the 1e-7 run of ``granjax reproduce --scale paper``). Errors
    are paired differences where the reference starts from the settings' packings, otherwise
    differences of the means with the two standard errors combined (and ``paired`` false).

    Raises:
      FileNotFoundError: the reference has not been run.
    """
    from granjax.analysis import mean_sem, run_statistics

    ref_dir = Path(reference_run) if reference_run else runs / REFERENCE_SETTING.name
    ref_timing = reference_timing(ref_dir)
    ref = run_statistics(ref_dir)
    ref_dist = ref.coordination_distribution()
    paired = same_packings(ref_dir, packings_from)
    settings = [(REFERENCE_SETTING, ref_dir, ref_timing)]
    for name, s in SETTINGS.items():
        t = runs / name / "timing.json"
        if s != REFERENCE_SETTING and t.exists():
            timing = json.loads(t.read_text())
            settings.append((s, runs / name, timing))
    rows, stats_by = [], {}
    for s, folder, timing in settings:
        if "error" in timing:
            rows.append({"setting": s.name, "increment": s.increment, "dt_ratio": s.dt_ratio,
                         "inertial_number": s.scene().inertial_number(), "dtype": s.dtype,
                         "assemblies": s.assemblies, "wall_seconds": timing["wall_seconds"],
                         "error": timing["error"]})
            continue
        st = ref if s == REFERENCE_SETTING else run_statistics(folder)
        stats_by[s.name] = st
        en, en_s = _difference(st.mean_coordination, ref.mean_coordination, paired)
        er, er_s = _difference(st.rattler_fraction, ref.rattler_fraction, paired)
        eq, eq_s = _difference(st.q_over_p, ref.q_over_p, paired)
        kl, kl_s = _kl(st, ref_dist)
        if st is ref:  # zero by definition; its _sem columns carry the reference's own s.e.
            en_s, er_s, eq_s = (mean_sem(x)[1] for x in (ref.mean_coordination,
                                                         ref.rattler_fraction, ref.q_over_p))
        rows.append({
            "setting": s.name, "increment": s.increment, "dt_ratio": s.dt_ratio,
            "inertial_number": float(st.inertial_number[0]), "dtype": s.dtype,
            "assemblies": s.assemblies, "wall_seconds": float(timing["wall_seconds"]),
            "error_nbar": en, "error_rattler": er, "error_q_over_p": eq, "kl_pn": kl,
            "error_nbar_sem": en_s, "error_rattler_sem": er_s, "error_q_over_p_sem": eq_s,
            "kl_pn_sem": kl_s, "nbar": mean_sem(st.mean_coordination)[0],
            "rattler_fraction": mean_sem(st.rattler_fraction)[0],
            "q_over_p": mean_sem(st.q_over_p)[0],
            "paired": bool(paired or st is ref),
            "load_average": 0.5 * (timing.get("load_average_start", np.nan)
                                   + timing.get("load_average_end", np.nan)),
            # the machine-independent cost: assemblies x disks x steps
            "particle_steps": float(s.assemblies * s.scene().n_disks
                                    * round(s.scene().strain / s.increment)),
        })
    ok = [r for r in rows if "error" not in r]
    valid = [r for r in ok if r["dt_ratio"] not in BIASED_DT_RATIOS]
    front = pareto_front([r["wall_seconds"] for r in valid], [r["error_nbar"] for r in valid])
    for r in ok:
        r["pareto"] = False
    for r, f in zip(valid, front, strict=True):
        r["pareto"] = bool(f)
    return rows, stats_by


def write_table(rows: list[dict], path: Path) -> None:
    from granjax import io

    lines = [",".join(COLUMNS)]
    for r in rows:
        if "error" in r:
            continue
        vals = []
        for c in COLUMNS:
            v = r.get(c, "")
            vals.append(str(v).lower() if isinstance(v, bool) else (
                repr(float(v)) if isinstance(v, float) else str(v)))
        lines.append(",".join(vals))
    io.atomic_write_text(path, "\n".join(lines) + "\n")


def limit_fits(rows: list[dict], stats_by: dict) -> dict:
    """I -> 0 fits of n̄, the rattler fraction and q/p: the increment series at dt 0.1 t_c
    (float64, >= 4 assemblies, the reference included; the batch-size runs at the quick
    scale's increment are one more I = 9.2e-3 point each), and every float64 setting of >= 4
    assemblies with I <= 1e-2 and a dt not in :data:`BIASED_DT_RATIOS`."""
    from granjax.analysis import quasistatic_limit

    out = {}
    ok = [r for r in rows if "error" not in r and r["dtype"] == "float64"
          and r["assemblies"] >= 4 and r["dt_ratio"] not in BIASED_DT_RATIOS]
    series = [r for r in ok if r["dt_ratio"] == 0.1]
    for label, sel in (("increment series (dt 0.1)", series),
                       ("dt <= 0.2, I <= 1e-2", [r for r in ok if r["inertial_number"] <= 1e-2]),
                       ):
        if len(sel) < 4:
            continue
        inertial = [r["inertial_number"] for r in sel]
        out[label] = {
            "settings": [r["setting"] for r in sel],
            "mean_coordination": quasistatic_limit(
                inertial, [stats_by[r["setting"]].mean_coordination for r in sel]).to_dict(),
            "rattler_fraction": quasistatic_limit(
                inertial, [stats_by[r["setting"]].rattler_fraction for r in sel]).to_dict(),
            "q_over_p": quasistatic_limit(
                inertial, [stats_by[r["setting"]].q_over_p for r in sel]).to_dict(),
        }
    return out


#: The coarse setting the dt, dtype and batch-size findings are measured at (I = 9.2e-3).
BASE_SETTING = Setting(1e-5)


def _scale_of(r: dict) -> str | None:
    """The name of today's scale (:data:`granjax.scales.SCALES`) whose main run uses this row's
    increment, dt and dtype, or None."""
    from granjax.scales import SCALES

    for name, q in SCALES.items():
        if (r["increment"] == q.increment and r["dt_ratio"] == q.dt_ratio
                and r["dtype"] == q.dtype):
            return name
    return None


def scale_numbers(rows: list[dict]) -> list[dict]:
    """For each of today's scales: its main run's I (:meth:`granjax.dem.Scene.inertial_number`
    of its increment and dt) and the rows of this study at that I (dt not biased), cheapest
    first: what the study measured of the scale's accuracy."""
    from granjax.dem import Scene
    from granjax.scales import SCALES

    out = []
    for name, q in SCALES.items():
        i = Scene(increment=q.increment, dt_ratio=q.dt_ratio).inertial_number()
        same = sorted([r for r in rows if "error" not in r and r["dt_ratio"] not in
                       BIASED_DT_RATIOS and abs(r["inertial_number"] / i - 1) < 1e-3],
                      key=lambda r: r["wall_seconds"])
        out.append({"scale": name, "assemblies": q.assemblies, "increment": q.increment,
                    "dt_ratio": q.dt_ratio, "dtype": q.dtype, "inertial_number": i,
                    "rows": same})
    return out


def plot_chart(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granjax import plotting

    ok = [r for r in rows if "error" not in r]
    ref_row = next(r for r in ok if r["setting"] == REFERENCE_SETTING.name)
    ref_sem = {m: ref_row[m + "_sem"] for m in ("error_nbar", "error_rattler",
                                                 "error_q_over_p", "kl_pn")}
    metrics = [("error_nbar", "|error of n̄|"), ("error_rattler", "|error of rattler fraction|"),
               ("error_q_over_p", "|error of q/p|"), ("kl_pn", "KL(P_n || P_n ref)")]
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), constrained_layout=True)
    groups = {"increment (dt 0.1)": "o", "dt_ratio": "s", "dt 0.4 (biased, off the front)": "X",
              "float32": "D", "assemblies": "^", "reference": "*"}

    def group(r):
        if r["setting"] == REFERENCE_SETTING.name:
            return "reference"
        if r["dt_ratio"] in BIASED_DT_RATIOS:
            return "dt 0.4 (biased, off the front)"
        if r["dtype"] == "float32":
            return "float32"
        if r["assemblies"] != 8:
            return "assemblies"
        if r["dt_ratio"] != 0.1:
            return "dt_ratio"
        return "increment (dt 0.1)"

    for ax, (m, label) in zip(axes.ravel(), metrics, strict=True):
        for g, marker in groups.items():
            sel = [r for r in ok if group(r) == g]
            if not sel:
                continue
            x = [r["wall_seconds"] for r in sel]
            # the reference's own error is zero by definition: plot its standard error
            # (the noise floor below which no error here is resolved)
            y = [max(abs(r[m]) if g != "reference" else r[m + "_sem"], 1e-5) for r in sel]
            e = [r[m + "_sem"] if g != "reference" else 0.0 for r in sel]
            ax.errorbar(x, y, yerr=np.nan_to_num(np.asarray(e, float)), fmt=marker,
                        label=g, ms=8 if g != "reference" else 14, capsize=2)
            for r, xx, yy in zip(sel, x, y, strict=True):
                ax.annotate(f"{r['increment']:.0e}/{r['dt_ratio']:g}"
                            + ("" if r["assemblies"] == 8 else f"/b{r['assemblies']}"),
                            (xx, yy), fontsize=6, xytext=(3, 3), textcoords="offset points")
        front = sorted([r for r in ok if r["pareto"]], key=lambda r: r["wall_seconds"])
        floor = ref_sem[m]
        ax.plot([r["wall_seconds"] for r in front],
                [max(abs(r[m]), floor) for r in front], "k-", lw=0.8, alpha=0.6,
                label="Pareto front (n̄)")
        ax.axhline(floor, color="0.5", ls=":", lw=1, label="reference s.e. (noise floor)")
        for r in ok:
            if _scale_of(r):
                ax.plot([r["wall_seconds"]], [max(abs(r[m]), 1e-5)], "o", ms=16, mfc="none",
                        mec="r", mew=1.5, label=f"{_scale_of(r)} scale's setting")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall seconds of the shear stage (8 x 676 unless marked; 2 CPU cores)",
                      fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("speed against accuracy (labels: increment / dt_ratio); errors against the "
                 f"reference, increment {REFERENCE_SETTING.increment:g}, dt 0.1, float64, I = "
                 f"{ref_row['inertial_number']:.2g}", fontsize=10)
    plotting.save_png(fig, path)
    plt.close(fig)


def plot_limit(fits: dict, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granjax import plotting

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    ok = [r for r in rows if "error" not in r and r["dtype"] == "float64"
          and r["assemblies"] >= 4]
    key = "increment series (dt 0.1)"
    for ax, (m, label) in zip(axes, (("mean_coordination", "n̄"),
                                     ("rattler_fraction", "rattler fraction"),
                                     ("q_over_p", "q/p")), strict=True):
        if key in fits:
            f = fits[key][m]
            inert = np.asarray(f["inertial_number"])
            ax.errorbar(inert, f["mean"], yerr=f["sem"], fmt="o", label="dt 0.1 series")
            grid = np.geomspace(1e-5, inert.max(), 100)
            ax.plot(grid, f["x0"] + f["a"] * grid ** f["b"], "-",
                    label=f"x0 + a I^b: x0 = {f['x0']:.3f} ± {f['x0_sem']:.3f}, b = {f['b']:.2f}")
        other = [r for r in ok if r["dt_ratio"] != 0.1]
        col = {"mean_coordination": "nbar", "rattler_fraction": "rattler_fraction",
               "q_over_p": "q_over_p"}[m]
        ax.plot([r["inertial_number"] for r in other], [r[col] for r in other], "s",
                label="other dt (not fitted)")
        ax.set_xscale("log")
        ax.set_xlabel("inertial number I")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    plotting.save_png(fig, path)
    plt.close(fig)


def _fmt(x, digits=3):
    return "—" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def write_section(rows: list[dict], fits: dict, path: Path, comparisons: dict | None = None,
                  stability: dict | None = None) -> str:
    """results/speed_accuracy/section.md, the report's section (markdown, relative links),
    from the stored numbers alone: the table's ``rows``, the I -> 0 ``fits``, the paired
    same-I ``comparisons`` (:func:`same_i_comparisons`) and the stability study's
    ``dem_time_step`` record (its boundary; ``None``: not stated). Returns the text."""
    from granjax import io, paper

    ok = [r for r in rows if "error" not in r]
    by = {r["setting"]: r for r in ok}
    ref = by[REFERENCE_SETTING.name]
    base = by.get(BASE_SETTING.name)
    lines = [
        "## Speed against accuracy",
        "",
        "```sh",
        "python experiments/speed_accuracy.py run       # shears every setting (resumable)",
        "python experiments/speed_accuracy.py analyze   # table.csv, speed_accuracy.png, "
        "limit.png, section.md",
        "python experiments/speed_accuracy.py section   # section.md again from summary.json",
        "```",
        "",
        f"Every setting shears the same {ref['assemblies']} packings (seeds 0–"
        f"{ref['assemblies'] - 1} of the paper-increment "
        "validation run, rebuilt from its strain-0 snapshots by "
        "`granjax.packings.from_snapshots`, so no setting pays for or differs by compaction) "
        f"to {100 * REFERENCE_SETTING.scene().strain:.0f} % strain, with snapshots at the "
        f"paper's {len(SNAPSHOTS)} strains in {100 * min(SNAPSHOTS):.0f}–"
        f"{100 * max(SNAPSHOTS):.0f} %. Statistics are "
        "`granjax.analysis.run_statistics` (the reproduction's code); errors are differences "
        "against the reference setting "
        f"(`{REFERENCE_SETTING.name}`: increment {REFERENCE_SETTING.increment:g}, dt 0.1 t_c, "
        f"float64, I = {ref['inertial_number']:.2g}, {ref['assemblies']} assemblies, "
        f"{round(REFERENCE_SETTING.scene().strain / REFERENCE_SETTING.increment):,} steps each: "
        "the finest run affordable here"
        + ("; the same packings, so the differences are paired, assembly by assembly"
           if all(r.get("paired", True) for r in ok) else
           "; run by `granjax reproduce --scale paper` on its own packings (the same seeds, "
           "another compaction), so the differences are of the means with both standard errors "
           "combined, not paired; the other settings' differences among themselves (the "
           "same-I comparisons below) are paired")
        + "), mean ± standard error; KL is KL(P_n ‖ P_n of the reference), jackknife s.e. The "
        "reference's own standard errors (n̄ ± "
        f"{ref['error_nbar_sem']:.4f}, rattlers ± {ref['error_rattler_sem']:.4f}, q/p ± "
        f"{ref['error_q_over_p_sem']:.4f}) are the noise floor: smaller errors are not resolved.",
        "",
        "Cost is the wall time of the shear stage on two CPU cores (2 host devices, the "
        "default engine; compile included; packings reused), the runs one after the other "
        "(the machine's load during the runs is in table.csv and BENCHMARKS.md). The table's "
        "`particle_steps` "
        "(assemblies × disks × steps) is the machine-independent cost. The cost of a run is "
        "set by its number of steps (strain / increment) and batch size; dt does not enter it.",
        "",
        "![speed against accuracy](speed_accuracy.png)",
        "",
        "| setting | increment | dt/t_c | I | dtype | B | wall s | Δn̄ | Δrattlers | "
        "Δq/p | KL(P_n) | Pareto |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(ok, key=lambda r: r["wall_seconds"]):
        lines.append(
            f"| {r['setting']}{' (reference)' if r is ref else ''}"
            f"{f' ({_scale_of(r)} scale)' if _scale_of(r) else ''} | {r['increment']:g} | "
            f"{r['dt_ratio']:g} | {r['inertial_number']:.2g} | {r['dtype']} | "
            f"{r['assemblies']} | {r['wall_seconds']:.0f} | "
            f"{r['error_nbar']:+.3f} ± {r['error_nbar_sem']:.3f} | "
            f"{r['error_rattler']:+.3f} ± {r['error_rattler_sem']:.3f} | "
            f"{r['error_q_over_p']:+.4f} ± {r['error_q_over_p_sem']:.4f} | "
            f"{r['kl_pn']:.2g} ± {_fmt(r['kl_pn_sem'], 1)} | {'**yes**' if r['pareto'] else ''} |")
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['setting']} | {r['increment']:g} | {r['dt_ratio']:g} | "
                         f"{r['inertial_number']:.2g} | {r['dtype']} | {r['assemblies']} | "
                         f"{r['wall_seconds']:.0f} | | failed: {r['error']} | | | | |")
    lines += ["", "Pareto: not dominated in (wall seconds, |Δn̄|) among the settings at a "
              f"resolved time step (dt not in {list(BIASED_DT_RATIOS)}, see below); n̄ is the "
              "statistic the paper is about.", ""]
    lines += _findings(by, ref, base, comparisons or {}, stability)
    lines += _scales_findings(rows, ref)
    lines += ["", "### The quasi-static limit I → 0", "",
              "x0 + a I^b with b free (three parameters, weighted least squares, its s.e. as "
              "stored by the analyze phase), and beside it x0 of "
              "`granjax.analysis.limit_estimate` (the reports' estimator: b fixed by a model "
              "comparison, its profile and the model-form systematic in the s.e.) from the "
              "same runs' values and s.e.:", "",
              "| fit | runs | n̄ at I → 0 | rattlers at I → 0 | q/p at I → 0 | n̄, reports' "
              "estimator |",
              "|---|---|---|---|---|---|"]

    def cell(f, m):
        return f"{f[m]['x0']:.3f} ± {f[m]['x0_sem']:.3f} (b = {f[m]['b']:.2f})"

    for k, f in fits.items():
        inert = f["mean_coordination"]["inertial_number"]
        lines.append(f"| {k} | {len(f['settings'])} (I {min(inert):.1e}–{max(inert):.1e}) | "
                     f"{cell(f, 'mean_coordination')} | {cell(f, 'rattler_fraction')} | "
                     f"{cell(f, 'q_over_p')} | {_estimate_cell(f['mean_coordination'])} |")
    lines += ["", "![I -> 0](limit.png)", ""]
    series = fits.get("increment series (dt 0.1)")
    other = fits.get("dt <= 0.2, I <= 1e-2")
    if series:
        n0 = series["mean_coordination"]

        def spread(m):
            if not other:
                return ""
            return (f" ({series[m]['x0']:.3f} from the dt 0.1 series, {other[m]['x0']:.3f} from "
                    "the runs at I ≤ 1e-2)")

        robust = [m for m in ("mean_coordination", "rattler_fraction", "q_over_p")
                  if other and abs(series[m]["x0"] - other[m]["x0"])
                  <= 2 * np.hypot(series[m]["x0_sem"], other[m]["x0_sem"])]
        names = {"mean_coordination": "n̄", "rattler_fraction": "the rattler fraction",
                 "q_over_p": "q/p"}
        lo_i, hi_i = min(n0["inertial_number"]), max(n0["inertial_number"])
        edge = n0["b"] < 0.1 + 1e-3 or n0["b"] > 3.0 - 1e-3
        lines += [
            f"Over the dt 0.1 series (I = {lo_i:.1e} to {hi_i:.1e}, "
            f"{np.log10(hi_i / lo_i):.1f} decades) the fit of n̄ puts b at {n0['b']:.2f} and "
            f"x0 at {n0['x0']:.3f} ± {n0['x0_sem']:.3f}"
            + (" — b at the edge of its range: the data do not determine the power law, and "
               "x0 is not a measurement. " if edge else ". ")
            + "How much x0 depends on which runs enter it: x0 of n̄"
            + spread("mean_coordination") + ", of the rattler fraction"
            + spread("rattler_fraction") + ", of q/p" + spread("q_over_p") + ". "
            + ("Only " + " and ".join(names[m] for m in robust)
               + (" agrees" if len(robust) == 1 else " agree") + " between the two "
               "within 2 s.e." if robust and len(robust) < 3 else
               "All three agree between the two within 2 s.e." if robust else
               "None agrees between the two within 2 s.e.")
            + f" The paper's n̄ = {paper.MEAN_COORDINATION} (at its unstated I) is "
            f"{paper.MEAN_COORDINATION - ref_nbar(fits, series):+.2f}"
            f" from the reference (I = {lo_i:.1e}). The reproduction's own I → 0 series "
            "(`granjax.scales`, `granjax reproduce`) uses the reports' estimator (last column).",
            ""]
    text = "\n".join(lines) + "\n"
    io.atomic_write_text(path, text)
    return text


def _estimate_cell(fit: dict) -> str:
    """x0 ± total s.e. (b, dof) of :func:`granjax.analysis.limit_estimate` from a stored fit's
    runs."""
    from granjax import analysis

    try:
        e = analysis.limit_estimate(fit["inertial_number"], fit["mean"], fit["sem"])
    except ValueError as err:
        return f"— ({err})"
    return f"{e.x0:.3f} ± {e.total_se:.3f} (b = {e.exponent:g}, {e.dof} dof)"


def ref_nbar(fits: dict, series: dict) -> float:
    """n̄ of the lowest-I run of a fit (the reference in the dt 0.1 series)."""
    f = series["mean_coordination"]
    return float(f["mean"][int(np.argmin(f["inertial_number"]))])


def _row(r: dict | None, m: str = "error_nbar", digits: int = 3) -> str:
    if r is None:
        return "(not run)"
    return f"{r[m]:+.{digits}f} ± {r[m + '_sem']:.{digits}f}"


#: The paired same-I comparisons the section states: (setting a, setting b), a - b.
COMPARISONS = (
    ("inc4e-06_dt0.4_float64_b8", "inc1e-06_dt0.1_float64_b8"),
    ("inc2e-06_dt0.2_float64_b4", "inc1e-06_dt0.1_float64_b8"),
    ("inc1e-05_dt0.1_float32_b8", "inc1e-05_dt0.1_float64_b8"),
    ("inc1e-06_dt0.1_float32_b8", "inc1e-06_dt0.1_float64_b8"),
)
_STATS = (("nbar", "mean_coordination"), ("rattler_fraction", "rattler_fraction"),
          ("q_over_p", "q_over_p"))


def same_i_comparisons(stats_by: dict) -> dict:
    """Paired differences a - b (the same packings, assembly by assembly; b cut to a's
    assemblies) of :data:`COMPARISONS` that were run: ``{"a - b": {"nbar": [mean, sem],
    "rattler_fraction": [...], "q_over_p": [...]}}`` (summary.json's ``comparisons``)."""
    out = {}
    for a, b in COMPARISONS:
        if a in stats_by and b in stats_by:
            out[f"{a} - {b}"] = {
                key: list(_paired(getattr(stats_by[a], attr),
                                  getattr(stats_by[b], attr)[: len(getattr(stats_by[a], attr))]))
                for key, attr in _STATS}
    return out


def _cmp(comparisons: dict, a: str, b: str) -> dict | None:
    return comparisons.get(f"{a} - {b}")


def _same_i3(comparisons: dict, a: str, b: str, sep: str = " = ") -> str:
    """The stored paired difference a - b of n̄, the rattler fraction and q/p, as one phrase."""
    c = _cmp(comparisons, a, b)
    if c is None:
        return "(not run)"
    return ", ".join(f"{label}{sep}{c[key][0]:+.3f} ± {c[key][1]:.3f}" for label, key in (
        ("Δn̄", "nbar"), ("Δrattlers", "rattler_fraction"), ("Δq/p", "q_over_p")))


def _resolved(m: float, se: float, k: float = 2.0) -> bool:
    """|m| above k standard errors."""
    return bool(np.isfinite(se) and abs(m) > k * se)


def _same_within(a: dict, b: dict, key: str, sem: str) -> bool:
    """Whether two rows' values of ``key`` agree within 2 combined standard errors (each row's
    ``sem`` column: its error's s.e., which includes the reference's)."""
    return abs(a[key] - b[key]) <= 2 * float(np.hypot(a[sem], b[sem]))


def _findings(by: dict, ref: dict, quick: dict | None, comparisons: dict,
              stability: dict | None = None) -> list[str]:
    """The bullet points under the table, each sentence from the stored rows and
    comparisons (``quick``: the row of :data:`BASE_SETTING`, increment 1e-5, where the dt,
    dtype and batch-size findings are measured; ``stability``: results/stability/
    summary.json's ``dem_time_step``)."""
    out = ["### What the chart says", ""]
    paper = by.get(PAPER_SETTING.name)
    biased = max(BIASED_DT_RATIOS)
    bound = (stability or {}).get("boundary") or {}
    limit, blow = bound.get("stability_limit_checked"), bound.get("dt_ratio_blows_up")
    a = by.get("inc1e-05_dt0.05_float64_b8")
    b = by.get("inc2e-05_dt0.1_float64_b8")
    if a and b:
        same = all(_same_within(a, b, k, s) for k, s in (
            ("nbar", "error_nbar_sem"), ("rattler_fraction", "error_rattler_sem"),
            ("q_over_p", "error_q_over_p_sem")))
        steps = b["increment"] / a["increment"]  # steps = strain / increment
        out.append(
            f"- **At dt ≤ 0.1 t_c the statistics {'collapse' if same else 'do not collapse'} "
            f"on I.** At I = {a['inertial_number']:.2g}, increment 1e-5 with dt 0.05 and "
            f"increment 2e-5 with dt 0.1 give n̄ {a['nbar']:.3f} and {b['nbar']:.3f}, rattlers "
            f"{a['rattler_fraction']:.3f} and {b['rattler_fraction']:.3f}, q/p "
            f"{a['q_over_p']:.4f} and {b['q_over_p']:.4f}: "
            + ("the same within 2 s.e." if same else "different by more than 2 s.e. in at "
               "least one")
            + f", while the first costs {steps:.0f}× the steps.")
    d = by.get("inc4e-06_dt0.4_float64_b8")
    c = by.get("inc1e-05_dt0.4_float64_b8")
    dc = _cmp(comparisons, "inc4e-06_dt0.4_float64_b8", PAPER_SETTING.name)
    if d and paper and dc:
        pn = PAPER_SETTING.name
        bias = _resolved(*dc["nbar"])
        stab = ""
        if limit:
            stab = (f", though dt {d['dt_ratio']:g} is "
                    f"{'below' if d['dt_ratio'] < limit else 'above'} the enforced stability "
                    f"limit ({limit:.3f})"
                    + (f" and the measured blow-up ({blow:.2f}, results/stability)" if blow
                       else ""))
        # the contact oscillation of two small disks (m_eff = m/2) and the rotational mode of
        # a small disk with six contacts (the stability limit's mode), in units of t_c
        t_pair = 2 * np.pi / np.sqrt(2.0)
        t_rot = np.pi * limit if limit else None
        out.append(
            f"- **At dt {d['dt_ratio']:g} t_c they "
            f"{'do not' if bias else 'do too, within the errors'}.** At the paper increment's "
            f"I ({d['inertial_number']:.2g}), increment 4e-6 with dt {d['dt_ratio']:g} "
            f"({paper['increment'] / d['increment']:.2g}× the steps of increment 1e-6) "
            "differs from increment 1e-6 at dt 0.1 by "
            f"{_same_i3(comparisons, d['setting'], pn)}"
            + ((": a time-step error, not an inertial one" + stab + ". Likely cause, not "
                f"checked here: the contact oscillation (period 2π√(m_eff/kn) = {t_pair:.1f} "
                "t_c for two small disks"
                + (f"; the rotational mode {t_rot:.1f} t_c" if t_rot else "")
                + f") is sampled by {t_pair / d['dt_ratio']:.0f}"
                + (f" and {t_rot / d['dt_ratio']:.1f}" if t_rot else "")
                + " steps, which changes what the discrete dashpots dissipate per collision. "
                f"Settings at dt {biased:g} are therefore kept out of the Pareto front and the "
                "I → 0 fits (`BIASED_DT_RATIOS`).") if bias else
               f": no time-step error resolved{stab}."))
        if bias and c and quick and abs(c["error_nbar"]) < abs(quick["error_nbar"]):
            out[-1] += (f" At increment {c['increment']:g}, dt {c['dt_ratio']:g} looks better "
                        f"than dt 0.1 (Δn̄ = {_row(c)} at I = {c['inertial_number']:.2g} against "
                        f"{_row(quick)} at I = {quick['inertial_number']:.2g}) only because the "
                        "dt bias "
                        f"({dc['nbar'][0]:+.2f}) cancels part of the I bias.")
    e = by.get("inc2e-06_dt0.2_float64_b4")
    ec = _cmp(comparisons, "inc2e-06_dt0.2_float64_b4", PAPER_SETTING.name)
    g = by.get("inc1e-05_dt0.2_float64_b8")
    if e and paper and ec:
        resolved = [lab for lab, k in (("n̄", "nbar"), ("rattlers", "rattler_fraction"),
                                       ("q/p", "q_over_p")) if _resolved(*ec[k])]
        out.append(
            f"- dt {e['dt_ratio']:g} t_c at the paper increment's I (increment 2e-6, half the "
            f"steps, {e['assemblies']} assemblies) against increment 1e-6 at dt 0.1: "
            f"{_same_i3(comparisons, e['setting'], PAPER_SETTING.name)}: "
            + (("a difference beyond 2 s.e. in " + ", ".join(resolved) + ".") if resolved
               else "no difference beyond 2 s.e."))
    elif g:
        out.append(f"- dt 0.2 t_c was not checked at the paper increment's I; at I = "
                   f"{g['inertial_number']:.2g} it is plotted beside the dt 0.1 curve "
                   "(limit.png).")
    f32 = by.get("inc1e-05_dt0.1_float32_b8")
    f32p = by.get("inc1e-06_dt0.1_float32_b8")
    if f32 and quick:
        eps32 = float(np.finfo(np.float32).eps)
        out.append(
            f"- **float32** at increment {f32['increment']:g} gives Δn̄ = "
            f"{f32['error_nbar']:+.3f} against "
            f"{quick['error_nbar']:+.3f} in float64 (paired float32 − float64: "
            f"{_same_i3(comparisons, f32['setting'], quick['setting'], ' ')}) and "
            f"cost {f32['wall_seconds']:.0f} s against {quick['wall_seconds']:.0f} s."
            + (f" At the paper's increment {paper['increment']:g} (a step's strain "
               f"{paper['increment'] / eps32:.0f}× float32's relative resolution {eps32:.1e} "
               f"of fractional positions): paired "
               f"float32 − float64 "
               f"{_same_i3(comparisons, f32p['setting'], PAPER_SETTING.name, ' ')}; "
               f"cost {f32p['wall_seconds']:.0f} s against "
               f"{paper['wall_seconds']:.0f} s in float64." if f32p and paper else ""))
    b4 = by.get("inc1e-05_dt0.1_float64_b4")
    b2 = by.get("inc1e-05_dt0.1_float64_b2")
    if quick and b4:
        small = [r for r in (b4, b2) if r]
        same_bias = all(_same_within(r, quick, "error_nbar", "error_nbar_sem") for r in small)
        noise = abs(quick["error_nbar"]) > 5 * quick["error_nbar_sem"]
        sub = b4["wall_seconds"] / quick["wall_seconds"] > b4["assemblies"] / quick["assemblies"]
        out.append(
            "- **Fewer assemblies** cost less and "
            + ("leave the bias where it is" if same_bias else "move the bias beyond 2 s.e.")
            + f" (Δn̄ {quick['error_nbar']:+.3f} ± {quick['error_nbar_sem']:.3f} at "
            f"{quick['assemblies']}, {b4['error_nbar']:+.3f} ± {b4['error_nbar_sem']:.3f} at "
            f"{b4['assemblies']}"
            + (f", {b2['error_nbar']:+.3f} ± {b2['error_nbar_sem']:.3f} at {b2['assemblies']}"
               if b2 else "")
            + " assemblies)"
            + (f"; at I ≈ {quick['inertial_number']:.0e} the error is bias, not noise "
               "(> 5 s.e.)" if noise else "")
            + ". Wall time falls with B "
            + ("less than proportionally" if sub else "at least proportionally") + " ("
            + (f"{b2['wall_seconds']:.0f} s for {b2['assemblies']}, " if b2 else "")
            + f"{b4['wall_seconds']:.0f} s for {b4['assemblies']}, {quick['wall_seconds']:.0f} "
            f"s for {quick['assemblies']}"
            + ("; compilation and the per-chunk host work do not shrink with B)." if sub
               else ")."))
    return out


def _scales_findings(rows: list[dict], ref: dict) -> list[str]:
    """One bullet per scale of today's plan (:func:`scale_numbers`): what this study measured
    at its main run's I, or that it measured nothing there."""
    out = []
    for sc in scale_numbers(rows):
        head = (f"- **The {sc['scale']} scale** (`SCALES['{sc['scale']}']`: "
                f"{sc['assemblies']} assemblies, increment {sc['increment']:g}, dt "
                f"{sc['dt_ratio']:g} t_c, {sc['dtype']}): its main run is at I = "
                f"{sc['inertial_number']:.2g}. ")
        same = [r for r in sc["rows"] if r is not ref and r["setting"] != ref["setting"]]
        if abs(sc["inertial_number"] / ref["inertial_number"] - 1) < 1e-3:
            out.append(head + "That is the reference's I: this study measures no I error for "
                       "it (its errors are the reference's noise floor, n̄ ± "
                       f"{ref['error_nbar_sem']:.4f}); what is left is the I → 0 "
                       "extrapolation below and the reproduction's own I series.")
        elif same:
            r = same[0]
            resolved = _resolved(r["error_nbar"], r["error_nbar_sem"])
            out.append(head + f"This study's `{r['setting']}` is at that I: Δn̄ = {_row(r)}, "
                       f"Δrattlers = {_row(r, 'error_rattler')}, Δq/p = "
                       f"{_row(r, 'error_q_over_p', 4)} from the reference (I = "
                       f"{ref['inertial_number']:.2g}) — "
                       + ("an n̄ error beyond 2 s.e.: not a quasi-static measurement"
                          if resolved else "an n̄ error within 2 s.e. of zero") + ".")
        else:
            out.append(head + "No setting of this study is at that I.")
    return out


def _stability(results: Path) -> dict | None:
    """The stability study's DEM time-step record (results/stability/summary.json), if any."""
    f = results / "stability" / "summary.json"
    return json.loads(f.read_text()).get("dem_time_step") if f.exists() else None


def section_from_summary(results: Path) -> str:
    """Rewrite ``results/speed_accuracy/section.md`` from its ``summary.json`` (and the
    stability study's) alone: no run is read. Returns the text.

    Raises:
      FileNotFoundError: the study has no summary.json.
    """
    out = Path(results) / "speed_accuracy"
    f = out / "summary.json"
    if not f.exists():
        raise FileNotFoundError(f"section_from_summary: {f} does not exist (run the analyze "
                                "phase first)")
    doc = json.loads(f.read_text())
    return write_section(doc["rows"], doc["limit"], out / "section.md",
                         doc.get("comparisons") or {}, _stability(Path(results)))


def main_analyze(args) -> None:
    from granjax import io

    out = Path(args.out) / "speed_accuracy"
    rows, stats_by = table_rows(Path(args.runs), args.reference_run, args.packings)
    write_table(rows, out / "table.csv")
    fits = limit_fits(rows, stats_by)
    plot_chart(rows, out / "speed_accuracy.png")
    plot_limit(fits, rows, out / "limit.png")
    comparisons = same_i_comparisons(stats_by)
    doc = {"rows": rows, "limit": fits, "comparisons": comparisons,
           "reference": REFERENCE_SETTING.name,
           "reference_run": str(args.reference_run or ""), "packings": args.packings}
    io.atomic_write_json(out / "summary.json", doc)
    write_section(rows, fits, out / "section.md", comparisons, _stability(Path(args.out)))
    for r in rows:
        if "error" in r:
            print(f"{r['setting']:28s} FAILED {r['error']}")
            continue
        print(f"{r['setting']:28s} I={r['inertial_number']:.2e} wall={r['wall_seconds']:7.1f}"
              f" dn={r['error_nbar']:+.4f}±{r['error_nbar_sem']:.4f} "
              f"dr={r['error_rattler']:+.4f} dq={r['error_q_over_p']:+.4f} kl={r['kl_pn']:.2e}"
              f" pareto={r['pareto']}")
    for k, f in fits.items():
        print(k, {m: (round(f[m]["x0"], 4), round(f[m]["x0_sem"], 4), round(f[m]["b"], 2))
                  for m in ("mean_coordination", "rattler_fraction", "q_over_p")})
    print(f"wrote {out}/table.csv, speed_accuracy.png, limit.png, summary.json")


if __name__ == "__main__":
    main()
