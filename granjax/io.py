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
def _atomic_open(path: str | os.PathLike, suffix: str):
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    The file gets the mode a plain ``open`` would give (0666 less the umask), not
    ``mkstemp``'s 0600. On any error the temporary file is removed and ``path`` is untouched.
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
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename). Returns the path."""
    with _atomic_open(path, ".tmp") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically. Returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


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
    for key, ok in checks.items():
        if not ok:
            raise ValueError(
                f"write_snapshot: {key} has shape {arrays[key].shape}, which does not match "
                f"N={n} particles and M={m} contacts"
            )
    meta_str = meta if isinstance(meta, str) else json.dumps(dict(meta))
    arrays["meta"] = np.asarray(meta_str)
    return atomic_savez(path, arrays)


# --- LAMMPS interop: the reader lives in granjax.lammps (one owner of the LAMMPS formats) ---

from granjax.lammps import from_lammps  # noqa: E402  (re-exported; granjax.lammps imports io lazily)

__all__ = [
    "SNAPSHOT_KEYS",
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "from_lammps",
    "write_snapshot",
]
