"""``granjax export``: snapshots or a run folder as LAMMPS dumps or extended XYZ (OVITO)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HELP = "snapshots or a run folder as LAMMPS dumps (atoms + contacts) or extended XYZ"
DESCRIPTION = (
    "Write every snapshot (.npz, the snapshot format) of the run folders (their snapshots/) "
    "or files given for other tools. --format lammps: OUT/NAME.dump, a per-atom dump (id type "
    "radius x y vx vy fx fy, the snapshot's cell as the box, tilted if sheared) and "
    "OUT/NAME.contacts.dump, a dump local of the contacts (patom1 patom2, the normal part fx fy "
    "fz and the shear part p1 p2 p3 of the force on atom 1), which "
    "granjax.lammps.from_lammps reads back. --format extxyz: OUT/NAME.extxyz (Lattice and pbc "
    "in the header, radius a per-particle column). NAME is the snapshot file's name without "
    ".npz. Every snapshot is read and checked before anything is written; a defective one "
    "stops the command (exit status 2). A .gsd trajectory (or a folder holding "
    "trajectory/*.gsd) counts as its frames, each a snapshot named like one "
    "(a000_strain0.10000)."
)

FORMATS = ("lammps", "extxyz")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="SRC",
                        help="run folders (their snapshots/, else trajectory/*.gsd), folders "
                        "of .npz, .npz files, or .gsd trajectories")
    parser.add_argument("--format", choices=FORMATS, required=True, help="output format")
    parser.add_argument("--out", required=True, help="output folder")


def snapshot_paths(inputs: list[str]) -> list[Path]:
    """The snapshot files of ``inputs``: a run folder's ``snapshots/`` (in (assembly, strain)
    order), the ``.npz`` files below another folder (sorted), or the files themselves.

    Raises:
      ValueError: a missing input, no snapshot at all, or two snapshots of the same name.
    """
    from granjax import runs

    paths = runs.snapshot_inputs(inputs)
    seen: dict[str, Path] = {}
    for p in paths:
        if p.stem in seen and seen[p.stem] != p:
            raise ValueError(f"two snapshots named {p.stem!r}: {seen[p.stem]} and {p}")
        seen[p.stem] = p
    return paths


def snapshot_sources(inputs: list[str]) -> list[tuple]:
    """(name, label, path or snapshot dict) of each snapshot of ``inputs``: the files of
    :func:`snapshot_paths` and the frames of .gsd trajectories
    (:func:`granjax.trajectory.snapshot_sources`).

    Raises:
      ValueError: as :func:`snapshot_paths`, or an unreadable trajectory.
    """
    from granjax import trajectory

    sources = trajectory.snapshot_sources(inputs)
    seen: dict[str, str] = {}
    for name, label, source in sources:
        where = label or str(source)
        if name in seen and seen[name] != where:
            raise ValueError(f"two snapshots named {name!r}: {seen[name]} and {where}")
        seen[name] = where
    return sources


def export(inputs: list[str], fmt: str, out: str | Path) -> list[Path]:
    """Export the snapshots of ``inputs`` (see :func:`snapshot_sources`) to ``out`` in ``fmt``
    (``"lammps"`` or ``"extxyz"``); returns the files written. Each file is written atomically
    (temporary file + rename) but not fsynced: a copy for other tools, made again at will.

    Raises:
      ValueError: a bad ``fmt``, a bad input, or a defective snapshot (before anything is
        written).
    """
    from granjax import io, lammps, topology

    if fmt not in FORMATS:
        raise ValueError(f"export: format = {fmt!r} must be one of {FORMATS}")
    snapshots = [(name, topology.read_snapshot(source, name=label))  # all checked first
                 for name, label, source in snapshot_sources(inputs)]
    out = Path(out)
    written: list[Path] = []
    for name, snap in snapshots:
        if fmt == "lammps":
            written.extend(lammps.write_snapshot_dumps(
                snap, out / f"{name}.dump", out / f"{name}.contacts.dump", sync=False))
        else:
            written.append(io.write_extxyz(out / f"{name}.extxyz", snap, sync=False))
    return written


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    try:
        written = export(args.inputs, args.format, args.out)
    except (ValueError, ImportError) as exc:  # ImportError: a .gsd without the gsd package
        print(f"granjax export: {exc}", file=sys.stderr)
        return 2
    print(f"granjax export: {len(written)} files ({args.format}) in {args.out} "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
