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

:func:`from_lammps` converts LAMMPS dumps (disks + pair forces) into snapshots.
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


# --- LAMMPS interop -------------------------------------------------------------------------


def _lammps_blocks(path: str | os.PathLike, item: str) -> dict[int, tuple]:
    """Parses a LAMMPS text dump into {timestep: (box bounds rows, column names, data)}."""
    text = Path(path).read_text()
    out: dict[int, tuple[np.ndarray, list, np.ndarray]] = {}
    for block in text.split("ITEM: TIMESTEP")[1:]:
        lines = block.strip().splitlines()
        step = int(lines[0].split()[0])
        head = next((k for k, ln in enumerate(lines) if ln.startswith(f"ITEM: {item}")), None)
        bounds_at = next(
            (k for k, ln in enumerate(lines) if ln.startswith("ITEM: BOX BOUNDS")), None
        )
        if head is None or bounds_at is None:
            raise ValueError(f"{path}: timestep {step} has no 'ITEM: {item}' or 'ITEM: BOX BOUNDS'")
        bounds = np.array([[float(v) for v in lines[bounds_at + k].split()] for k in (1, 2)])
        if "xy" in lines[bounds_at].split() and bounds.shape[1] < 3:
            raise ValueError(f"{path}: triclinic box bounds without tilt factors")
        columns = lines[head].split()[2:]
        rows = [ln.split() for ln in lines[head + 1 :] if ln.strip()]
        data = np.array(rows, dtype=float).reshape(len(rows), len(columns))
        out[step] = (bounds, columns, data)
    if not out:
        raise ValueError(f"{path}: no 'ITEM: TIMESTEP' block (not a LAMMPS text dump?)")
    return out


def _lammps_box(bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell matrix H (columns a, b) and origin from 2D LAMMPS box bounds (orthogonal or tilted)."""
    xy = bounds[0, 2] if bounds.shape[1] > 2 else 0.0
    xlo = bounds[0, 0] - min(0.0, xy)
    xhi = bounds[0, 1] - max(0.0, xy)
    ylo, yhi = bounds[1, 0], bounds[1, 1]
    return np.array([[xhi - xlo, xy], [0.0, yhi - ylo]]), np.array([xlo, ylo])


def from_lammps(
    atoms: str | os.PathLike,
    pairs: str | os.PathLike,
    *,
    pair_columns: tuple[int, int, int, int, int, int] = (0, 1, 2, 3, 5, 6),
    meta: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Converts LAMMPS dumps of a 2D disk simulation into snapshots (DESIGN.md format).

    Inputs, for every dumped timestep (matched by timestep):

    * ``atoms``: a ``dump custom`` with columns ``id``, ``radius`` (or ``diameter``), ``x``,
      ``y`` (any others are ignored), periodic orthogonal or tilted (``xy``) 2D box;
    * ``pairs``: a ``dump local`` with, per overlapping pair, the two atom ids
      (``compute property/local patom1 patom2 cutoff radius``) and the force on atom 1 from
      atom 2 split as LAMMPS's granular ``pair/local`` gives it: the normal part ``fx fy`` and
      the shear part ``p1 p2`` (``compute pair/local fx fy fz p1 p2 p3 p4 cutoff radius``; both
      computes must use the same ``cutoff`` so that their rows match).

    The contact force on j from i is f = -(F_normal + F_shear) on atom 1, and with the branch
    unit vector n (i -> j, minimum image) and t = (-n_y, n_x)::

        normal_force = f . n   (>= 0; tiny negative round-off is clamped to 0)
        tangential_force = f . t

    so that sigma = (1/A) sum l f matches LAMMPS's virial (Pxy = (1/A) sum l_x f_y). Note that
    ``pair/local`` recomputes the pair forces when the dump is written (damping from the
    end-of-step velocities, positions after any box remap), so in a moving packing they differ
    from the forces LAMMPS integrated by the damping terms; at rest they agree (tests/data).

    Args:
      atoms: path of the per-atom dump.
      pairs: path of the local dump.
      pair_columns: column indices in the local dump of (id 1, id 2, normal fx, normal fy,
        shear fx, shear fy); the default fits the column order above.
      meta: extra metadata merged into each snapshot's ``meta``.

    Returns:
      One mapping per timestep present in both dumps, with the keys of :data:`SNAPSHOT_KEYS`
      (``meta`` a dict with ``source``, ``timestep`` and the dump paths); pass it to
      :func:`write_snapshot` or to ``granjax.topology.read_snapshot``.

    Raises:
      ValueError: if a dump cannot be parsed, a column is missing, an id is unknown, the
        timesteps do not match, or a normal force is clearly negative.
    """
    atom_blocks = _lammps_blocks(atoms, "ATOMS")
    pair_blocks = _lammps_blocks(pairs, "ENTRIES")
    steps = sorted(set(atom_blocks) & set(pair_blocks))
    if not steps:
        raise ValueError(f"{atoms} and {pairs} share no timestep")
    snapshots = []
    for step in steps:
        bounds, columns, data = atom_blocks[step]
        col = {name: k for k, name in enumerate(columns)}
        for need in ("id", "x", "y"):
            if need not in col:
                raise ValueError(f"{atoms}: timestep {step}: no column {need!r} in {columns}")
        if "radius" in col:
            radii = data[:, col["radius"]]
        elif "diameter" in col:
            radii = 0.5 * data[:, col["diameter"]]
        else:
            raise ValueError(f"{atoms}: timestep {step}: no column 'radius' or 'diameter'")
        box, origin = _lammps_box(bounds)
        ids = data[:, col["id"]].astype(np.int64)
        order = np.argsort(ids)
        ids, radii = ids[order], radii[order]
        pos = data[order][:, [col["x"], col["y"]]] - origin
        inv = np.linalg.inv(box)
        frac = pos @ inv.T
        pos = (frac - np.floor(frac)) @ box.T
        _, pcols, pdata = pair_blocks[step]
        if pdata.shape[0] and pdata.shape[1] <= max(pair_columns):
            raise ValueError(
                f"{pairs}: timestep {step}: {pdata.shape[1]} columns, pair_columns needs "
                f"{max(pair_columns) + 1}"
            )
        pid = pdata[:, list(pair_columns[:2])].astype(np.int64).reshape(-1, 2)
        where = np.searchsorted(ids, pid)
        where = np.clip(where, 0, max(ids.size - 1, 0))
        if pid.size and not np.all(ids[where] == pid):
            bad = pid[ids[where] != pid][0]
            raise ValueError(f"{pairs}: timestep {step}: atom id {bad} not in {atoms}")
        force_on_1 = pdata[:, list(pair_columns[2:4])] + pdata[:, list(pair_columns[4:6])]
        i, j = where[:, 0], where[:, 1]
        swap = i > j
        i, j = np.where(swap, j, i), np.where(swap, i, j)
        f = np.where(swap[:, None], force_on_1, -force_on_1)  # force on j from i
        d = pos[j] - pos[i]
        shift = -np.round(d @ inv.T).astype(np.int64)
        # minimum image: the rounded fractional shift, or one of its neighbours in a tilted cell
        trial = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)])
        cand = shift[:, None, :] + trial[None, :, :]
        length = np.linalg.norm(d[:, None, :] + cand @ box.T, axis=2)
        shift = cand[np.arange(len(d)), np.argmin(length, axis=1)] if len(d) else shift
        branch = d + shift @ box.T
        n = branch / np.linalg.norm(branch, axis=1, keepdims=True)
        t = np.stack([-n[:, 1], n[:, 0]], axis=1)
        fn = np.einsum("ij,ij->i", f, n)
        scale = max(float(np.abs(f).max()) if f.size else 0.0, 1e-300)
        if np.any(fn < -1e-9 * scale):
            k = int(np.argmin(fn))
            raise ValueError(
                f"{pairs}: timestep {step}: attractive normal force {fn[k]:.3g} at row {k}"
            )
        snapshots.append(
            {
                "box": box,
                "positions": pos,
                "radii": radii,
                "contacts": np.stack([i, j], axis=1).astype(np.int64),
                "shifts": shift,
                "normal_force": np.clip(fn, 0.0, None),
                "tangential_force": np.einsum("ij,ij->i", f, t),
                "meta": {
                    "source": "lammps",
                    "timestep": step,
                    "atoms": str(atoms),
                    "pairs": str(pairs),
                    **dict(meta or {}),
                },
            }
        )
    return snapshots
