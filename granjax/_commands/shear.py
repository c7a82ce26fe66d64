"""``granjax shear``: compact a batch of random mixtures and shear it biaxially at constant p.

Writes ``DIR/snapshots/*.npz`` (one per assembly and snapshot strain, the snapshot format of
DESIGN.md), ``DIR/history.csv``, ``DIR/checkpoint.npz``, ``DIR/compaction.json`` and
``DIR/run.json``. Arguments are checked before JAX starts; JAX is imported inside ``run``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from granjax._commands._checks import (
    add_process_arguments,
    check_finite,
    check_processes,
    check_snapshots,
    fail,
)

HELP = "compact random mixtures and shear them biaxially at constant mean stress (DEM)"
DESCRIPTION = (
    "Compact --assemblies random sparse mixtures of --disks disks (the paper's 468:208 "
    "small:large fractions) isotropically to p = 2e-4 kn, then compress the cell width by "
    "--increment of strain per step up to --strain while a servo on the height holds p. "
    "Snapshots at --snapshots strains (0 = the compacted state) go to DIR/snapshots, one row "
    "per assembly per 1e-3 of strain to DIR/history.csv, checkpoints to DIR/checkpoint.npz "
    "(--resume continues from it, bit-identically; on a folder whose run died before its "
    "first checkpoint it starts that run afresh). Several processes (--num-processes, "
    "the same command on each): the batch is sharded over all of them, process 0 alone "
    "writes DIR. Units: small diameter 1, kn 1, density 1."
)

#: granjax.cli gives this command one CPU device per core before JAX starts (XLA_FLAGS).
HOST_DEVICES = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from granjax.config import add_config_argument

    add_config_argument(parser)  # --config FILE; run() writes DIR/run.toml
    parser.add_argument("--assemblies", type=int, default=8, help="assemblies in the batch")
    parser.add_argument("--friction", type=float, nargs="+", default=[0.5], metavar="MU",
                        help="friction coefficient(s), cycled over the assemblies")
    parser.add_argument("--disks", type=int, default=676,
                        help="disks per assembly (small:large = 468:208 kept, or the number "
                        "fractions of --diameters)")
    parser.add_argument("--diameters", type=float, nargs="+", default=None, metavar="D",
                        help="disk diameters of any size distribution (default: the paper's "
                        "1.0 and 1.5); with --size-distribution uniform or lognormal, the range "
                        "D_MIN D_MAX")
    parser.add_argument("--fractions", type=float, nargs="+", default=None, metavar="F",
                        help="number fractions of --diameters (summing to 1)")
    parser.add_argument("--size-distribution", choices=("discrete", "uniform", "lognormal"),
                        default="discrete", help="discrete sizes (--diameters, --fractions) or "
                        "a continuous distribution on --diameters D_MIN D_MAX, sampled per "
                        "assembly from its seed")
    parser.add_argument("--size-spread", type=float, default=0.0, metavar="S",
                        help="lognormal: standard deviation of ln d (median sqrt(D_MIN D_MAX))")
    parser.add_argument("--increment", type=float, default=1e-6,
                        help="compressive engineering strain per step")
    parser.add_argument("--strain", type=float, default=0.25, help="final strain")
    from granjax.dem.scene import COMPACTION_PROTOCOLS, Scene

    parser.add_argument("--snapshots", type=float, nargs="*", default=None, metavar="STRAIN",
                        help="snapshot strains (default: "
                        f"{' '.join(map(str, Scene().snapshot_strains))}; "
                        "on --resume: those of the first run)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of assembly 0 (assembly k uses seed + k)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--dt-ratio", type=float, default=0.1, metavar="R",
                        help="time step dt = R sqrt(m_min / kn) (LAMMPS peer: 0.05; 0.1 gives "
                        "I = 9e-4 at increment 1e-6)")
    parser.add_argument("--damping", type=float, default=0.37, metavar="Z",
                        help="normal contact damping ratio (tangential: Z/2); the LAMMPS peer's "
                        "gamma_n = 1 is 0.31-0.47 depending on the pair")
    parser.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                        help="floating-point type of the simulation")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in DIR from its checkpoint up to --strain")
    parser.add_argument("--devices", type=int, default=None, metavar="N",
                        help="shard the assemblies over the first N JAX devices (default: all; "
                        "on CPU the command makes one device per core unless XLA_FLAGS already "
                        "sets --xla_force_host_platform_device_count)")
    parser.add_argument("--compaction", choices=tuple(COMPACTION_PROTOCOLS), default="fast",
                        help="compaction protocol: fast (dt 0.2 t_c, a fast start, a preload "
                        "to 3 p0; the default) or peer (the LAMMPS peer's)")
    parser.add_argument("--indentation", type=float, default=None, metavar="X",
                        help="compact to the pressure at which the mean contact indentation is "
                        "X mean radii (the paper's 2e-4; found by recompacting, starting from "
                        "p = 2e-4 kn), and shear at that pressure")
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (granjax keeps it "
                        "under $XDG_CACHE_HOME/granjax/jax; GRANJAX_COMPILE_CACHE=0 does the "
                        "same)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    add_process_arguments(parser)  # --coordinator, --num-processes, --process-id


def _fail(name: str, message: str) -> int:
    return fail("shear", name, message)


def _validate(args) -> int:
    """Exit status 2 with a message naming the argument; 0 if all is well (no JAX here)."""
    from granjax import runs
    from granjax.dem.scene import STABILITY_LIMIT

    status = check_finite("shear", args)
    if status:
        return status
    if args.assemblies < 1:
        return _fail("--assemblies", f"{args.assemblies} must be >= 1")
    if any(mu < 0 for mu in args.friction):
        return _fail("--friction", f"{args.friction} must all be >= 0")
    if args.disks < 2:
        return _fail("--disks", f"{args.disks} must be >= 2")
    if args.seed < 0:
        return _fail("--seed", f"{args.seed} must be >= 0")
    if args.out.exists() and not args.out.is_dir():
        return _fail("--out", f"{args.out} is a file, not a folder")
    sizes = (args.diameters, args.fractions, args.size_distribution != "discrete",
             args.size_spread != 0)
    if any(sizes) and args.resume:
        return _fail("--diameters", "the size distribution applies to a new run, not to --resume")
    if any(sizes[1:]) and args.diameters is None:
        return _fail("--diameters", "is needed with --fractions, --size-distribution and "
                     "--size-spread")
    if args.diameters is not None:
        from granjax.dem.scene import Scene

        try:
            Scene(diameters=args.diameters, fractions=args.fractions, disks=args.disks,
                  size_distribution=args.size_distribution, size_spread=args.size_spread)
        except ValueError as e:
            flag = next((f for f in ("fractions", "diameters", "size_spread", "disks")
                         if f"Scene: {f} " in str(e)), "diameters")
            return _fail("--" + flag.replace("_", "-"), str(e).removeprefix("Scene: "))
    if not args.increment > 0:
        return _fail("--increment", f"{args.increment} must be > 0")
    if not 0 < args.strain < 0.9:
        return _fail("--strain", f"{args.strain} must be in (0, 0.9)")
    if args.increment > args.strain:
        return _fail("--increment", f"{args.increment} is larger than --strain {args.strain}")
    status = check_snapshots("shear", args.snapshots, args.strain)
    if status:
        return status
    if not args.dt_ratio > 0:
        return _fail("--dt-ratio", f"{args.dt_ratio} must be > 0")
    if args.dt_ratio > STABILITY_LIMIT:
        return _fail("--dt-ratio", f"{args.dt_ratio} is above the stability limit "
                     f"{STABILITY_LIMIT:.4f}")
    if args.damping < 0:
        return _fail("--damping", f"{args.damping} must be >= 0")
    if args.indentation is not None and not 0 < args.indentation < 0.05:
        return _fail("--indentation", f"{args.indentation} must be in (0, 0.05)")
    if args.indentation is not None and args.resume:
        return _fail("--indentation", "applies to a new run, not to --resume")
    if args.devices is not None and args.devices < 1:
        return _fail("--devices", f"{args.devices} must be >= 1")
    status = check_processes("shear", args)
    if status:
        return status
    if args.resume and args.cluster.process_id == 0 and not any(
            (args.out / name).exists()
            for name in (runs.CHECKPOINT, runs.CHECKPOINT_PREVIOUS, runs.LOCK)):
        return _fail("--resume", f"no checkpoint in {args.out} (and no run was started there)")
    return 0


def _resume_scene(out: Path):
    """The checkpointed scene of ``out``, or None for a folder whose run died before its
    first checkpoint (started afresh). Raises CheckpointError."""
    from granjax import runs
    from granjax.dem.scene import Scene

    if not any((out / n).exists() for n in (runs.CHECKPOINT, runs.CHECKPOINT_PREVIOUS)):
        return None
    return Scene.from_json(runs.checkpoint_info(out)["scene"])


def run(args) -> int:
    status = _validate(args)
    if status:
        return status
    import contextlib
    import os

    from granjax import distributed, runs

    if args.no_compile_cache:
        os.environ["GRANJAX_COMPILE_CACHE"] = "0"

    distributed.initialize(args.cluster)
    writes = distributed.is_writer()
    quiet = args.quiet or not writes
    stack = contextlib.ExitStack()
    try:
        distributed.from_writer(lambda: stack.enter_context(runs.hold(args.out)) and None)
        with stack:
            return _run(args, writes, quiet)
    except (runs.RunLockedError, runs.DiskFullError) as e:
        print(f"granjax shear: failed: {e}", file=sys.stderr)
        return 1


def _run(args, writes: bool, quiet: bool) -> int:
    import dataclasses

    from granjax.config import write_run_config

    if writes:
        write_run_config(args, args.out, "shear",
                         update=("strain", "snapshots") if args.resume else None)

    import jax

    from granjax import compile_cache

    compile_cache.configure()  # the persistent compilation cache, unless turned off
    import numpy as np

    from granjax import distributed, runs
    from granjax.dem.scene import Scene

    saved = None
    if args.resume:
        try:
            saved = distributed.from_writer(lambda: _resume_scene(args.out))
        except runs.CheckpointError as e:
            print(f"granjax shear: failed: {e}", file=sys.stderr)
            return 1
        if saved is None:
            args.resume = False
            if not quiet:
                print(f"granjax shear: no checkpoint in {args.out}: its run died before its "
                      "first one, started afresh", file=sys.stderr)
    if saved is not None:
        snaps = saved.snapshot_strains if args.snapshots is None else tuple(args.snapshots)
        snaps = tuple(s for s in snaps if s <= args.strain + 1e-12)
        scene = dataclasses.replace(saved, strain=args.strain, snapshot_strains=snaps)
    else:
        snaps = Scene().snapshot_strains if args.snapshots is None else tuple(args.snapshots)
        sizes = {} if args.diameters is None else {
            "diameters": tuple(args.diameters), "size_distribution": args.size_distribution,
            "fractions": None if args.fractions is None else tuple(args.fractions),
            "size_spread": args.size_spread}
        try:
            scene = Scene(friction=args.friction[0], increment=args.increment,
                          strain=args.strain, snapshot_strains=snaps, dt_ratio=args.dt_ratio,
                          damping_ratio=args.damping, dtype=args.dtype,
                          **sizes).with_disks(args.disks)
            scene = scene.with_compaction(args.compaction)
        except ValueError as e:
            return _fail("arguments", str(e))

    if scene.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from granjax import io
    from granjax.dem import DEMError, compact, pressure_for_indentation, shear
    from granjax.runs import HISTORY_COLUMNS

    if args.devices is not None and args.devices > len(jax.local_devices()):
        return _fail("--devices", f"{args.devices} is more than the "
                     f"{len(jax.local_devices())} devices JAX sees (in this process)")
    import time

    wall = {}
    try:
        if args.resume:
            t0 = time.perf_counter()
            result = shear(scene, None, out=args.out, resume=True, progress=not quiet,
                           devices=args.devices)
            wall["shear"] = time.perf_counter() - t0
        else:
            seeds = [args.seed + k for k in range(args.assemblies)]
            mus = [args.friction[k % len(args.friction)] for k in range(args.assemblies)]
            t0 = time.perf_counter()
            if args.indentation is None:
                packed = compact(scene, seeds, friction=mus, progress=not quiet,
                                 devices=args.devices)
            else:
                scene, packed = pressure_for_indentation(
                    scene, seeds, args.indentation, friction=mus, progress=not quiet,
                    devices=args.devices)
            wall["compaction"] = time.perf_counter() - t0
            if writes:
                with runs.stop_when_full(args.out, runs.COMPACTION):
                    io.atomic_write_json(args.out / runs.COMPACTION, packed.summary())
            t0 = time.perf_counter()
            result = shear(scene, packed, out=args.out, progress=not quiet,
                           devices=args.devices)
            wall["shear"] = time.perf_counter() - t0
    except (DEMError, runs.CheckpointError) as e:
        print(f"granjax shear: failed: {e}", file=sys.stderr)
        return 1
    hist = result.history
    p0 = scene.pressure * scene.normal_stiffness
    report = {
        "scene": json.loads(scene.to_json()),
        "inertial_number": result.inertial_number.tolist(),
        "servo_error_mean": float(np.mean(hist[:, runs.column("p")] / p0 - 1)),
        "servo_error_max": float(np.max(np.abs(hist[:, runs.column("p")] / p0 - 1))),
        "final": [row.tolist() for row in hist[-result.assemblies.size:]],
        "history_columns": list(HISTORY_COLUMNS),
        "wall_seconds": wall,
        "processes": jax.process_count(),
    }
    if not writes:
        return 0
    with runs.stop_when_full(args.out, runs.RUN_RECORD):
        io.atomic_write_json(args.out / runs.RUN_RECORD, report)
    if not quiet:
        print(f"granjax shear: {result.assemblies.size} assemblies to strain {scene.strain}, "
              f"I = {result.inertial_number[0]:.3g}, servo error mean "
              f"{report['servo_error_mean']:+.2%} (max {report['servo_error_max']:.2%}); "
              f"wrote {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand alone (tests; the ``granjax`` dispatcher is the usual entry)."""
    parser = argparse.ArgumentParser(prog="granjax shear", description=DESCRIPTION,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(parser)
    args = parser.parse_args(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    return run(args)
