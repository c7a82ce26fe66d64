"""Physics variants of the paper's scene, paired with a baseline on the same packings (seeds):
does any protocol or contact parameter the paper leaves open move the critical-state rattler
fraction or n̄ by as much as the gap to the paper?

Each variant changes one thing against the baseline (``Scene`` defaults at the chosen
increment and time step): the normal damping ratio ζn, the rotational inertia
(``Scene.inertia_factor``), the compaction friction, or the compaction target (the paper's
mean contact indentation over the mean radius, :func:`granjax.dem.pressure_for_indentation`,
which lowers p and so raises I at the same strain rate: its own I is written beside it).
A variant may change the time step too (with the increment scaled to keep I).
Every run is compacted from the same seeds and sheared to the final strain; the statistics
are :func:`granjax.analysis.run_statistics` over the critical-state window, and each
difference variant − baseline is taken per assembly (the pairing) and reported as mean ±
standard error over assemblies (:func:`granjax.analysis.mean_sem`).

Writes ``OUT/<variant>/`` (a ``granjax shear`` folder each) and ``OUT/physics_variants.json``:
{"inertial_number", "assemblies", "increment", "dt_ratio", "baseline": {...}, "variants":
[{"variant", "d_rattler_fraction", "d_rattler_fraction_sem", "d_mean_coordination",
"d_mean_coordination_sem", "inertial_number"}]}. A finished variant folder is not rerun, an
interrupted one resumes from its checkpoint.

Usage::

    python experiments/physics_variants.py OUT [--assemblies 8] [--increment 5e-7]
        [--dt-ratio 0.2] [--only NAME ...] [--quiet]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

#: name -> the Scene fields it sets (``indentation`` is the compaction target, not a field).
VARIANTS: dict[str, dict] = {
    "baseline": {},
    "damping_ratio=0.05": {"damping_ratio": 0.05},
    "damping_ratio=0.15": {"damping_ratio": 0.15},
    "damping_ratio=0.7": {"damping_ratio": 0.7},
    "inertia_factor=0.25": {"inertia_factor": 0.25},
    "inertia_factor=4": {"inertia_factor": 4.0},
    # the rotational frequency doubles at a quarter of the inertia: omega dt reaches the range
    # where dt 0.4 t_c biased the translational dynamics, so the same variant again at half
    # the time step and half the increment (the same I)
    "inertia_factor=0.25,dt_ratio=0.1": {"inertia_factor": 0.25, "dt_ratio": 0.1,
                                          "increment": None},
    "compaction_friction=0.5": {"compaction_friction": 0.5},
    "indentation=2e-4": {"indentation": 2e-4},
}
DONE = "variant_done.json"


def run_variant(out: Path, name: str, base, seeds: list[int], progress: bool) -> Path:
    """Compact and shear one variant into ``out/name`` (resumed or skipped if already there)."""
    from granjax import io, runs
    from granjax.dem import compact, pressure_for_indentation, shear

    folder = out / name
    if (folder / DONE).exists():
        return folder
    fields = dict(VARIANTS[name])
    indentation = fields.pop("indentation", None)
    if "increment" in fields:  # None: the baseline's I at this variant's time step
        fields["increment"] = base.increment * fields["dt_ratio"] / base.dt_ratio
    scene = dataclasses.replace(base, **fields)
    mus = [scene.friction] * len(seeds)
    if (folder / runs.CHECKPOINT).exists():
        from granjax.dem.scene import Scene
        scene = Scene.from_json(runs.checkpoint_info(folder)["scene"])
        shear(scene, None, out=folder, resume=True, progress=progress)
    else:
        folder.mkdir(parents=True, exist_ok=True)
        if indentation is None:
            packed = compact(scene, seeds, friction=mus, progress=progress)
        else:
            scene, packed = pressure_for_indentation(scene, seeds, indentation, friction=mus,
                                                     progress=progress)
        io.atomic_write_json(folder / runs.COMPACTION, packed.summary())
        shear(scene, packed, out=folder, progress=progress)
    io.atomic_write_json(folder / DONE, {"variant": name, "scene": json.loads(scene.to_json())})
    return folder


def summarize(out: Path, names: list[str], increment: float, dt_ratio: float) -> dict:
    """The paired differences of every finished variant against the baseline (JSON-ready)."""
    from granjax.analysis import mean_sem, run_statistics

    base = run_statistics(out / "baseline")
    doc = {"inertial_number": float(np.mean(base.inertial_number)),
           "assemblies": int(base.assemblies.size), "increment": increment,
           "dt_ratio": dt_ratio, "baseline": {}, "variants": []}
    for stat in ("rattler_fraction", "mean_coordination"):
        m, s = mean_sem(getattr(base, stat))
        doc["baseline"][stat], doc["baseline"][stat + "_sem"] = m, s
    for name in names:
        if name == "baseline" or not (out / name / DONE).exists():
            continue
        st = run_statistics(out / name)
        if not np.array_equal(st.assemblies, base.assemblies):
            raise ValueError(f"{out / name}: not the baseline's assemblies")
        rec = {"variant": name, "inertial_number": float(np.mean(st.inertial_number))}
        for stat in ("rattler_fraction", "mean_coordination"):
            m, s = mean_sem(getattr(st, stat) - getattr(base, stat))
            rec["d_" + stat], rec["d_" + stat + "_sem"] = m, s
        doc["variants"].append(rec)
    # a variant rerun at a smaller time step supersedes the one at the baseline's: where the
    # two differ, the larger step was the cause
    done = {r["variant"] for r in doc["variants"]}
    for rec in doc["variants"]:
        finer = [n for n in done if n.startswith(rec["variant"] + ",dt_ratio=")]
        if finer:
            rec["superseded_by"] = finer[0]
    return doc


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="output folder")
    p.add_argument("--assemblies", type=int, default=8)
    p.add_argument("--increment", type=float, default=5e-7,
                   help="strain per step (default 5e-7: I = 2.3e-4 at dt 0.2 t_c)")
    p.add_argument("--dt-ratio", type=float, default=0.2)
    p.add_argument("--only", nargs="+", choices=tuple(VARIANTS), default=None,
                   help="run only these variants (the baseline always)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.assemblies < 2:
        p.error(f"--assemblies = {args.assemblies} must be >= 2 (a standard error)")

    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax.dem.scene import Scene

    base = Scene(increment=args.increment, dt_ratio=args.dt_ratio)
    names = ["baseline"] + [n for n in VARIANTS if n != "baseline"
                            and (args.only is None or n in args.only)]
    seeds = list(range(args.assemblies))
    args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        if not args.quiet:
            print(f"physics_variants: {name}", flush=True)
        run_variant(args.out, name, base, seeds, progress=not args.quiet)
        doc = summarize(args.out, list(VARIANTS), args.increment, args.dt_ratio)
        from granjax import io

        io.atomic_write_json(args.out / "physics_variants.json", doc, indent=1)
    for rec in doc["variants"]:
        print(f"{rec['variant']:24s} I {rec['inertial_number']:.2g}  Δrattlers "
              f"{rec['d_rattler_fraction']:+.4f} ± {rec['d_rattler_fraction_sem']:.4f}  Δn̄ "
              f"{rec['d_mean_coordination']:+.4f} ± {rec['d_mean_coordination_sem']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
