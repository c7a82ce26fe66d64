"""Two runs of the same packings (the same seeds) compared pair by pair: the critical-state
n̄, rattler fraction, q/p and porosity of each (:func:`granjax.analysis.run_statistics`,
mean ± standard error over assemblies) and their paired differences (A - B), with each run's
compaction steps per packing and what its packings reach by the paper's measure of
compaction, the mean contact indentation over the mean radius (the geometric overlaps of
the touching pairs, not force / kn, from the run's compaction.json).

Used for the decisions that must leave the critical state alone: the fast compaction
protocol against the LAMMPS peer's (``benchmarks/end_to_end.sh ... --peer-compaction``
writes ``granjax_cold`` and ``granjax_peer``), dt 0.2 t_c against dt 0.1 t_c at one inertial
number.

Usage::

    python experiments/paired_runs.py RUN_A RUN_B [--labels A B] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from granjax import io, runs
from granjax.analysis import mean_sem, run_statistics

STATISTICS = ("mean_coordination", "rattler_fraction", "q_over_p", "porosity")


def _packings(run: Path) -> list[dict]:
    """The run's packings (:meth:`granjax.dem.Assemblies.summary` rows): ``compaction.json``
    of a ``granjax shear`` folder, or the compaction markers of the reproduction that holds
    the run (``REPRO/runs/NAME`` with ``REPRO/compaction/chunk_*.json``), by seed."""
    if (run / runs.COMPACTION).exists():
        return json.loads((run / runs.COMPACTION).read_text())
    markers = sorted((run.parent.parent / "compaction").glob("chunk_*.json"))
    if not markers:
        raise FileNotFoundError(f"{run}: no {runs.COMPACTION} and no reproduction compaction "
                                "markers beside it")
    by_seed = {d["seed"]: d for m in markers for d in json.loads(m.read_text())["packings"]}
    seeds = json.loads((run / runs.MERGED).read_text())["packings"]
    return [by_seed[int(s)] for s in seeds]


def compare(a: Path, b: Path, labels: tuple[str, str] = ("a", "b")) -> dict:
    """The numbers printed by :func:`main` (JSON-ready)."""
    pairs = tuple(zip(labels, (a, b), strict=True))
    stats = {name: run_statistics(run) for name, run in pairs}
    if not np.array_equal(stats[labels[0]].assemblies, stats[labels[1]].assemblies):
        raise ValueError(f"{a} and {b} hold different assemblies")
    doc: dict = {"labels": list(labels), "runs": [str(a), str(b)]}
    for name, run in pairs:
        st = stats[name]
        packings = _packings(run)
        steps = [d["steps"] for d in packings]
        doc[name] = {s: mean_sem(getattr(st, s)) for s in STATISTICS}
        doc[name]["compaction_steps"] = [int(min(steps)), int(max(steps)),
                                         float(np.mean(steps))]
        doc[name]["indentation_over_mean_radius"] = mean_sem(
            [d.get("mean_indentation_over_mean_radius", np.nan) for d in packings])
        doc[name]["inertial_number"] = float(np.mean(st.inertial_number))
    doc["difference"] = {s: mean_sem(getattr(stats[labels[0]], s)
                                     - getattr(stats[labels[1]], s)) for s in STATISTICS}
    doc["assemblies"] = int(stats[labels[0]].assemblies.size)
    return doc


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path, help="run folder A")
    p.add_argument("b", type=Path, help="run folder B (the same seeds)")
    p.add_argument("--labels", nargs=2, default=("a", "b"), metavar=("A", "B"))
    p.add_argument("--json", type=Path, default=None, help="write the numbers here")
    a = p.parse_args(argv)
    la, lb = a.labels
    doc = compare(a.a, a.b, (la, lb))
    for s in STATISTICS:
        f, q, d = doc[la][s], doc[lb][s], doc["difference"][s]
        print(f"{s:18s} {la} {f[0]:.4f} ± {f[1]:.4f}   {lb} {q[0]:.4f} ± {q[1]:.4f}   "
              f"{la} - {lb} {d[0]:+.4f} ± {d[1]:.4f}")
    for name in (la, lb):
        lo, hi, mean = doc[name]["compaction_steps"]
        ind = doc[name]["indentation_over_mean_radius"]
        print(f"{name}: compaction {lo}-{hi} steps per packing (mean {mean:.0f}); mean "
              f"indentation / mean radius {ind[0]:.3g} ± {ind[1]:.2g}")
    if a.json:
        io.atomic_write_json(a.json, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
