"""Argument checks shared by the subcommands: each runs before JAX starts and before anything
is written, and answers a bad argument with exit status 2 and one line naming it and what
is allowed (``granjax COMMAND: error: --FLAG: ...``). No JAX here."""

from __future__ import annotations

import argparse
import math
import sys


def fail(command: str, name: str, message: str) -> int:
    """Print ``granjax COMMAND: error: NAME: MESSAGE`` to stderr; returns the exit status 2."""
    print(f"granjax {command}: error: {name}: {message}", file=sys.stderr)
    return 2


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def non_finite(args: argparse.Namespace) -> tuple[str, object] | None:
    """The first float argument (or list of floats) of ``args`` holding NaN or an infinity,
    as (flag, value); None when every one is finite. Values read from ``--config`` are
    arguments too (they are the flags' defaults)."""
    for dest, value in vars(args).items():
        if dest.startswith("_"):
            continue
        items = value if isinstance(value, (list, tuple)) else [value]
        if any(isinstance(v, float) and not math.isfinite(v) for v in items):
            return _flag(dest), value
    return None


def check_finite(command: str, args: argparse.Namespace) -> int:
    """Exit status 2 naming the first non-finite float argument (:func:`non_finite`), else 0."""
    bad = non_finite(args)
    if bad is None:
        return 0
    flag, value = bad
    if isinstance(value, (list, tuple)) and len(value) == 1:
        value = value[0]  # a per-assembly flag given one value: name that value
    return fail(command, flag, f"{value} is not a finite number")


def check_snapshots(command: str, snapshots, strain: float) -> int:
    """Exit status 2 unless the ``--snapshots`` strains lie in [0, ``strain``] and increase
    strictly; else 0."""
    for s in snapshots or ():
        if s < 0 or s > strain + 1e-12:
            return fail(command, "--snapshots", f"strain {s} is outside [0, --strain = {strain}]")
    snapshots = list(snapshots or ())
    if any(b <= a for a, b in zip(snapshots, snapshots[1:], strict=False)):
        return fail(command, "--snapshots", f"{snapshots} must be strictly increasing")
    return 0


def add_process_arguments(parser: argparse.ArgumentParser) -> None:
    """--coordinator, --num-processes, --process-id (:mod:`granjax.distributed`)."""
    parser.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                        help="address of process 0 for a run over several processes (default: "
                        "$JAX_COORDINATOR_ADDRESS; under SLURM, JAX's choice)")
    parser.add_argument("--num-processes", type=int, default=None, metavar="N",
                        help="processes of the run, each started with the same command "
                        "(default: $JAX_NUM_PROCESSES, else $SLURM_NTASKS, else 1)")
    parser.add_argument("--process-id", type=int, default=None, metavar="K",
                        help="this process, 0 .. N-1; process 0 alone writes --out (default: "
                        "$JAX_PROCESS_ID, else $SLURM_PROCID)")


def check_processes(command: str, args: argparse.Namespace) -> int:
    """Resolve the process flags into ``args.cluster`` (:func:`granjax.distributed.resolve`);
    exit status 2 naming the flag for a bad one, else 0."""
    from granjax import distributed

    try:
        args.cluster = distributed.resolve(args.coordinator, args.num_processes,
                                           args.process_id)
    except ValueError as e:
        text = str(e)
        flag = next((f for f in ("--coordinator", "--process-id", "--num-processes")
                     if text.startswith(f)), None)
        if flag is None:  # a bad environment variable, named in the message
            return fail(command, "--num-processes", text)
        return fail(command, flag, text[len(flag):].lstrip(" ="))
    return 0


def check_models(args: argparse.Namespace) -> int:
    """``granjax models``: exit status 2 naming the flag for a scene no model can take
    (n̄ outside Model I's (2, n_max), sizes, fractions, μ), else 0."""
    status = check_finite("models", args)
    if status:
        return status
    if args.l_max < 4:
        return fail("models", "--l-max", f"{args.l_max} must be >= 4")
    if args.n_max < 3:
        return fail("models", "--n-max", f"{args.n_max} must be >= 3")
    lo, hi = 2 * args.l_max / (args.l_max - 2), min(6, args.n_max)
    if not lo < args.mean_coordination < hi:
        return fail("models", "--mean-coordination", f"{args.mean_coordination} must lie in "
                    f"({lo:.4g}, {hi:.4g}) (Model I: l̄ = 2n̄/(n̄ - 2) in (3, --l-max = "
                    f"{args.l_max}), n̄ < --n-max = {args.n_max})")
    if any(d <= 0 for d in args.diameters):
        return fail("models", "--diameters", f"{args.diameters} must all be > 0")
    if len(args.fractions) != len(args.diameters) or any(f < 0 for f in args.fractions):
        return fail("models", "--fractions", f"{args.fractions} must be one number >= 0 per "
                    f"diameter ({len(args.diameters)})")
    if abs(sum(args.fractions) - 1) > 1e-3:
        return fail("models", "--fractions", f"{args.fractions} must sum to 1 (within 1e-3)")
    if args.friction < 0:
        return fail("models", "--friction", f"{args.friction} must be >= 0")
    return 0
