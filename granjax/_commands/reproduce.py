"""``granjax reproduce``: the paper end to end -> DIR/report.md + DIR/summary.json."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from granjax._commands._checks import add_process_arguments, check_finite, check_processes, fail

#: ``granjax`` gives this command one CPU device per core before JAX starts (sharding).
HOST_DEVICES = True

HELP = "reproduce the paper end to end: DEM runs, every figure, Table 2 -> report.md"
DESCRIPTION = (
    "Runs the whole chain of the paper at a scale: compaction, the main biaxial run, the "
    "friction sweep (one batch, one μ per assembly), the inertial-number series for the "
    "quasi-static limit, then every figure, Table 2, the deficit angles, DIR/summary.json and "
    "DIR/report.md (the paper's numbers beside ours). Prints the cost estimate first. "
    "--scale quick (default: 8 assemblies at I = 9.2e-5, a tenth of the paper's) takes about "
    "12 minutes on two CPU cores; --scale paper is the paper's 168 assemblies at its I "
    "(9.2e-4) with an I series down to 2.8e-5 (about an hour; resumable chunks). "
    "--resume continues an interrupted call into the same DIR. Several processes "
    "(--num-processes, the same command on each, the same --out): the DEM batches are "
    "sharded over all of them; process 0 alone writes DIR, holds its lock and makes the "
    "figures and the report."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from granjax.config import add_config_argument

    add_config_argument(parser)  # --config FILE; run() writes DIR/run.toml
    from granjax.scales import SCALES

    parser.add_argument("--scale", default="quick", choices=sorted(SCALES),
                        help="quick: 8 assemblies at increment 2e-7, dt 0.2 t_c (I = 9.2e-5); "
                        "paper: 168 at 2e-6 (I = 9.2e-4)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default reproduce-<scale>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue a previous call into --out (finished stages skipped)")
    parser.add_argument("--main-run", type=Path, default=None,
                        help="an existing `granjax shear` folder to use as the main run")
    parser.add_argument("--chunk", type=int, default=None,
                        help="largest batch per compaction/shear call (default: <= 32)")
    parser.add_argument("--rate", type=float, default=None,
                        help="particle-steps per second assumed by the cost estimate")
    parser.add_argument("--devices", type=int, default=None, metavar="N",
                        help="shard the assemblies over the first N JAX devices (default: all; "
                        "on CPU one per core)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or messages")
    parser.add_argument("--report-only", action="store_true",
                        help="only write --out/summary.json and --out/report.md again from its "
                        "analysis.json and plan.json (nothing run), with the study sections of "
                        "--sections")
    parser.add_argument("--sections", type=Path, default=Path("results"),
                        help="folder holding the studies' speed_accuracy/, sensitivity/, "
                        "stability/ sections for the report")
    add_process_arguments(parser)  # --coordinator, --num-processes, --process-id


def _fail(name: str, message: str) -> int:
    return fail("reproduce", name, message)


def _validate(args) -> int:
    """Exit status 2 with a message naming the argument; 0 if all is well (no JAX here).
    The folders (--out, --main-run) are checked by process 0, which alone reads them."""
    status = check_finite("reproduce", args) or check_processes("reproduce", args)
    if status:
        return status
    if args.chunk is not None and args.chunk < 1:
        return _fail("--chunk", f"{args.chunk} must be >= 1")
    if args.devices is not None and args.devices < 1:
        return _fail("--devices", f"{args.devices} must be >= 1")
    if args.rate is not None and not args.rate > 0:
        return _fail("--rate", f"{args.rate} must be > 0")
    if args.out is None:
        args.out = Path(f"reproduce-{args.scale}")
    if args.out.exists() and not args.out.is_dir():
        return _fail("--out", f"{args.out} is a file, not a folder")
    if args.cluster.process_id != 0:
        return 0
    if args.main_run is not None:
        if not args.main_run.is_dir():
            return _fail("--main-run", f"{args.main_run} is not a folder")
        from granjax import runs

        for need in (runs.HISTORY, runs.SNAPSHOTS):
            if not (args.main_run / need).exists():
                return _fail("--main-run", f"{args.main_run} has no {need} (not a granjax "
                             "shear folder)")
    from granjax.reproduce._chain import plan
    from granjax.scales import SCALES

    try:  # what reproduce() would refuse, refused before anything is written
        plan(SCALES[args.scale], main_run=args.main_run, chunk=args.chunk)
    except ValueError as e:
        flag = "--chunk" if "chunk" in str(e) else "--main-run"
        return _fail(flag, str(e).removeprefix("plan: "))
    out = args.out
    if args.resume and not (out / "plan.json").exists():
        return _fail("--resume", f"{out} holds no reproduction to resume (no plan.json)")
    if not args.resume and (out / "plan.json").exists():
        return _fail("--out", f"{out} already holds a reproduction; pass --resume to continue "
                     "it or choose another --out")
    return 0


def run(args) -> int:
    if args.report_only:
        out = args.out if args.out is not None else Path(f"reproduce-{args.scale}")
        from granjax.reproduce import render_report

        try:
            render_report(out, sections_root=args.sections)
        except FileNotFoundError as e:
            return _fail("--report-only", str(e))
        if not args.quiet:
            print(f"granjax reproduce: wrote {out}/summary.json and {out}/report.md")
        return 0
    status = _validate(args)
    if status:
        return status
    import contextlib

    from granjax import distributed, runs

    distributed.initialize(args.cluster)
    writes = distributed.is_writer()
    stack = contextlib.ExitStack()
    try:
        distributed.from_writer(lambda: stack.enter_context(runs.hold(args.out)) and None)
        with stack:
            return _run(args, writes, args.quiet or not writes)
    except runs.RunLockedError as e:
        print(f"granjax reproduce: failed: {e}", file=sys.stderr)
        return 1


def _run(args, writes: bool, quiet: bool) -> int:
    if writes:
        from granjax.config import write_run_config

        write_run_config(args, args.out, "reproduce", update=() if args.resume else None)
    import jax

    from granjax import compile_cache

    compile_cache.configure()  # the persistent compilation cache, unless turned off

    jax.config.update("jax_enable_x64", True)
    if args.devices is not None and args.devices > len(jax.local_devices()):
        return _fail("--devices", f"{args.devices} is more than the "
                     f"{len(jax.local_devices())} devices JAX sees (in this process)")
    from granjax.dem import DEMError
    from granjax.reproduce import RATE, reproduce

    log = (lambda *a, **k: None) if quiet else print
    try:
        reproduce(args.scale, args.out, resume=args.resume, main_run=args.main_run,
                  progress=not quiet, rate=args.rate or RATE, chunk=args.chunk, log=log,
                  devices=args.devices, sections_root=args.sections)
    except ValueError as e:
        return _fail("arguments", str(e))
    except DEMError as e:
        print(f"granjax reproduce: the main run failed: {e}", file=sys.stderr)
        return 1
    if not quiet:
        print(f"granjax reproduce: open {args.out}/report.md")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand alone (tests; the ``granjax`` dispatcher is the usual entry)."""
    parser = argparse.ArgumentParser(prog="granjax reproduce", description=DESCRIPTION,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))
