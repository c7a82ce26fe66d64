"""``granjax shear``: compact a batch of random mixtures (or start from given packings) and
shear it, biaxially or in simple shear, monotonically or in cycles, at each assembly's p.

Writes ``DIR/snapshots/*.npz`` (one per assembly and snapshot strain, the snapshot format of
:mod:`granjax.io`), ``DIR/history.csv``, ``DIR/checkpoint.npz``, ``DIR/compaction.json``,
``DIR/run.json`` and, with ``--trajectory``, ``DIR/trajectory/a*.gsd``. Arguments are
checked before JAX starts; JAX is imported inside ``run``.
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

HELP = ("compact random mixtures (or read packings) and shear them, biaxially or in simple "
        "shear, at constant mean stress (DEM)")
DESCRIPTION = (
    "Compact --assemblies random sparse mixtures of --disks disks (the paper's 468:208 "
    "small:large fractions) isotropically to p = 2e-4 kn, then compress the cell width by "
    "--increment of strain per step up to --strain while a servo on the height holds p. "
    "Snapshots at --snapshots strains (0 = the compacted state) go to DIR/snapshots, one row "
    "per assembly per 1e-3 of strain to DIR/history.csv, checkpoints to DIR/checkpoint.npz "
    "(--resume continues from it, bit-identically; on a folder whose run died before its "
    "first checkpoint it starts that run afresh). Several processes (--num-processes, "
    "the same command on each): the batch is sharded over all of them, process 0 alone "
    "writes DIR. --protocol simple-shear tilts the cell instead (--increment and --strain are "
    "shear strains; the height servo holds p, or --constant-volume); --cycles N --amplitude A "
    "reverse the strain at +-A for N cycles (no --strain: the snapshots and the history count "
    "the accumulated path). --pressure, --increment, --damping, --tangential-damping, "
    "--normal-stiffness and --stiffness-ratio take one value or several, cycled over the "
    "assemblies like --friction (an inertial-number series in one batch). --initial FILE... "
    "starts from LAMMPS data files or granjax snapshots, one per assembly, instead of "
    "compacting. Units: small diameter 1, kn 1, density 1."
)

#: granjax.cli gives this command one CPU device per core before JAX starts (XLA_FLAGS).
HOST_DEVICES = True

#: --protocol values and the stage each names.
PROTOCOLS = ("biaxial", "simple-shear")
#: The final strain of a monotonic run when --strain is not given.
DEFAULT_STRAIN = 0.25
#: The per-assembly flags (cycled over the assemblies) and the Scene field of their first.
PER_ASSEMBLY = ("friction", "increment", "pressure", "damping", "tangential_damping",
                "normal_stiffness", "stiffness_ratio", "rolling_friction")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from granjax.config import add_config_argument
    from granjax.dem.scene import LAWS, TANGENTIAL_LAWS

    add_config_argument(parser)  # --config FILE; run() writes DIR/run.toml
    parser.add_argument("--assemblies", type=int, default=8, help="assemblies in the batch")
    parser.add_argument("--friction", type=float, nargs="+", default=[0.5], metavar="MU",
                        help="friction coefficient(s), cycled over the assemblies")
    parser.add_argument("--rolling-friction", type=float, nargs="+", default=[0.0],
                        metavar="MU_R",
                        help="rolling-resistance coefficient(s) mu_r >= 0 (dimensionless: the "
                        "rolling moment is capped at mu_r R* f_n, R* = r_i r_j / (r_i + r_j); "
                        "a spring-slider as LAMMPS's rolling sds, k_r = kn), cycled over the "
                        "assemblies; 0 everywhere compiles no rolling part")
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
    parser.add_argument("--protocol", choices=PROTOCOLS, default="biaxial",
                        help="biaxial compression (the paper's) or simple shear (the cell tilts; "
                        "LAMMPS fix deform xy erate)")
    parser.add_argument("--constant-volume", action="store_true",
                        help="simple shear at fixed height (no servo) instead of constant p")
    parser.add_argument("--increment", type=float, nargs="+", default=[1e-6], metavar="X",
                        help="strain per step (biaxial: compressive engineering strain; simple "
                        "shear: shear strain), cycled over the assemblies")
    parser.add_argument("--strain", type=float, default=None,
                        help="final strain (default 0.25; none with --cycles)")
    parser.add_argument("--cycles", type=int, default=None, metavar="N",
                        help="cyclic loading: N cycles 0 -> +A -> -A -> 0 (needs --amplitude)")
    parser.add_argument("--amplitude", type=float, default=None, metavar="A",
                        help="strain amplitude of the cycles")
    parser.add_argument("--pressure", type=float, nargs="+", default=[2e-4], metavar="P",
                        help="target mean stress p0 / kn, cycled over the assemblies")
    parser.add_argument("--normal-stiffness", type=float, nargs="+", default=[1.0],
                        metavar="KN", help="normal contact stiffness kn, cycled over the "
                        "assemblies (the unit of stress is kn of the scene: 1)")
    parser.add_argument("--stiffness-ratio", type=float, nargs="+", default=[1.0],
                        metavar="R", help="kt / kn, cycled over the assemblies")
    parser.add_argument("--tangential-damping", type=float, nargs="+", default=[0.5],
                        metavar="F", help="tangential damping ratio as a fraction of the "
                        "normal one, cycled over the assemblies")
    parser.add_argument("--density", type=float, default=1.0, help="grain density")
    parser.add_argument("--inertia-factor", type=float, default=1.0, metavar="F",
                        help="moment of inertia F m r^2 / 2 (1: a uniform disk)")
    parser.add_argument("--initial", type=Path, nargs="+", default=None, metavar="FILE",
                        help="start from these packings, one per assembly (LAMMPS data files, "
                        "or granjax snapshots .npz) instead of compacting random mixtures")
    parser.add_argument("--trajectory", type=float, default=None, metavar="DSTRAIN",
                        help="append a frame every DSTRAIN of strain to DIR/trajectory/a*.gsd "
                        "(GSD: OVITO and the gsd package read it; needs granjax[trajectory])")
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
    parser.add_argument("--damping", type=float, nargs="+", default=None, metavar="Z",
                        help="normal contact damping ratio, cycled over the assemblies "
                        "(tangential: Z times --tangential-damping); 0.37 when neither it "
                        "nor --restitution is given (the LAMMPS peer's gamma_n = 1 is "
                        "0.31-0.47 depending on the pair)")
    parser.add_argument("--restitution", type=float, nargs="+", default=None, metavar="E",
                        help="damping by the coefficient of restitution e in (0, 1] of a "
                        "head-on collision, cycled over the assemblies: the normal damping "
                        "ratio that gives e under --law (exclusive with --damping)")
    parser.add_argument("--law", choices=LAWS, default="linear",
                        help="normal contact law: linear (fn = kn delta) or hertz (fn = (4/3) "
                        "E* sqrt(R*) delta^(3/2), with --modulus and --poisson-ratio); the "
                        "tangential spring is kt = --stiffness-ratio x kn in both")
    parser.add_argument("--tangential-law", choices=TANGENTIAL_LAWS, default="linear",
                        help="tangential contact law: linear (Cundall-Strack, kt = "
                        "--stiffness-ratio x kn) or mindlin (with --law hertz: kt = 8 G* "
                        "sqrt(R* delta), G* = E / (4 (2 - nu) (1 + nu)); --stiffness-ratio "
                        "not used)")
    parser.add_argument("--modulus", type=float, default=None, metavar="E",
                        help="Hertz law: Young's modulus E of the disks in kn / d_small "
                        "(force per length^2, kn and the small diameter being the units); "
                        "required with --law hertz")
    parser.add_argument("--poisson-ratio", type=float, default=0.3, metavar="NU",
                        help="Hertz law: Poisson's ratio nu in (-1, 0.5); E* = E / (2 (1 - "
                        "nu^2))")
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


def _fail(name: str, message: str, command: str = "shear") -> int:
    return fail(command, name, message)


_fail_as = _fail


def _validate(args, command: str = "shear") -> int:
    """Exit status 2 with a message naming the argument; 0 if all is well (no JAX here).
    ``command``: the command the messages name (another command's flags shared with
    ``granjax shear``, the others at their defaults)."""
    import functools

    from granjax import runs
    from granjax.dem.scene import STABILITY_LIMIT

    _fail = functools.partial(_fail_as, command=command)
    status = check_finite(command, args)
    if status:
        return status
    if args.assemblies < 1:
        return _fail("--assemblies", f"{args.assemblies} must be >= 1")
    if any(mu < 0 for mu in args.friction):
        return _fail("--friction", f"{args.friction} must all be >= 0")
    bad = [m for m in getattr(args, "rolling_friction", [0.0]) if not 0 <= m < float("inf")]
    if bad:
        return _fail("--rolling-friction", f"{bad[0]} must be >= 0 (0: no rolling part)")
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
    bad = [x for x in args.increment if not x > 0]
    if bad:
        return _fail("--increment", f"{bad[0]} must be > 0")
    if args.cycles is not None or args.amplitude is not None:
        if args.cycles is None or args.amplitude is None:
            return _fail("--cycles", "--cycles and --amplitude go together")
        if args.cycles < 1:
            return _fail("--cycles", f"{args.cycles} must be >= 1")
        if not 0 < args.amplitude < 0.5:
            return _fail("--amplitude", f"{args.amplitude} must be in (0, 0.5)")
        if args.strain is not None:
            return _fail("--strain", "is not used with --cycles (the run ends after its cycles)")
        if max(args.increment) > args.amplitude:
            return _fail("--increment", f"{max(args.increment)} is larger than --amplitude "
                         f"{args.amplitude}")
        reach = 4 * args.cycles * args.amplitude
    else:
        strain = DEFAULT_STRAIN if args.strain is None else args.strain
        top = 10.0 if args.protocol == "simple-shear" else 0.9
        if not 0 < strain < top:
            return _fail("--strain", f"{strain} must be in (0, {top})")
        if max(args.increment) > strain:
            return _fail("--increment", f"{max(args.increment)} is larger than --strain "
                         f"{strain}")
        reach = strain
    if args.constant_volume and args.protocol != "simple-shear":
        return _fail("--constant-volume", "applies to --protocol simple-shear")
    status = check_snapshots(command, args.snapshots, reach)
    if status:
        return status
    for name in ("pressure", "normal_stiffness", "stiffness_ratio", "density",
                 "inertia_factor"):
        values = getattr(args, name)
        for v in (values if isinstance(values, list) else [values]):
            if not v > 0:
                return _fail("--" + name.replace("_", "-"), f"{v} must be > 0")
    bad = [v for v in args.tangential_damping if v < 0]
    if bad:
        return _fail("--tangential-damping", f"{bad[0]} must be >= 0")
    if args.indentation is not None and len(set(args.pressure)) > 1:
        return _fail("--indentation", "sets one pressure for the batch (allowed: one "
                     "--pressure value with it)")
    if args.trajectory is not None and not 0 < args.trajectory <= reach:
        return _fail("--trajectory", f"{args.trajectory} must be in (0, {reach}]")
    if args.initial is not None:
        if args.resume:
            return _fail("--initial", "applies to a new run, not to --resume")
        if args.indentation is not None:
            return _fail("--initial", "and --indentation exclude each other (a given packing "
                         "is not recompacted)")
        if len(args.initial) != args.assemblies:
            return _fail("--initial", f"{len(args.initial)} files for --assemblies "
                         f"{args.assemblies} (allowed: one per assembly)")
        for path in args.initial:
            if not path.is_file():
                return _fail("--initial", f"{path} is not a file")
    if not args.dt_ratio > 0:
        return _fail("--dt-ratio", f"{args.dt_ratio} must be > 0")
    if args.dt_ratio > STABILITY_LIMIT:
        return _fail("--dt-ratio", f"{args.dt_ratio} is above the stability limit "
                     f"{STABILITY_LIMIT:.4f}")
    bad = [z for z in (args.damping or []) if not z >= 0]
    if bad:
        return _fail("--damping", f"{bad[0]} must be >= 0")
    if args.restitution is not None:
        if args.damping is not None:
            return _fail("--restitution", "and --damping exclude each other (allowed: one "
                         "way of giving the damping)")
        bad = [e for e in args.restitution if not 0 < e <= 1]
        if bad:
            return _fail("--restitution", f"{bad[0]} must be in (0, 1]")
    if args.law == "hertz":
        if args.modulus is None or not 0 < args.modulus < float("inf"):
            return _fail("--modulus", f"{args.modulus} must be > 0 (in kn / d_small) for "
                         "--law hertz")
    elif args.modulus is not None:
        return _fail("--modulus", "applies to --law hertz")
    if getattr(args, "tangential_law", "linear") == "mindlin" and args.law != "hertz":
        return _fail("--tangential-law", "mindlin needs --law hertz (its stiffness is the "
                     "Hertz contact's)")
    if not -1 < args.poisson_ratio < 0.5:
        return _fail("--poisson-ratio", f"{args.poisson_ratio} must be in (-1, 0.5)")
    if args.indentation is not None and not 0 < args.indentation < 0.05:
        return _fail("--indentation", f"{args.indentation} must be in (0, 0.05)")
    if args.indentation is not None and args.resume:
        return _fail("--indentation", "applies to a new run, not to --resume")
    if args.devices is not None and args.devices < 1:
        return _fail("--devices", f"{args.devices} must be >= 1")
    status = check_processes(command, args)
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


def _reach(args) -> float:
    """The accumulated path strain of the run the flags ask for."""
    if args.cycles is not None:
        return 4 * args.cycles * args.amplitude
    return DEFAULT_STRAIN if args.strain is None else args.strain


def _per_assembly(args) -> dict:
    """{name: (B,) values} of the per-assembly flags (cycled over the assemblies)."""
    b = args.assemblies
    out = {}
    for name in PER_ASSEMBLY:
        if name == "increment":
            continue  # the stage's
        values = getattr(args, name, None)
        if values is None:  # a command without the flag (granjax sensitivity: no rolling)
            continue
        out[name] = [values[k % len(values)] for k in range(b)]
    return out


def _damping(args) -> list[float]:
    """The normal damping ratios of the assemblies: --damping's, or those that give
    --restitution's e under --law (:func:`granjax.dem.contact.damping_for_restitution`), or
    the scene's 0.37."""
    if args.restitution is not None:
        from granjax.dem.contact import damping_for_restitution

        e = [args.restitution[k % len(args.restitution)] for k in range(args.assemblies)]
        return [float(z) for z in damping_for_restitution(e, args.law)]
    return [0.37] if args.damping is None else list(args.damping)


def _increments(args):
    inc = [args.increment[k % len(args.increment)] for k in range(args.assemblies)]
    return inc[0] if len(set(inc)) == 1 else tuple(inc)


def _stage(args):
    """The stage the flags ask for (:class:`granjax.dem.Biaxial` or
    :class:`granjax.dem.SimpleShear`)."""
    from granjax.dem import Biaxial, SimpleShear

    kw = {"increment": _increments(args)}
    if args.cycles is not None:
        kw.update(cycles=args.cycles, amplitude=args.amplitude)
    else:
        kw["strain"] = DEFAULT_STRAIN if args.strain is None else args.strain
    if args.protocol == "simple-shear":
        return SimpleShear(constant_volume=args.constant_volume, **kw)
    return Biaxial(**kw)


def _resumed_stage(args):
    """The checkpoint's stage, with a new final ``--strain`` where one is given."""
    import dataclasses

    from granjax import distributed, runs
    from granjax.dem.stages import Biaxial, stage_from_json

    # the writer's checkpoint (the other processes of a run may have no folder)
    info = distributed.from_writer(lambda: runs.checkpoint_info(args.out))
    if "stage" not in info:  # a checkpoint from before stages: the paper's biaxial run
        saved = Biaxial(strain=args.strain or DEFAULT_STRAIN)
    else:
        saved = stage_from_json(info["stage"])
    if args.strain is not None and getattr(saved, "cycles", None) is None:
        saved = dataclasses.replace(saved, strain=args.strain)
    return saved


def new_scene(args, snapshots, reach: float):
    """The Scene of a new run from the flags shared by the commands that compact or read
    packings (``granjax shear``, ``granjax sensitivity``). Sets ``args.damping`` (the damping
    ratios of --damping or --restitution). Raises ValueError (a defective combination)."""
    from granjax.dem.scene import Scene

    sizes = {} if args.diameters is None else {
        "diameters": tuple(args.diameters), "size_distribution": args.size_distribution,
        "fractions": None if args.fractions is None else tuple(args.fractions),
        "size_spread": args.size_spread}
    args.damping = _damping(args)
    scene = Scene(friction=args.friction[0], increment=args.increment[0],
                  strain=reach, snapshot_strains=snapshots, dt_ratio=args.dt_ratio,
                  damping_ratio=args.damping[0], dtype=args.dtype,
                  pressure=args.pressure[0], normal_stiffness=args.normal_stiffness[0],
                  stiffness_ratio=args.stiffness_ratio[0],
                  tangential_damping=args.tangential_damping[0], density=args.density,
                  inertia_factor=args.inertia_factor, law=args.law,
                  modulus=args.modulus, poisson_ratio=args.poisson_ratio,
                  rolling_friction=getattr(args, "rolling_friction", [0.0])[0],
                  tangential_law=getattr(args, "tangential_law", "linear"),
                  **sizes).with_disks(args.disks)
    return scene.with_compaction(args.compaction)


def new_packings(args, scene, quiet: bool):
    """(scene, Assemblies) of a new run: --initial's files, or the compaction of --assemblies
    mixtures (seeds from --seed; --indentation's pressure). Raises ValueError (the files)."""
    from granjax.dem import compact, pressure_for_indentation

    seeds = [args.seed + k for k in range(args.assemblies)]
    values = _per_assembly(args)
    if args.initial is not None:
        from granjax.dem.assemblies import from_files

        packed = from_files(args.initial, base=scene, **values)
        return packed.scene, packed
    if args.indentation is None:
        return scene, compact(scene, seeds, progress=not quiet, devices=args.devices, **values)
    return pressure_for_indentation(scene, seeds, args.indentation,
                                    friction=values["friction"], progress=not quiet,
                                    devices=args.devices,
                                    rolling_friction=values.get("rolling_friction"))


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
        strain = args.strain if args.strain is not None else None
        snaps = saved.snapshot_strains if args.snapshots is None else tuple(args.snapshots)
        if strain is not None:
            snaps = tuple(s for s in snaps if s <= strain + 1e-12)
        scene = dataclasses.replace(saved, strain=strain or saved.strain,
                                    snapshot_strains=snaps)
    else:
        reach = _reach(args)
        snaps = Scene().snapshot_strains if args.snapshots is None else tuple(args.snapshots)
        if args.snapshots is None:
            snaps = tuple(s for s in snaps if s <= reach + 1e-12)
        try:
            scene = new_scene(args, snaps, reach)
        except ValueError as e:
            return _fail("arguments", str(e))

    if scene.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from granjax import io
    from granjax.dem import DEMError, shear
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
                           devices=args.devices, strain=args.strain,
                           stage=_resumed_stage(args), trajectory=args.trajectory)
            wall["shear"] = time.perf_counter() - t0
        else:
            t0 = time.perf_counter()
            try:
                scene, packed = new_packings(args, scene, quiet)
            except ValueError as e:
                if args.initial is None:
                    raise
                return _fail("--initial", str(e))
            wall["compaction"] = time.perf_counter() - t0
            if writes:
                with runs.stop_when_full(args.out, runs.COMPACTION):
                    io.atomic_write_json(args.out / runs.COMPACTION,
                                         {"packings": packed.summary()})
            t0 = time.perf_counter()
            result = shear(scene, packed, out=args.out, progress=not quiet,
                           devices=args.devices, stage=_stage(args),
                           trajectory=args.trajectory)
            wall["shear"] = time.perf_counter() - t0
    except (DEMError, runs.CheckpointError) as e:
        print(f"granjax shear: failed: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # what the stage refuses of the packings (a tilted cell ...)
        return _fail("arguments", str(e))
    hist = result.history
    asm = result.assemblies
    p0 = (np.asarray(asm.pressure) * np.asarray(asm.normal_stiffness))[
        hist[:, runs.column("assembly")].astype(int)]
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
        print(f"granjax shear: {result.assemblies.size} assemblies, {result.stage.name} to "
              f"path strain {result.stage.total_path():.4g}, "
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
