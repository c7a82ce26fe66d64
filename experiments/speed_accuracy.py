"""Speed against accuracy of a critical-state study: wall-clock cost against the error of n̄,
the rattler fraction, q/p and P_n, over strain increment, time step, dtype and batch size.

Every setting shears the reference run's own packings (its strain-0 snapshots, rebuilt by
:func:`granjax.packings.from_snapshots`: same seeds, no compaction differences, no
compaction cost) through :func:`granjax.dem.shear` to 25 % strain, with snapshots at the
paper's five strains; its statistics come from :func:`granjax.analysis.run_statistics` (the
implementation the reproduction uses) and its errors are paired differences, assembly by
assembly, against the reference run (the finest affordable: increment 1e-6, dt 0.1 t_c,
float64, I = 9.2e-4). The I -> 0 fit of n̄ and the rattler fraction over the increment
series is :func:`granjax.analysis.quasistatic_limit`.

Two phases (one command each, the first resumable: a setting whose ``timing.json`` exists
is skipped):

  python experiments/speed_accuracy.py run [--settings NAME ...]   # shear, runs/<setting>/
  python experiments/speed_accuracy.py analyze                      # table, chart, section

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

REFERENCE = "/work/runs/paper8"
#: The reference's shear-stage wall time (granjax shear, 8 x 676, increment 1e-6, float64,
#: 250,000 steps, BENCHMARKS.md "DEM validation": 15 min 37 s at load 3-5).
REFERENCE_WALL = 937.0
SNAPSHOTS = (0.16, 0.18, 0.20, 0.225, 0.25)
COLUMNS = ("setting", "increment", "dt_ratio", "inertial_number", "dtype", "assemblies",
           "wall_seconds", "error_nbar", "error_rattler", "error_q_over_p", "kl_pn", "pareto",
           "error_nbar_sem", "error_rattler_sem", "error_q_over_p_sem", "kl_pn_sem",
           "nbar", "rattler_fraction", "q_over_p", "load_average")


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
        # the increment series at the default dt (I -> 0 fit with the reference's 1e-6)
        Setting(1e-4), Setting(4e-5), Setting(2e-5), Setting(1e-5),
        # the time step at the quick scale's increment
        Setting(1e-5, dt_ratio=0.05), Setting(1e-5, dt_ratio=0.2), Setting(1e-5, dt_ratio=0.4),
        # dtype and batch size at the quick scale's increment
        Setting(1e-5, dtype="float32"), Setting(1e-5, assemblies=4),
        Setting(1e-5, assemblies=2),
        # finer increments
        Setting(4e-6), Setting(4e-6, dt_ratio=0.4), Setting(2e-6),
        Setting(2e-6, dt_ratio=0.2),
    ]
}
#: The reference as a setting (not rerun).
REFERENCE_SETTING = Setting(1e-6)


def run_setting(setting: Setting, runs: Path, reference: str = REFERENCE) -> dict:
    """Shear one setting from the reference's packings; writes runs/<name>/timing.json."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import io, packings
    from granjax.dem import DEMError, shear

    scene = setting.scene()
    files = [p for _, p in packings.strain_zero_files(reference)][: setting.assemblies]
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
        t = run_setting(s, runs, args.reference)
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
    for p in (r, a):
        p.add_argument("--runs", default="results/speed_accuracy/runs")
        p.add_argument("--reference", default=REFERENCE)
        p.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    if args.phase == "run":
        main_run(args)
    else:
        main_analyze(args)


def main_analyze(args) -> None:
    raise NotImplementedError


if __name__ == "__main__":
    main()
