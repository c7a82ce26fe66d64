"""The snapshot format: the seam between simulation and analysis.

One ``.npz`` per snapshot (``numpy.savez``, uncompressed) holds the keys of
:data:`SNAPSHOT_FIELDS`, the declared table of every key's shape, dtype, unit and whether it
is required (the docs' snapshot page and ``granjax validate`` are generated from it):

====================== =========== ================================================================
key                    shape       meaning
====================== =========== ================================================================
``box``                (2, 2)      cell matrix H; columns are the cell vectors
``positions``          (N, 2)      Cartesian centres, inside the cell
``radii``              (N,)        disk radii
``contacts``           (M, 2) int  every overlapping pair i < j
``shifts``             (M, 2) int  image offset: branch i->j = x[j] + H @ shift - x[i]
``normal_force``       (M,)        >= 0 (repulsive positive)
``tangential_force``   (M,)        signed, along t = (-n_y, n_x)
``rolling_moment``     (M,)        optional: rolling moment on i (a law with rolling resistance)
``meta``               () str      JSON object: strain, friction, seed, step, stress, version
``velocities``         (N, 2)      optional: the disks' velocities
``format_version``     () int      :data:`SNAPSHOT_FORMAT_VERSION` (absent in files of version 0)
====================== =========== ================================================================

Written atomically (:mod:`granjax.io._files`). LAMMPS dumps become snapshots with
:func:`granjax.lammps.from_lammps`; :func:`granjax.topology.read_snapshot` reads and validates
one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from granjax.io._files import atomic_savez

#: The snapshot format's version, stored as the scalar key ``format_version``. Version 0: the
#: files written before the key existed (the same keys without it); they read as they are.
SNAPSHOT_FORMAT_VERSION = 1


class SnapshotField(NamedTuple):
    """One key of the snapshot format.

    Attributes:
      key: the ``.npz`` member name.
      shape: the shape, each entry an int or a symbol (``"N"`` particles, ``"M"`` contacts).
      dtype: the dtype written (``float64``, ``int64``, ``str`` for a unicode scalar).
      unit: the unit, in the scene's reduced units (length: the unit of the diameters, 1.0 the
        small disks' in the paper's scene; force: kn times length, kn the normal stiffness).
      required: whether a reader needs it (an optional key may be absent).
      meaning: one line.
    """

    key: str
    shape: tuple[int | str, ...]
    dtype: str
    unit: str
    required: bool
    meaning: str


#: The declared table of the snapshot format (in the order written).
SNAPSHOT_FIELDS: tuple[SnapshotField, ...] = (
    SnapshotField("box", (2, 2), "float64", "length", True,
                  "cell matrix H; its columns are the cell vectors (det H > 0)"),
    SnapshotField("positions", ("N", 2), "float64", "length", True,
                  "Cartesian centres, inside the cell"),
    SnapshotField("radii", ("N",), "float64", "length", True, "disk radii (> 0)"),
    SnapshotField("contacts", ("M", 2), "int64", "-", True,
                  "every overlapping pair (i, j), i < j, indices into positions"),
    SnapshotField("shifts", ("M", 2), "int64", "cell vectors", True,
                  "image offset: branch i -> j = positions[j] + H @ shift - positions[i]"),
    SnapshotField("normal_force", ("M",), "float64", "force", True,
                  "normal part of the force on j from i along n = branch / |branch|, >= 0"),
    SnapshotField("tangential_force", ("M",), "float64", "force", False,
                  "tangential part along t = (-n_y, n_x), signed (zeros where absent)"),
    SnapshotField("rolling_moment", ("M",), "float64", "force x length", False,
                  "rolling moment on i from j, counter-clockwise positive (j receives its "
                  "negative); written where the contact law has a rolling part"),
    SnapshotField("meta", (), "str", "-", False,
                  "JSON object: strain, friction, seed, step, stress tensor, granjax version"),
    SnapshotField("velocities", ("N", 2), "float64", "length / time", False,
                  "the disks' velocities"),
    SnapshotField("format_version", (), "int64", "-", False,
                  "the format's version (SNAPSHOT_FORMAT_VERSION; absent: version 0)"),
)

#: The keys every writer of the format writes (the required ones, ``tangential_force`` and
#: ``meta``), in order.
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


def snapshot_format_version(arrays: Mapping[str, Any]) -> int:
    """The ``format_version`` of a snapshot's arrays (0 where the key is absent).

    Raises:
      ValueError: a ``format_version`` that is not an integer scalar, or newer than
        :data:`SNAPSHOT_FORMAT_VERSION` (a file of a later granjax: this one reads versions 0 to
        :data:`SNAPSHOT_FORMAT_VERSION`).
    """
    if "format_version" not in arrays:
        return 0
    raw = np.asarray(arrays["format_version"])
    if raw.shape != () or raw.dtype.kind not in "iu":
        raise ValueError(f"format_version: expected an integer scalar, got dtype {raw.dtype} "
                         f"shape {raw.shape}")
    version = int(raw)
    if not 0 <= version <= SNAPSHOT_FORMAT_VERSION:
        raise ValueError(f"format_version: {version} is not one this granjax reads (0 to "
                         f"{SNAPSHOT_FORMAT_VERSION}); a newer granjax wrote it")
    return version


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
    rolling_moment: Any = None,
) -> Path:
    """Write one snapshot (:data:`SNAPSHOT_FIELDS`, with ``format_version`` =
    :data:`SNAPSHOT_FORMAT_VERSION`), atomically.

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
      rolling_moment: optional (M,) float, the rolling moment on i of each contact (force x
        length; a law with rolling resistance).

    Returns:
      The path written.

    Raises:
      ValueError: if a shape does not match the format (checked before anything is written).
    """
    arrays = snapshot_arrays(box, positions, radii, contacts, shifts, normal_force,
                             tangential_force, velocities, rolling_moment=rolling_moment)
    meta_str = meta if isinstance(meta, str) else json.dumps(dict(meta))
    arrays["meta"] = np.asarray(meta_str)
    arrays["format_version"] = np.asarray(SNAPSHOT_FORMAT_VERSION, np.int64)
    return atomic_savez(path, arrays)


def snapshot_arrays(box: Any, positions: Any, radii: Any, contacts: Any, shifts: Any,
                    normal_force: Any, tangential_force: Any, velocities: Any = None, *,
                    caller: str = "write_snapshot",
                    rolling_moment: Any = None) -> dict[str, np.ndarray]:
    """The arrays of a snapshot as the format stores them (float64, int64, contacts and
    shifts (M, 2)), their shapes checked against one another (arguments as
    :func:`write_snapshot`; ``velocities``, ``rolling_moment`` None: left out).

    Raises:
      ValueError: a shape that does not match N particles and M contacts, naming ``caller``.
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
    n = arrays["positions"].shape[0] if arrays["positions"].ndim else -1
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
    if rolling_moment is not None:
        arrays["rolling_moment"] = np.asarray(rolling_moment, dtype=np.float64).reshape(-1)
        checks["rolling_moment"] = arrays["rolling_moment"].shape == (m,)
    for key, ok in checks.items():
        if not ok:
            raise ValueError(
                f"{caller}: {key} has shape {arrays[key].shape}, which does not match "
                f"N={n} particles and M={m} contacts"
            )
    return arrays


# --- reading a snapshot's parts ---------------------------------------------------------------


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
