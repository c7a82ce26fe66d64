"""``granjax reproduce``: the paper end to end — compaction, the main shear run, the friction
sweep, the inertial-number series, every figure and Table 2, ``summary.json`` and
``report.md``.

::

    from granjax.reproduce import plan, reproduce
    from granjax.scales import SCALES

    print(plan(SCALES["quick"]).estimate())          # particle-steps and wall time
    summary = reproduce("quick", "results/reproduce-quick")          # resume=True continues
    reproduce("quick", "results/reproduce", main_run="runs/paper8")  # an existing run

The DEM stages are in :mod:`granjax.reproduce._chain`. The analysis is three layers:
compute (:mod:`granjax.reproduce._results`: each window snapshot analysed once, every figure
and table a typed result of :mod:`granjax.reproduce._records`, together a
:class:`Reproduction` written as ``DIR/analysis.json``), summary (:func:`build_summary`, a
function of the results) and rendering (:mod:`granjax.reproduce._figures` draws the figures
from the computed results, ``experiments/fig*.py`` are thin CLIs over it;
:func:`write_report` writes report.md from the summary and the results). ``--report-only``
(:func:`render_report`) reads the results back from analysis.json and runs the last two.
JAX is imported when a stage needs it; the caller enables float64 (``jax_enable_x64``) for
the models and the float64 DEM.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from granjax import distributed
from granjax.reproduce._chain import COMPACTION_STEPS as COMPACTION_STEPS
from granjax.reproduce._chain import RATE as RATE
from granjax.reproduce._chain import WALL_FILE, end_processes, start, wall_record
from granjax.reproduce._chain import Plan as Plan
from granjax.reproduce._chain import RunSpec as RunSpec
from granjax.reproduce._chain import plan as plan
from granjax.reproduce._chain import run_failed as run_failed
from granjax.reproduce._chain import run_folder as run_folder
from granjax.reproduce._chain import simulate as simulate
from granjax.reproduce._figures import deficit_figure as deficit_figure
from granjax.reproduce._figures import draw_all as draw_all
from granjax.reproduce._figures import fabric_figure as fabric_figure
from granjax.reproduce._figures import figure1 as figure1
from granjax.reproduce._figures import figure3 as figure3
from granjax.reproduce._figures import figure4 as figure4
from granjax.reproduce._figures import figure5 as figure5
from granjax.reproduce._figures import figure8 as figure8
from granjax.reproduce._figures import figure9 as figure9
from granjax.reproduce._figures import figure10 as figure10
from granjax.reproduce._figures import limit_figure as limit_figure
from granjax.reproduce._figures import table2 as table2
from granjax.reproduce._records import Attached as Attached
from granjax.reproduce._records import DeficitAngles as DeficitAngles
from granjax.reproduce._records import Fabric as Fabric
from granjax.reproduce._records import FrictionSweep as FrictionSweep
from granjax.reproduce._records import JournalStats as JournalStats
from granjax.reproduce._records import LimitStatistic as LimitStatistic
from granjax.reproduce._records import ModelOne as ModelOne
from granjax.reproduce._records import ModelThree as ModelThree
from granjax.reproduce._records import ModelTwo as ModelTwo
from granjax.reproduce._records import ParticleGraphs as ParticleGraphs
from granjax.reproduce._records import PooledMeans as PooledMeans
from granjax.reproduce._records import QuasistaticLimit as QuasistaticLimit
from granjax.reproduce._records import Reproduction as Reproduction
from granjax.reproduce._records import RunNumbers as RunNumbers
from granjax.reproduce._records import ScaleRecord as ScaleRecord
from granjax.reproduce._records import StressPorosity as StressPorosity
from granjax.reproduce._records import Table2 as Table2
from granjax.reproduce._records import json_ready as json_ready
from granjax.reproduce._report import SEM_KEYS as SEM_KEYS
from granjax.reproduce._report import SUMMARY_KEYS as SUMMARY_KEYS
from granjax.reproduce._report import build_summary as build_summary
from granjax.reproduce._report import write_report as write_report
from granjax.reproduce._results import DIAMETERS as DIAMETERS
from granjax.reproduce._results import FRACTIONS as FRACTIONS
from granjax.reproduce._results import AnalysedRun as AnalysedRun
from granjax.reproduce._results import analyse_run as analyse_run
from granjax.reproduce._results import models_at as models_at
from granjax.reproduce._results import pooled_coordination as pooled_coordination
from granjax.reproduce._variants import attach as attach
from granjax.reproduce._variants import compaction_numbers as compaction_numbers
from granjax.reproduce._verdicts import RESOLVED as RESOLVED
from granjax.reproduce._verdicts import std_se as std_se
from granjax.reproduce._verdicts import verdict as verdict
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
    times = simulate(p, out, progress=progress, log=log, devices=devices, t_start=t0)
    if not end_processes():  # several processes: process 0 alone analyses
        return None
    t1 = time.monotonic()
    summary = analyse(p, out, progress=progress, log=log, sections_root=sections_root,
                      session_seconds={"simulate": t1 - t0, **times}, t_start=t0)
    return summary


def _read(out: Path, sections_root: str | os.PathLike) -> Reproduction:
    """The results of ``out`` read back: ``analysis.json``, ``plan.json`` and the committed
    files beside them (:func:`granjax.reproduce._variants.attach`)."""
    need = [out / n for n in ("analysis.json", "plan.json")]
    for f in need:
        if not f.exists():
            raise FileNotFoundError(f"render_report: {f} does not exist (run granjax reproduce "
                                    "into this folder first)")
    plan_record = json.loads(need[1].read_text())
    return Reproduction.from_json(json.loads(need[0].read_text()), plan_record,
                                  attach(out, sections_root))


def _write_summary_and_report(out: Path, r: Reproduction, sections_root) -> tuple[dict, str]:
    from granjax import io

    summary = build_summary(r)
    io.atomic_write_json(out / "summary.json", summary)
    return summary, write_report(out / "report.md", summary, r, sections_root=sections_root)


def render_report(out: str | os.PathLike, *, sections_root: str | os.PathLike = "results"
                  ) -> str:
    """Write ``out/summary.json``, ``out/report.md`` and the quasi-static limit figure
    (``figures/quasistatic_limit.*``) again from the results stored in
    ``out/analysis.json`` and ``out/plan.json`` (nothing simulated or analysed): e.g. after
    the report's writer changed, or with the study sections of ``sections_root``. An
    analysis without the compaction's numbers gets them from the compaction markers (kept
    in analysis.json: the markers are not committed).

    Returns:
      the report's text.

    Raises:
      FileNotFoundError: ``out`` holds no finished analysis.
    """
    from granjax import io

    out = Path(out)
    r = _read(out, sections_root)
    if r.limit and r.limit.inertial_number:  # the one figure analysis.json alone can draw
        from granjax.reproduce._figures import draw_quasistatic_limit

        draw_quasistatic_limit(r.limit, out / "figures")
    if not r.compaction:
        comp = compaction_numbers(out, r.plan.get("main_run"))
        if comp:
            r = dataclasses.replace(r, compaction=comp)
            io.atomic_write_json(out / "analysis.json", r.to_json())
    return _write_summary_and_report(out, r, sections_root)[1]


def _wall(out: Path, this_call: float) -> tuple[float, str, dict]:
    """Total wall seconds over every call into ``out`` (this one included; an interrupted
    one counted to its last finished part, :func:`granjax.reproduce._chain.open_call`), its
    note, and the record to write to ``out/wall.json`` once the report is written."""
    doc = wall_record(out)
    doc.pop("open", None)  # this call's own, superseded by its total
    calls, cut = doc["calls"] + [this_call], set(doc["interrupted"])
    note = f"{len(calls)} call(s): " + ", ".join(
        f"{c:.0f} s" + (" (interrupted; to its last finished part)" if k in cut else "")
        for k, c in enumerate(calls))
    return float(sum(calls)), note, {"calls": calls, "interrupted": sorted(cut)}


def analyse(p: Plan, out: str | os.PathLike, *, progress: bool = True, log=print,
            sections_root="results", session_seconds: dict | None = None,
            t_start: float | None = None) -> dict:
    """The analysis stage: every run analysed once into typed results (``out/analysis.json``),
    their figures into ``out/figures``, then summary.json and report.md from the results as
    stored (what ``--report-only`` reads)."""
    from granjax import __version__, io
    from granjax.reproduce import _results as res

    out = Path(out)
    t0 = time.monotonic() if t_start is None else t_start
    main = analyse_run(run_folder(out, p.main))
    log(f"analysed main run: {main.assemblies} assemblies, I = {main.inertial_number:.3g}")
    sweep_spec = next((x for x in p.runs if x.name == "sweep"), None)
    sweep_failed = run_failed(out, sweep_spec) if sweep_spec else None
    sweep = (res.friction_sweep(analyse_run(run_folder(out, sweep_spec)))
             if sweep_spec is not None and sweep_failed is None else None)
    series, failed = [main], {}
    for spec in p.runs:
        if not spec.name.startswith("limit_"):
            continue
        err = run_failed(out, spec)
        if err:
            failed[spec.name] = err
            continue
        series.append(analyse_run(run_folder(out, spec)))
    lowest = min(series, key=lambda x: x.inertial_number)
    info = read_run_info(main.path)
    r = Reproduction(
        scale_name=p.scale.name, version=__version__, pooled=res.pooled_means(main),
        graphs=res.particle_graphs(main), stress=res.stress_porosity(main),
        journals=res.journal_stats(main, seeds=p.scale.journal_seeds),
        model1=res.model_one(main), model2=res.model_two(main), model3=res.model_three(main),
        table2=res.table2_numbers(main), deficits=res.deficit_angles(main),
        fabric=res.fabric(main), compaction=compaction_numbers(out, main.path),
        sweep_failed=sweep_failed, sweep=sweep, limit_failed=failed,
        limit=res.quasistatic_limit(series) if len(series) > 1 else None,
        lowest=res.run_numbers(lowest) if lowest is not main else None,
        scale=ScaleRecord(main.assemblies, info["disks"], info["increment"],
                          float(max(main.stats.curves.strain)), info["dt"],
                          main.inertial_number),
        wall_seconds=None, wall_note=None, session_seconds=None)
    draw_all(r, out / "figures")
    this_call = time.monotonic() - t0
    wall, note, calls = _wall(out, this_call)
    r = dataclasses.replace(r, wall_seconds=wall, wall_note=note, session_seconds=dict(
        session_seconds or {}, total=this_call))
    io.atomic_write_json(out / "analysis.json", r.to_json())
    _write_summary_and_report(out, _read(out, sections_root), sections_root)
    io.atomic_write_json(out / WALL_FILE, calls)
    log(f"wrote {out}/report.md and summary.json ({wall:.0f} s in all)")
    return json.loads((out / "summary.json").read_text())
