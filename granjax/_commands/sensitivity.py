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
    "horizon up to which derivative and difference agree within --tolerance, or within the "
    "difference's rounding level). --critical-state instead differences window means of "
    "paired runs to --strain at theta (1 +- h), with standard errors."
)

HOST_DEVICES = True

#: granjax shear's flags this command takes (the scene, the packings, where and how).
SHEAR_FLAGS = frozenset({
    "config", "assemblies", "friction", "disks", "diameters", "fractions",
    "size-distribution", "size-spread", "protocol", "constant-volume", "increment",
    "pressure", "normal-stiffness", "stiffness-ratio", "tangential-damping", "density",
    "inertia-factor", "initial", "seed", "out", "dt-ratio", "damping", "restitution", "law",
    "modulus", "poisson-ratio", "tangential-law", "dtype", "devices", "compaction",
    "no-compile-cache", "quiet", "strain",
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
    parser.add_argument("--step", type=float, nargs="+", default=None, metavar="H",
                        help="the finite difference's h, relative to each parameter (in "
                        "d_small for positions and radii; default 1e-6); with "
                        "--critical-state the relative steps tried (default "
                        f"{' '.join(map(str, sensitivity.CRITICAL_STEPS))})")
    parser.add_argument("--tolerance", type=float, default=0.01, metavar="TOL",
                        help="the relative error up to which a horizon counts as meaningful")
    parser.add_argument("--critical-state", action="store_true",
                        help="critical-state derivatives instead: each packing sheared to "
                        "--strain at theta (1 +- h) for each h, all in one batch, the "
                        "statistics' window means differenced pair by pair (with a standard "
                        "error); outputs: "
                        f"{', '.join(sensitivity.CRITICAL_STATISTICS)}")
    parser.add_argument("--window", type=float, nargs=2, default=None, metavar=("FROM", "TO"),
                        help="with --critical-state: the critical-state strain window "
                        "(default the last 36 %% of --strain)")
    parser.set_defaults(cycles=None, amplitude=None, snapshots=None,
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
    if args.critical_state:
        strain = _shear.DEFAULT_STRAIN if args.strain is None else args.strain
        if args.window is not None and not 0 <= args.window[0] < args.window[1] <= strain:
            return fail("sensitivity", "--window", f"{args.window} must lie in [0, --strain "
                        f"{strain}] and increase")
        try:
            sensitivity.check_critical(args.wrt, args.output,
                                       args.step or sensitivity.CRITICAL_STEPS)
        except ValueError as e:
            text = str(e)
            flag = ("--wrt" if text.startswith("wrt") else "--step" if text.startswith("step")
                    else "--output")
            return fail("sensitivity", flag, text.removeprefix("wrt: "))
        return 0
    if args.window is not None:
        return fail("sensitivity", "--window", "applies to --critical-state")
    if args.step is not None and len(args.step) != 1:
        return fail("sensitivity", "--step", f"{args.step}: one value (several only with "
                    "--critical-state)")
    if args.step is not None and not args.step[0] > 0:
        return fail("sensitivity", "--step", f"{args.step[0]} must be > 0 (the finite "
                    "difference's relative h)")
    if not args.tolerance > 0:
        return fail("sensitivity", "--tolerance", f"{args.tolerance} must be > 0")
    try:
        sensitivity.check_names(args.wrt, args.output, args.mode)
    except ValueError as e:
        text = str(e)
        return fail("sensitivity", "--wrt" if text.startswith("wrt") else "--output",
                    text.removeprefix("wrt: "))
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
        if args.critical_state:
            return _critical(args, scene, packed, wall, t0, quiet)
        result = sensitivity.derivatives(
            _shear._stage(args), packed, args.wrt, args.output, args.steps, mode=args.mode,
            chunk=min(args.chunk, args.steps), step=1e-6 if args.step is None else args.step[0],
            tolerance=args.tolerance, seed=args.seed)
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


def _critical(args, scene, packed, wall, t0, quiet) -> int:
    """--critical-state: the paired runs in DIR/runs, sensitivity.json with ``se``."""
    import json
    import time

    import numpy as np

    from granjax import io, sensitivity

    stage = _shear._stage(args)
    result = sensitivity.critical_state(
        stage, packed, args.wrt, args.output, args.step or sensitivity.CRITICAL_STEPS,
        out=args.out / "runs", window=None if args.window is None else tuple(args.window),
        progress=not quiet, devices=args.devices)
    wall["derivatives"] = time.perf_counter() - t0
    inc = np.asarray(stage.increments(packed.scene, packed.size), np.float64)
    horizon = np.rint(stage.strain / inc).astype(int)
    table: dict = {}
    for name in dict.fromkeys(k[0] for k in result):
        for w in dict.fromkeys(k[1] for k in result):
            tries = [v for k, v in result.items() if k[0] == name and k[1] == w]
            pick = sensitivity.chosen_step(tries)
            table.setdefault(name, {})[w] = {
                "value": pick.value, "value_se": pick.value_se, "curvature": pick.curvature,
                "derivative": pick.derivative, "se": pick.se,
                "finite_difference": pick.derivative,
                "relative_error": abs(pick.se / pick.derivative) if pick.derivative else None,
                "horizon": int(horizon[0]) if np.all(horizon == horizon[0])
                else horizon.tolist(),
                "step": pick.step,
                "steps": [{"step": t.step, "derivative": t.derivative, "se": t.se,
                           "per_packing": t.per_packing.tolist()} for t in tries]}
    lo, hi = (0.64 * stage.strain, stage.strain) if args.window is None else args.window
    report = {
        "scene": json.loads(scene.to_json()), "protocol": args.protocol,
        "mode": "critical-state", "strain": stage.strain, "window": [lo, hi],
        "steps": int(np.max(horizon)), "chunk": int(args.chunk),
        "horizons": [int(np.max(horizon))], "tolerance": args.tolerance,
        "assemblies": packed.size, "seeds": list(packed.seeds), "derivatives": table,
        "statistics": "window means per assembly (granjax.analysis.run_statistics); the "
                      "value: their mean over the packings at theta (value_se its standard "
                      "error), curvature: the mean of (S(theta (1 + h)) - 2 S(theta) + "
                      "S(theta (1 - h))) / (h theta)^2; the derivative: the mean over the "
                      "packings of (S(theta (1 + h)) - "
                      "S(theta (1 - h))) / (2 h theta), se its standard error over them, "
                      "relative_error se / |derivative|, h: the largest tried that agrees "
                      "with the smallest within two standard errors",
        "wall_seconds": wall,
    }
    io.atomic_write_json(args.out / RESULT, report)
    if not quiet:
        for name, row in table.items():
            for w, e in row.items():
                print(f"  d {name} / d {w}: {e['derivative']:+.4g} ± {e['se']:.2g} "
                      f"(h = {e['step']:g})", file=sys.stderr)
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
