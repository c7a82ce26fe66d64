"""Files on the host: atomic writes and the snapshot format of ``shared/DESIGN.md``.

The snapshot is the seam between simulation and analysis. One ``.npz`` per snapshot holds

=================== =========== ==========================================================
key                 shape       meaning
=================== =========== ==========================================================
``box``             (2, 2)      cell matrix H; columns are the cell vectors
``positions``       (N, 2)      Cartesian centres, inside the cell
``radii``           (N,)        disk radii
``contacts``        (M, 2) int  every overlapping pair i < j
``shifts``          (M, 2) int  image offset: branch i->j = x[j] + H @ shift - x[i]
``normal_force``    (M,)        >= 0 (repulsive positive)
``tangential_force`` (M,)       signed, along t = (-n_y, n_x)
``meta``            () str      JSON: strain, friction, seed, step, stress tensor, version
=================== =========== ==========================================================

Everything written here goes to a temporary file in the destination folder first and is
then renamed over the target (``os.replace``), so a run stopped at any moment never leaves
a half-written file behind.

:func:`from_lammps` (from :mod:`granjax.lammps`) converts LAMMPS dumps (disks + pair forces)
into snapshots.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

SNAPSHOT_KEYS: tuple[str, ...] = (
    "box",
    "positions",
    "radii",
    "contacts",
    "shifts",
    "normal_force",
    "tangential_force",
    "meta",
)


@contextlib.contextmanager
def _atomic_open(path: str | os.PathLike, suffix: str, sync: bool = True):
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    The file gets the mode a plain ``open`` would give (0666 less the umask), not
    ``mkstemp``'s 0600. On any error the temporary file is removed and ``path`` is untouched.
    ``sync``: flush the data to the disk (``fsync``) before the rename, so that the new file
    survives a power loss, not only a killed process.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    tmp = Path(tmp_name)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            if sync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes, sync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename; ``sync``: fsync before
    the rename). Returns the path."""
    with _atomic_open(path, ".tmp", sync) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, sync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (``sync``: fsync before the rename).
    Returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"), sync)


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically. Returns the path."""
    return atomic_write_text(path, json.dumps(obj, indent=indent) + "\n")


def atomic_savez(
    path: str | os.PathLike, arrays: Mapping[str, Any], compress: bool = False
) -> Path:
    """Save a mapping of arrays as ``.npz`` atomically. Returns the path (kept as given)."""
    save = np.savez_compressed if compress else np.savez
    with _atomic_open(path, ".npz") as f:
        save(f, **{k: np.asarray(v) for k, v in arrays.items()})
    return Path(path)


def write_snapshot(
    path: str | os.PathLike,
    *,
    box: Any,
    positions: Any,
    radii: Any,
    contacts: Any,
    shifts: Any,
    normal_force: Any,
    tangential_force: Any,
    meta: Mapping[str, Any] | str,
    velocities: Any = None,
) -> Path:
    """Write one snapshot in the DESIGN.md format, atomically.

    Args:
      path: destination ``.npz``.
      box: (2, 2) float, cell matrix H (columns are cell vectors), length units.
      positions: (N, 2) float, Cartesian centres inside the cell.
      radii: (N,) float.
      contacts: (M, 2) int, pairs i < j.
      shifts: (M, 2) int, image offsets (branch i->j = x[j] + H @ shift - x[i]).
      normal_force: (M,) float, >= 0, force units.
      tangential_force: (M,) float, signed.
      meta: JSON-serialisable mapping (or an already encoded JSON string).
      velocities: optional (N, 2) float, the disks' velocities (stored as ``velocities``).

    Returns:
      The path written.

    Raises:
      ValueError: if a shape does not match the format (checked before anything is written).
    """
    arrays = {
        "box": np.asarray(box, dtype=np.float64),
        "positions": np.asarray(positions, dtype=np.float64),
        "radii": np.asarray(radii, dtype=np.float64),
        "contacts": np.asarray(contacts, dtype=np.int64).reshape(-1, 2),
        "shifts": np.asarray(shifts, dtype=np.int64).reshape(-1, 2),
        "normal_force": np.asarray(normal_force, dtype=np.float64).reshape(-1),
        "tangential_force": np.asarray(tangential_force, dtype=np.float64).reshape(-1),
    }
    n = arrays["positions"].shape[0]
    m = arrays["contacts"].shape[0]
    checks = {
        "box": arrays["box"].shape == (2, 2),
        "positions": arrays["positions"].shape == (n, 2),
        "radii": arrays["radii"].shape == (n,),
        "shifts": arrays["shifts"].shape == (m, 2),
        "normal_force": arrays["normal_force"].shape == (m,),
        "tangential_force": arrays["tangential_force"].shape == (m,),
    }
    if velocities is not None:
        arrays["velocities"] = np.asarray(velocities, dtype=np.float64)
        checks["velocities"] = arrays["velocities"].shape == (n, 2)
    for key, ok in checks.items():
        if not ok:
            raise ValueError(
                f"write_snapshot: {key} has shape {arrays[key].shape}, which does not match "
                f"N={n} particles and M={m} contacts"
            )
    meta_str = meta if isinstance(meta, str) else json.dumps(dict(meta))
    arrays["meta"] = np.asarray(meta_str)
    return atomic_savez(path, arrays)


# --- snapshots for other tools -----------------------------------------------------------


def _field(snapshot: Any, key: str) -> Any:
    """``snapshot[key]`` of a mapping, or the attribute of a ``granjax.topology.Snapshot``."""
    return snapshot[key] if isinstance(snapshot, Mapping) else getattr(snapshot, key)


def snapshot_meta(snapshot: Any) -> dict[str, Any]:
    """The ``meta`` of a snapshot as a dict (decoded if it is a JSON string; {} if absent)."""
    try:
        meta = _field(snapshot, "meta")
    except (KeyError, AttributeError):
        return {}
    if isinstance(meta, np.ndarray):
        meta = meta.item()
    if isinstance(meta, (str, bytes)):
        meta = json.loads(meta) if meta else {}
    return dict(meta or {})


def snapshot_forces(snapshot: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact vectors of a snapshot (a mapping of :data:`SNAPSHOT_KEYS` or a
    ``granjax.topology.Snapshot``).

    Returns:
      (branch, force, net): branch (M, 2) l = x[j] + H @ shift - x[i]; force (M, 2) the force
      on j from i, normal_force n + tangential_force t with n = l / |l|, t = (-n_y, n_x);
      net (N, 2) the sum of the contact forces on each particle.
    """
    box = np.asarray(_field(snapshot, "box"), np.float64)
    pos = np.asarray(_field(snapshot, "positions"), np.float64)
    pairs = np.asarray(_field(snapshot, "contacts"), np.int64).reshape(-1, 2)
    shifts = np.asarray(_field(snapshot, "shifts"), np.int64).reshape(-1, 2)
    fn = np.asarray(_field(snapshot, "normal_force"), np.float64).reshape(-1)
    ft = np.asarray(_field(snapshot, "tangential_force"), np.float64).reshape(-1)
    i, j = pairs[:, 0], pairs[:, 1]
    branch = pos[j] + shifts @ box.T - pos[i]
    n = branch / np.linalg.norm(branch, axis=1, keepdims=True)
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    force = fn[:, None] * n + ft[:, None] * t
    net = np.zeros_like(pos)
    np.add.at(net, j, force)
    np.add.at(net, i, -force)
    return branch, force, net


def particle_types(radii: Any, max_types: int = 16) -> np.ndarray:
    """(N,) int >= 1: the rank of each radius among the distinct radii (1 the smallest), or all
    1 when there are more than ``max_types`` distinct radii (a continuous distribution)."""
    sizes, rank = np.unique(np.asarray(radii), return_inverse=True)
    return rank.reshape(-1) + 1 if sizes.size <= max_types else np.ones(rank.size, np.int64)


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


# --- LAMMPS interop: the reader lives in granjax.lammps (one owner of the LAMMPS formats) ---

from granjax.lammps import from_lammps  # noqa: E402  (re-exported; granjax.lammps imports io lazily)

__all__ = [
    "SNAPSHOT_KEYS",
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "format_extxyz",
    "from_lammps",
    "particle_types",
    "read_extxyz",
    "snapshot_forces",
    "snapshot_meta",
    "write_extxyz",
    "write_snapshot",
]
