"""``granjax reproduce``: the paper end to end — compaction, the main shear run, the friction
sweep, the inertial-number series, every figure and Table 2, ``summary.json`` and
``report.md``.

::

    from granjax.reproduce import plan, reproduce
    from granjax.scales import SCALES

    print(plan(SCALES["quick"]).estimate())          # particle-steps and wall time
    summary = reproduce("quick", "results/reproduce-quick")          # resume=True continues
    reproduce("quick", "results/reproduce", main_run="runs/paper8")  # an existing run

The DEM stages are in :mod:`granjax.reproduce._chain`, the figures in
:mod:`granjax.reproduce._results` (``experiments/fig*.py`` are thin CLIs over them), the
summary and report in :mod:`granjax.reproduce._report`. JAX is imported when a stage needs it;
the caller enables float64 (``jax_enable_x64``) for the models and the float64 DEM.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from granjax import distributed
from granjax.reproduce._chain import COMPACTION_STEPS as COMPACTION_STEPS
from granjax.reproduce._chain import RATE as RATE
from granjax.reproduce._chain import Plan as Plan
from granjax.reproduce._chain import RunSpec as RunSpec
from granjax.reproduce._chain import end_processes, start
from granjax.reproduce._chain import plan as plan
from granjax.reproduce._chain import run_failed as run_failed
from granjax.reproduce._chain import run_folder as run_folder
from granjax.reproduce._chain import simulate as simulate
from granjax.reproduce._report import SEM_KEYS as SEM_KEYS
from granjax.reproduce._report import SUMMARY_KEYS as SUMMARY_KEYS
from granjax.reproduce._report import build_summary as build_summary
from granjax.reproduce._report import write_report as write_report
from granjax.reproduce._results import AnalysedRun as AnalysedRun
from granjax.reproduce._results import analyse_run as analyse_run
from granjax.reproduce._results import deficit_figure as deficit_figure
from granjax.reproduce._results import fabric_figure as fabric_figure
from granjax.reproduce._results import figure1 as figure1
from granjax.reproduce._results import figure3 as figure3
from granjax.reproduce._results import figure4 as figure4
from granjax.reproduce._results import figure5 as figure5
from granjax.reproduce._results import figure8 as figure8
from granjax.reproduce._results import figure9 as figure9
from granjax.reproduce._results import figure10 as figure10
from granjax.reproduce._results import json_ready as json_ready
from granjax.reproduce._results import limit_figure as limit_figure
from granjax.reproduce._results import table2 as table2
from granjax.reproduce._variants import attach as attach
from granjax.reproduce._variants import compaction_numbers as compaction_numbers
from granjax.runs import read_run_info as read_run_info


def _default_out(scale: str) -> str:
    # not under results/: results/reproduce-quick/ holds the committed reproduction
    return f"reproduce-{scale}"


def reproduce(scale: str = "quick", out: str | os.PathLike | None = None, *,
              resume: bool = False, main_run: str | os.PathLike | None = None,
              progress: bool = True, rate: float = RATE, chunk: int | None = None,
              sections_root: str | os.PathLike = "results", log=print,
              devices: int | None = None) -> dict | None:
    """Runs the whole chain at ``scale`` into ``out`` and returns summary.json's dict.

    With several processes (``jax.distributed`` started, :mod:`granjax.distributed`) every
    process calls it alike: the DEM batches are sharded over all, process 0 alone writes
    ``out`` and makes the analysis and the report; the others return None after the DEM.

    Args:
      scale: a key of :data:`granjax.scales.SCALES` ("quick", "paper"), or a
        :class:`~granjax.scales.Scale`.
      out: output folder (default ``reproduce-<scale>`` in the working directory).
      resume: continue a previous call into ``out``: finished stages are skipped, unfinished
        shear runs resume from their checkpoints; the analysis is redone (minutes at most).
      main_run: an existing :func:`granjax.dem.shear` folder used as the main run (e.g. the
        paper-increment run); the sweep and the I series are still run at ``scale``.
      progress: tqdm bars.
      rate: particle-steps per second assumed by the printed estimate.
      chunk: largest batch of one compaction/shear call (paper scale: chunks of 32).
      sections_root: folder whose ``speed_accuracy``, ``sensitivity``, ``stability``
        subfolders may hold a ``section.md`` to include.
      log: where progress lines go (``print``).
      devices: shard every DEM batch over the first N JAX devices (None: all JAX sees; the
        ``granjax reproduce`` CLI makes one CPU device per core before JAX starts).

    Returns:
      The summary (the keys of :data:`SUMMARY_KEYS` and their ``_sem``).

    Raises:
      ValueError: an unknown scale, a bad ``main_run``, ``out`` holding another
        reproduction without ``resume``, or ``resume`` with nothing to resume.
    """
    from granjax.scales import SCALES, Scale

    if isinstance(scale, Scale):
        sc = scale
    elif scale in SCALES:
        sc = SCALES[scale]
    else:
        raise ValueError(f"reproduce: scale = {scale!r} is not one of {sorted(SCALES)}")
    out = Path(_default_out(sc.name) if out is None else out)
    p = distributed.from_writer(lambda: plan(sc, main_run=main_run, chunk=chunk))
    record = {"scale": sc.name, "main_run": None if main_run is None else str(
        Path(main_run).resolve()), "disks": p.disks}
    start(p, out, record, resume=resume)
    log(p.estimate(rate))
    t0 = time.monotonic()
    times = simulate(p, out, progress=progress, log=log, devices=devices)
    if not end_processes():  # several processes: process 0 alone analyses
        return None
    t1 = time.monotonic()
    summary = analyse(p, out, progress=progress, log=log, sections_root=sections_root,
                      session_seconds={"simulate": t1 - t0, **times}, t_start=t0)
    return summary


def _peak_plateau_from_csv(out: Path) -> dict | None:
    """:func:`granjax.analysis.peak_plateau` of the assembly-mean q/p stored in
    ``out/figures/fig3_stress_porosity.csv`` (for an analysis record that predates it)."""
    import csv

    import numpy as np

    from granjax.analysis import peak_plateau

    f = out / "figures" / "fig3_stress_porosity.csv"
    if not f.exists():
        return None
    with open(f, newline="") as fh:
        rows = list(csv.DictReader(fh))
    strain = np.array([float(r["strain"]) for r in rows])
    qp = np.array([float(r["q_over_p_mean"]) for r in rows])
    return peak_plateau(strain, qp)


def render_report(out: str | os.PathLike, *, sections_root: str | os.PathLike = "results"
                  ) -> str:
    """Write ``out/summary.json`` and ``out/report.md`` again from ``out/analysis.json`` and
    ``out/plan.json`` alone (nothing simulated or analysed): e.g. after the report's writer
    changed, or with the study sections of ``sections_root``.

    Returns:
      the report's text.

    Raises:
      FileNotFoundError: ``out`` holds no finished analysis.
    """
    from granjax import io

    out = Path(out)
    need = [out / n for n in ("analysis.json", "plan.json")]
    for f in need:
        if not f.exists():
            raise FileNotFoundError(f"render_report: {f} does not exist (run granjax reproduce "
                                    "into this folder first)")
    a = json.loads(need[0].read_text())
    if not a.get("compaction"):  # the markers are not committed: keep their numbers
        comp = compaction_numbers(out, json.loads(need[1].read_text()).get("main_run"))
        if comp:
            a["compaction"] = comp
            io.atomic_write_json(need[0], a)
    a["plan_record"] = json.loads(need[1].read_text())
    attach(a, out, sections_root)
    if "peak_plateau" not in a["fig3"]:
        plateau = _peak_plateau_from_csv(out)
        if plateau is not None:
            a["fig3"]["peak_plateau_mean_curve"] = plateau
    summary = build_summary(a)
    if summary.get("peak_plateau") is None:
        summary["peak_plateau"] = a["fig3"].get("peak_plateau_mean_curve")
    io.atomic_write_json(out / "summary.json", summary)
    return write_report(out / "report.md", summary, a, sections_root=sections_root)


def _wall(out: Path, this_call: float) -> tuple[float, str, list]:
    """Total wall seconds over every call into ``out`` (this one included), its note, and the
    list of calls to record in ``out/wall.json`` once the report is written."""
    f = out / "wall.json"
    calls = json.loads(f.read_text())["calls"] if f.exists() else []
    calls.append(this_call)
    note = f"{len(calls)} call(s): " + ", ".join(f"{c:.0f} s" for c in calls)
    return float(sum(calls)), note, calls


def analyse(p: Plan, out: str | os.PathLike, *, progress: bool = True, log=print,
            sections_root="results", session_seconds: dict | None = None,
            t_start: float | None = None) -> dict:
    """The analysis stage: figures into ``out/figures``, summary.json and report.md."""
    from granjax import __version__, io
    from granjax.reproduce._results import json_ready, pooled_means, run_numbers

    out = Path(out)
    figs = out / "figures"
    t0 = time.monotonic() if t_start is None else t_start
    main = analyse_run(run_folder(out, p.main))
    log(f"analysed main run: {main.assemblies} assemblies, I = {main.inertial_number:.3g}")
    r: dict = {"main": main, "scale_name": p.scale.name, "plan": p, "version": __version__}
    r["pooled"] = pooled_means(main)
    r["fig1"] = figure1(main.path, figs)
    r["fig3"] = figure3(main, figs)
    r["fig4"] = figure4(main, figs, seeds=p.scale.journal_seeds)
    r["fig5"] = figure5(main, figs)
    r["fig8"] = figure8(main, figs)
    r["fig10"] = figure10(main, figs)
    r["table2"] = table2(main, figs)
    r["deficits"] = deficit_figure(main, figs)
    r["fabric"] = fabric_figure(main, figs)
    sweep = next((x for x in p.runs if x.name == "sweep"), None)
    r["compaction"] = compaction_numbers(out, main.path)
    r["sweep_failed"] = run_failed(out, sweep) if sweep else None
    if sweep is not None and r["sweep_failed"] is None:
        r["fig9"] = figure9(analyse_run(run_folder(out, sweep)), figs)
    series, failed = [main], {}
    for spec in p.runs:
        if not spec.name.startswith("limit_"):
            continue
        err = run_failed(out, spec)
        if err:
            failed[spec.name] = err
            continue
        series.append(analyse_run(run_folder(out, spec)))
    r["limit_failed"] = failed
    r["limit"] = limit_figure(series, figs) if len(series) > 1 else None
    lowest = min(series, key=lambda x: x.inertial_number)
    r["lowest"] = run_numbers(lowest) if lowest is not main else None
    info = read_run_info(main.path)
    r["scale"] = {"assemblies": main.assemblies, "disks": info["disks"],
                  "increment": info["increment"], "strain": float(max(
                      main.stats.curves.strain)), "dt": info["dt"],
                  "inertial_number": main.inertial_number}
    this_call = time.monotonic() - t0
    r["wall_seconds"], r["wall_note"], calls = _wall(out, this_call)
    r["session_seconds"] = dict(session_seconds or {}, total=this_call)
    a = json_ready({k: v for k, v in r.items() if k not in ("main", "plan")})
    io.atomic_write_json(out / "analysis.json", a)
    a["plan_record"] = json.loads((out / "plan.json").read_text())
    attach(a, out, sections_root)
    summary = build_summary(a)
    io.atomic_write_json(out / "summary.json", summary)
    write_report(out / "report.md", summary, a, sections_root=sections_root)
    io.atomic_write_json(out / "wall.json", {"calls": calls})
    log(f"wrote {out}/report.md and summary.json ({r['wall_seconds']:.0f} s in all)")
    return summary
