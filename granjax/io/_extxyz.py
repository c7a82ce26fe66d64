"""Extended XYZ frames of snapshots (what OVITO, ASE and other tools open) and back."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from granjax.io._files import atomic_write_text
from granjax.io._snapshot import _field, particle_types, snapshot_forces, snapshot_meta

_EXTXYZ_WORD = re.compile(r"[A-Za-z0-9_.+-]+")
_EXTXYZ_PAIR = re.compile(r'(\w+)=("(?:[^"\\]|\\.)*"|\S+)')


def format_extxyz(snapshot: Any, thickness: float | None = None) -> str:
    """A snapshot as one extended-XYZ frame.

    Header (the extxyz comment line): ``Lattice`` with the cell vectors a = (H00, H10, 0),
    b = (H01, H11, 0) and c = (0, 0, ``thickness``, default twice the largest radius),
    ``Properties=species:S:1:pos:R:3:radius:R:1:id:I:1:forces:R:3`` (species ``T1``, ``T2``,
    ... from :func:`particle_types`; z = 0; forces the net contact forces of
    :func:`snapshot_forces`), ``pbc="T T F"``, then the scalar entries of ``meta`` whose keys and
    values are plain words (numbers, short strings). Floats with 17 significant digits.

    Returns:
      The frame's text: the count line, the header, one line per particle.
    """
    box = np.asarray(_field(snapshot, "box"), np.float64)
    pos = np.asarray(_field(snapshot, "positions"), np.float64)
    radii = np.asarray(_field(snapshot, "radii"), np.float64)
    _, _, net = snapshot_forces(snapshot)
    types = particle_types(radii)
    lz = 2.0 * float(radii.max(initial=0.5)) if thickness is None else float(thickness)
    cell = [box[0, 0], box[1, 0], 0.0, box[0, 1], box[1, 1], 0.0, 0.0, 0.0, lz]
    head = [
        'Lattice="' + " ".join(f"{v:.17g}" for v in cell) + '"',
        "Properties=species:S:1:pos:R:3:radius:R:1:id:I:1:forces:R:3",
        'pbc="T T F"',
    ]
    for key, value in snapshot_meta(snapshot).items():
        if key.lower() in ("lattice", "properties", "pbc") or not _EXTXYZ_WORD.fullmatch(key):
            continue
        if isinstance(value, bool):
            head.append(f"{key}={'T' if value else 'F'}")
        elif isinstance(value, (int, float)):
            head.append(f"{key}={value!r}")
        elif isinstance(value, str) and _EXTXYZ_WORD.fullmatch(value):
            head.append(f"{key}={value}")
    rows = [
        f"T{k} {x:.17g} {y:.17g} 0 {r:.17g} {a} {fx:.17g} {fy:.17g} 0"
        for k, (x, y), r, a, (fx, fy) in zip(
            types.tolist(), pos.tolist(), radii.tolist(), range(1, radii.size + 1),
            net.tolist(), strict=True)
    ]
    return "\n".join([str(radii.size), " ".join(head), *rows]) + "\n"


def write_extxyz(path: str | os.PathLike, snapshot: Any, sync: bool = True) -> Path:
    """Write :func:`format_extxyz` of ``snapshot`` to ``path``, atomically (``sync``: fsync
    before the rename). Returns the path."""
    return atomic_write_text(path, format_extxyz(snapshot), sync)


def read_extxyz(path: str | os.PathLike) -> dict[str, Any]:
    """The first frame of an extended-XYZ file as written by :func:`write_extxyz`.

    Returns:
      {"box": (2, 2) H, "positions": (N, 2), "radii": (N,), "forces": (N, 2) (if present),
      "ids": (N,) int (if present), "species": list of str, "info": the other header entries
      (numbers as int/float, T/F as bool, else str)}.

    Raises:
      ValueError: no ``Lattice`` or ``Properties`` entry, a column the frame lacks (``pos`` or
        ``radius``), or rows that do not match the count.
    """
    lines = Path(path).read_text().splitlines()
    try:
        n = int(lines[0].split()[0])
    except (IndexError, ValueError):
        raise ValueError(f"{path}: the first line is not a particle count") from None
    info: dict[str, Any] = {}
    for key, value in _EXTXYZ_PAIR.findall(lines[1]):
        info[key] = value[1:-1] if value.startswith('"') else value
    if "Lattice" not in info or "Properties" not in info:
        raise ValueError(f"{path}: no Lattice or Properties in the header")
    cell = np.array(info.pop("Lattice").split(), np.float64).reshape(3, 3)
    spec = info.pop("Properties").split(":")
    rows = [ln.split() for ln in lines[2:2 + n]]
    if len(rows) != n:
        raise ValueError(f"{path}: {len(rows)} rows for {n} particles")
    columns: dict[str, list[int]] = {}
    at = 0
    for name, _kind, width in zip(spec[0::3], spec[1::3], spec[2::3], strict=True):
        columns[name] = list(range(at, at + int(width)))
        at += int(width)
    for need in ("pos", "radius"):
        if need not in columns:
            raise ValueError(f"{path}: no column {need!r} in Properties {spec[0::3]}")

    def numbers(name, dtype=np.float64):
        return np.array([[r[k] for k in columns[name]] for r in rows], dtype).reshape(n, -1)

    for key, value in list(info.items()):
        if value in ("T", "F"):
            info[key] = value == "T"
            continue
        for kind in (int, float):
            try:
                info[key] = kind(value)
                break
            except ValueError:
                continue
    out: dict[str, Any] = {
        "box": cell[:2, :2].T.copy(),
        "positions": numbers("pos")[:, :2],
        "radii": numbers("radius")[:, 0],
        "species": [r[columns["species"][0]] for r in rows] if "species" in columns else [],
        "info": info,
    }
    if "forces" in columns:
        out["forces"] = numbers("forces")[:, :2]
    if "id" in columns:
        out["ids"] = numbers("id", np.int64)[:, 0]
    return out
