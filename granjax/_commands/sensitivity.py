"""``granjax sensitivity``: derivatives of a shear stage's outputs with respect to its
parameters or initial fields, forward or reverse mode, checked against central finite
differences.

Writes ``DIR/sensitivity.json`` (and ``DIR/run.toml``, ``DIR/compaction.json``). The scene
and the packings come from the flags ``granjax shear`` has for them (the same flags, the
same compaction); arguments are checked before JAX starts.
"""

from __future__ import annotations

import argparse
import sys

from granjax._commands import shear as _shear
from granjax._commands._checks import fail

HELP = ("derivatives of a shear stage's stresses, ratios and porosity with respect to its "
        "parameters or initial fields (forward or reverse mode, checked against finite "
        "differences)")
DESCRIPTION = (
    "Compact --assemblies mixtures (or read --initial packings) as granjax shear does, then "
    "shear them for --steps steps and differentiate each --output (history.csv's columns: "
    "q_over_p, solid_fraction = 1 - porosity, s11 ...) with respect to each --wrt "
    "(friction, kn, kt_ratio, damping, tangential-damping, pressure, increment; position, "
    "velocity, radius: the per-disk fields), in --mode forward (jvp) or reverse (vjp), each "
    "beside its central finite difference at the horizons chunk x 1, 3, 10, ... and --steps. "
    "Writes DIR/sensitivity.json: per output and parameter the value, derivative, "
    "finite_difference (per assembly, at --steps), relative_error and horizon (the longest "
    "horizon up to which derivative and difference agree within --tolerance)."
)

HOST_DEVICES = True

#: granjax shear's flags this command takes (the scene, the packings, where and how).
SHEAR_FLAGS = frozenset({
    "config", "assemblies", "friction", "disks", "diameters", "fractions",
    "size-distribution", "size-spread", "protocol", "constant-volume", "increment",
    "pressure", "normal-stiffness", "stiffness-ratio", "tangential-damping", "density",
    "inertia-factor", "initial", "seed", "out", "dt-ratio", "damping", "restitution", "law",
    "modulus", "poisson-ratio", "dtype", "devices", "compaction", "no-compile-cache", "quiet",
})
#: The file written into --out.
RESULT = "sensitivity.json"


class _Only:
    """A parser that takes only the flags named in ``keep`` (the others are dropped)."""

    def __init__(self, parser, keep):
        object.__setattr__(self, "_parser", parser)
        object.__setattr__(self, "_keep", keep)

    def add_argument(self, *names, **kwargs):
        if names[0].lstrip("-") in self._keep:
            return self._parser.add_argument(*names, **kwargs)
        return None

    def __getattr__(self, name):
        return getattr(self._parser, name)

    def __setattr__(self, name, value):
        setattr(self._parser, name, value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from granjax import _sensitivity_names as sensitivity

    _shear.add_arguments(_Only(parser, SHEAR_FLAGS))
    names = list(sensitivity.PARAMETERS) + list(sensitivity.FIELDS)
    parser.add_argument("--wrt", nargs="+", required=True, metavar="NAME",
                        help=f"inputs to differentiate with respect to: {', '.join(names)}")
    parser.add_argument("--output", nargs="+", default=["q_over_p"], metavar="NAME",
                        help=f"outputs: {', '.join(sensitivity.OUTPUTS)}")
    parser.add_argument("--steps", type=int, default=1000, metavar="N",
                        help="steps of the shear stage (the horizon)")
    parser.add_argument("--mode", choices=sensitivity.MODES, default="forward",
                        help="forward (jvp: all inputs in one pass) or reverse (vjp: one "
                        "backward sweep per output and horizon)")
    parser.add_argument("--chunk", type=int, default=100, metavar="N",
                        help="steps between neighbor-list rebuilds (the lists are fixed "
                        "inside a differentiated chunk)")
    parser.add_argument("--step", type=float, default=1e-6, metavar="H",
                        help="the finite difference's h, relative to each parameter (in "
                        "d_small for positions and radii)")
    parser.add_argument("--tolerance", type=float, default=0.01, metavar="TOL",
                        help="the relative error up to which a horizon counts as meaningful")
    parser.set_defaults(strain=None, cycles=None, amplitude=None, snapshots=None,
                        trajectory=None, resume=False, indentation=None)


def _validate(args) -> int:
    from granjax import _sensitivity_names as sensitivity

    # one process (granjax shear's process flags are not this command's)
    args.coordinator, args.num_processes, args.process_id = None, None, None
    status = _shear._validate(args, command="sensitivity")
    if status:
        return status
    if args.steps < 1:
        return fail("sensitivity", "--steps", f"{args.steps} must be >= 1")
    if args.chunk < 1:
        return fail("sensitivity", "--chunk", f"{args.chunk} must be >= 1")
    if not args.step > 0:
        return fail("sensitivity", "--step", f"{args.step} must be > 0 (the finite "
                    "difference's relative h)")
    if not args.tolerance > 0:
        return fail("sensitivity", "--tolerance", f"{args.tolerance} must be > 0")
    for name in args.wrt:
        try:
            sensitivity.check_names([name], ["q_over_p"], args.mode)
        except ValueError as e:
            return fail("sensitivity", "--wrt", str(e).removeprefix("wrt: "))
    try:
        sensitivity.check_names(args.wrt, args.output, args.mode)
    except ValueError as e:
        return fail("sensitivity", "--wrt" if str(e).startswith("wrt") else "--output", str(e))
    return 0


def _entry(s) -> dict:
    """One output's derivative with respect to one input, at the last horizon."""
    import numpy as np

    out = {"value": s.value[-1].tolist(), "derivative": s.derivative[-1].tolist()}
    if s.finite_difference is not None:
        horizon = np.asarray(s.horizon).astype(int)
        out.update(
            finite_difference=s.finite_difference[-1].tolist(),
            relative_error=float(s.relative_error[-1]),
            horizon=int(horizon[0]) if np.all(horizon == horizon[0]) else horizon.tolist(),
            step=np.asarray(s.step, np.float64).tolist(),
            relative_errors=np.asarray(s.relative_error, np.float64).tolist())
    if s.direction is not None:
        out["along"] = "a unit random direction per assembly (seed --seed)"
    return out


def run(args) -> int:
    status = _validate(args)
    if status:
        return status
    import os

    if args.no_compile_cache:
        os.environ["GRANJAX_COMPILE_CACHE"] = "0"
    from granjax.config import write_run_config

    write_run_config(args, args.out, "sensitivity")
    import time

    import jax

    from granjax import compile_cache

    compile_cache.configure()
    quiet = args.quiet
    try:
        scene = _shear.new_scene(args, (0.0,), 0.5)
    except ValueError as e:
        return fail("sensitivity", "arguments", str(e))
    if scene.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import json

    import numpy as np

    from granjax import io, runs, sensitivity
    from granjax.dem import DEMError

    if args.devices is not None and args.devices > len(jax.local_devices()):
        return fail("sensitivity", "--devices", f"{args.devices} is more than the "
                    f"{len(jax.local_devices())} devices JAX sees")
    wall = {}
    try:
        t0 = time.perf_counter()
        try:
            scene, packed = _shear.new_packings(args, scene, quiet)
        except ValueError as e:
            if args.initial is None:
                raise
            return fail("sensitivity", "--initial", str(e))
        wall["compaction"] = time.perf_counter() - t0
        io.atomic_write_json(args.out / runs.COMPACTION, {"packings": packed.summary()})
        t0 = time.perf_counter()
        if not quiet:
            print(f"granjax sensitivity: {args.mode} mode, {len(args.wrt)} inputs, "
                  f"{args.steps} steps ...", file=sys.stderr)
        result = sensitivity.derivatives(
            _shear._stage(args), packed, args.wrt, args.output, args.steps, mode=args.mode,
            chunk=min(args.chunk, args.steps), step=args.step, tolerance=args.tolerance,
            seed=args.seed)
        wall["derivatives"] = time.perf_counter() - t0
    except DEMError as e:
        print(f"granjax sensitivity: failed: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        return fail("sensitivity", "arguments", str(e))
    b = packed.size
    first = next(iter(result.values()))
    table: dict = {}
    for (output, wrt), s in result.items():
        table.setdefault(output, {})[wrt] = _entry(s)
    report = {
        "scene": json.loads(scene.to_json()),
        "protocol": args.protocol, "mode": args.mode, "steps": int(args.steps),
        "chunk": int(min(args.chunk, args.steps)),
        "horizons": np.asarray(first.horizons).tolist(), "tolerance": args.tolerance,
        "assemblies": b, "seeds": list(packed.seeds),
        "derivatives": table,
        "parameters": {w: sensitivity.PARAMETERS.get(w, sensitivity.FIELDS.get(w))
                       for w in {w for _, w in result}},
        "wall_seconds": wall,
    }
    io.atomic_write_json(args.out / RESULT, report)
    if not quiet:
        for (output, wrt), s in result.items():
            err = "" if s.relative_error is None else (
                f", relative error {s.relative_error[-1]:.2e}, horizon "
                f"{int(np.min(s.horizon))}")
            print(f"  d {output} / d {wrt}: {np.mean(s.derivative[-1]):+.6g} (mean over "
                  f"{b}){err}", file=sys.stderr)
        print(f"granjax sensitivity: wrote {args.out / RESULT}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand alone (tests; the ``granjax`` dispatcher is the usual entry)."""
    parser = argparse.ArgumentParser(prog="granjax sensitivity", description=DESCRIPTION,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(parser)
    args = parser.parse_args(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    return run(args)
