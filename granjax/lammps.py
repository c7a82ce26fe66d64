"""LAMMPS files and the LAMMPS binary, on the host (numpy only, no JAX).

One owner for what granjax reads from and writes for LAMMPS:

- :func:`read_dump`: the blocks of a text dump (``dump custom`` or ``dump local``; plain or
  gzipped), one :class:`DumpBlock` per timestep;
- :func:`cell_from_bounds` / :func:`bounds_from_cell`: the 2D cell matrix of an orthogonal or
  tilted (``xy``) LAMMPS box and back;
- :func:`atom_order`: the disks in id order or in size order (small first, stable in the id);
- :func:`pair_local`: the columns of a ``dump local`` of ``compute property/local patom1
  patom2`` and ``compute pair/local fx fy [fz] p1 p2 [p3]``, selected by the names in its
  ``ITEM: ENTRIES`` header (``dump_modify colname`` gives the names; for a header that names
  the computes, ``c_pf[1]``, map them with :func:`compute_columns`);
- :func:`from_lammps`: dumps of disks and pair forces as
  snapshots of the snapshot format (:data:`granjax.io.SNAPSHOT_FIELDS`);
- :func:`format_dump` / :func:`write_dump`: text dumps, every float with 17 significant digits;
- :func:`format_snapshot_dumps` / :func:`write_snapshot_dumps`: a granjax snapshot as a
  per-atom dump and a contact ``dump local`` (what OVITO opens; :func:`from_lammps` reads it
  back);
- :func:`write_data_file` / :func:`read_data_file`: a ``read_data`` file (atom_style sphere)
  and back (:class:`DataFile`, in the file's atom order);
- :class:`LammpsState`: one timestep in granjax's particle order (small disks first,
  fractional positions), from a dump (:func:`read_states`, :func:`read_state`) or a data file
  (:func:`read_state_data_file`; :func:`write_state_data_file` writes one), and the peer's
  pair forces by contact (:func:`read_pair_local`, :class:`PairLocal`,
  :data:`PEER_PAIR_COLUMNS`);
- :func:`run_lammps`: ``lmp`` (or ``mpirun -np R lmp``) as a subprocess, with the library path
  of its installation, and :func:`loop_times` from its log.

The engine-coupled parts (a LAMMPS state as a granjax batch, the scene of a state, the matched
damping, LAMMPS's ``pair/local`` evaluated on a granjax state) are in :mod:`granjax.dem.lammps`.
Snapshots are written and atomic writes made by the data layer, :mod:`granjax.io`.
"""

from __future__ import annotations

import gzip
import os
import re
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from granjax import io

#: Columns of a pair-local dump that :func:`pair_local` needs: the two atom ids (``compute
#: property/local patom1 patom2``), the normal force on atom 1 (``fx fy``) and the shear force
#: on atom 1 (``p1 p2``) of ``compute pair/local``. ``fz`` and ``p3`` may be present (and are
#: zero in 2D); they are never needed.
PAIR_LOCAL_COLUMNS: tuple[str, ...] = ("patom1", "patom2", "fx", "fy", "p1", "p2")

#: Column names written as integers by :func:`format_dump`.
INTEGER_COLUMNS: frozenset[str] = frozenset({"id", "type", "mol", "patom1", "patom2"})


class DumpBlock(NamedTuple):
    """One timestep of a LAMMPS text dump.

    Attributes:
      timestep: the LAMMPS timestep.
      bounds: (3, 2) or (3, 3) float, the ``ITEM: BOX BOUNDS`` rows (lo, hi[, tilt]).
      columns: the names of the ``ITEM: ATOMS`` / ``ITEM: ENTRIES`` header.
      data: (rows, len(columns)) float, the rows.
    """

    timestep: int
    bounds: np.ndarray
    columns: tuple[str, ...]
    data: np.ndarray


def _read_text(path: str | os.PathLike) -> str:
    path = Path(path)
    if path.suffix == ".gz":
        with gzip.open(path, "rt") as f:
            return f.read()
    return path.read_text()


def read_dump(path: str | os.PathLike, item: str = "ATOMS") -> dict[int, DumpBlock]:
    """Every timestep of a LAMMPS text dump (gzipped if ``path`` ends in ``.gz``).

    Args:
      path: the dump file.
      item: ``"ATOMS"`` for ``dump custom``/``atom``, ``"ENTRIES"`` for ``dump local``.

    Returns:
      {timestep: :class:`DumpBlock`}, in file order.

    Raises:
      ValueError: no ``ITEM: TIMESTEP`` (or one without its number), a block without
        ``ITEM: BOX BOUNDS`` or ``ITEM: {item}``, bounds that are not finite numbers, tilted
        bounds without tilt factors, a non-numeric or non-finite entry, or fewer or more rows
        than the block's ``NUMBER OF`` line says (each naming the file).
    """
    text = _read_text(path)
    out: dict[int, DumpBlock] = {}
    for block in text.split("ITEM: TIMESTEP")[1:]:
        lines = block.strip().splitlines()
        try:
            step = int(lines[0].split()[0])
        except (IndexError, ValueError):
            raise ValueError(f"{path}: 'ITEM: TIMESTEP' without a timestep number") from None
        head = next((k for k, ln in enumerate(lines) if ln.startswith(f"ITEM: {item}")), None)
        at = next((k for k, ln in enumerate(lines) if ln.startswith("ITEM: BOX BOUNDS")), None)
        if head is None or at is None:
            raise ValueError(f"{path}: timestep {step} has no 'ITEM: {item}' or 'ITEM: BOX BOUNDS'")
        try:
            bounds = np.array([[float(v) for v in lines[at + k].split()] for k in (1, 2, 3)])
        except (IndexError, ValueError):
            raise ValueError(f"{path}: timestep {step}: the box bounds are not numbers "
                             "(three lines of 2 or 3 numbers)") from None
        if bounds.ndim != 2 or not np.all(np.isfinite(bounds)):
            raise ValueError(f"{path}: timestep {step}: the box bounds are not numbers "
                             "(three lines of 2 or 3 finite numbers)")
        if "xy" in lines[at].split() and bounds.shape[1] < 3:
            raise ValueError(f"{path}: timestep {step}: triclinic box bounds without tilt factors")
        count = next((int(lines[k + 1]) for k, ln in enumerate(lines)
                      if ln.startswith("ITEM: NUMBER OF")), None)
        columns = tuple(lines[head].split()[2:])
        body = lines[head + 1:]
        try:
            values = np.array(" ".join(body).split(), dtype=np.float64)
        except ValueError as exc:
            raise ValueError(f"{path}: timestep {step}: a non-numeric entry ({exc})") from None
        rows = sum(1 for ln in body if ln.strip())
        if values.size != rows * len(columns) or (count is not None and rows != count):
            raise ValueError(f"{path}: timestep {step}: {rows} rows of {values.size} values for "
                             f"{len(columns)} columns {list(columns)} (header says {count} rows)")
        values = values.reshape(rows, len(columns))
        finite = np.isfinite(values)
        if not finite.all():
            row, col = np.argwhere(~finite)[0]
            raise ValueError(f"{path}: timestep {step}: a non-finite value in column "
                             f"{columns[col]} (row {row + 1} of the block)")
        out[step] = DumpBlock(step, bounds, columns, values)
    if not out:
        raise ValueError(f"{path}: no 'ITEM: TIMESTEP' block (not a LAMMPS text dump?)")
    return out


def cell_from_bounds(bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 2D cell of LAMMPS box bounds (orthogonal, or tilted by ``xy``).

    Args:
      bounds: (3, 2) or (3, 3), :attr:`DumpBlock.bounds` (LAMMPS's ``xlo_bound xhi_bound xy``
        rows for a tilted box).

    Returns:
      (H, origin): H (2, 2) the cell matrix (columns a = (Lx, 0), b = (xy, Ly)), origin (2,)
      the corner (xlo, ylo).
    """
    bounds = np.asarray(bounds, np.float64)
    xy = bounds[0, 2] if bounds.shape[1] > 2 else 0.0
    xlo = bounds[0, 0] - min(0.0, xy)
    xhi = bounds[0, 1] - max(0.0, xy)
    ylo, yhi = bounds[1, 0], bounds[1, 1]
    return np.array([[xhi - xlo, xy], [0.0, yhi - ylo]]), np.array([xlo, ylo])


def bounds_from_cell(box: Any, origin: Any = (0.0, 0.0), z: tuple[float, float] = (-0.5, 0.5)
                     ) -> tuple[str, np.ndarray]:
    """The ``ITEM: BOX BOUNDS`` header and rows of a 2D cell (inverse of
    :func:`cell_from_bounds`).

    Args:
      box: (2, 2) cell matrix H, upper triangular (H[1, 0] = 0: LAMMPS's restricted
        triclinic cell), or (2,) side lengths.
      origin: (2,) the corner (xlo, ylo).
      z: the z bounds.

    Returns:
      (header, bounds): ``"BOX BOUNDS pp pp pp"`` and (3, 2) rows for an orthogonal cell,
      ``"BOX BOUNDS xy xz yz pp pp pp"`` and (3, 3) rows (tilt ``xy``) for a tilted one.

    Raises:
      ValueError: a cell with H[1, 0] != 0 or non-positive side lengths.
    """
    h = np.asarray(box, np.float64)
    h = np.diag(h) if h.shape == (2,) else h
    if h.shape != (2, 2):
        raise ValueError(f"bounds_from_cell: box has shape {h.shape}, expected (2, 2) or (2,)")
    if h[1, 0] != 0.0:
        raise ValueError(f"bounds_from_cell: box[1, 0] = {h[1, 0]!r}; LAMMPS's cell needs its "
                         "first vector along x (box[1, 0] = 0)")
    if not (h[0, 0] > 0 and h[1, 1] > 0):
        raise ValueError(f"bounds_from_cell: side lengths {h[0, 0]!r}, {h[1, 1]!r} must be > 0")
    xlo, ylo = (float(v) for v in origin)
    xy = float(h[0, 1])
    if xy == 0.0:
        rows = np.array([[xlo, xlo + h[0, 0]], [ylo, ylo + h[1, 1]], list(z)])
        return "BOX BOUNDS pp pp pp", rows
    rows = np.array([[xlo + min(0.0, xy), xlo + h[0, 0] + max(0.0, xy), xy],
                     [ylo, ylo + h[1, 1], 0.0], [z[0], z[1], 0.0]])
    return "BOX BOUNDS xy xz yz pp pp pp", rows


def atom_order(ids: Any, radius: Any = None, order: str = "id") -> np.ndarray:
    """The permutation that puts dumped atoms in granjax's order.

    Args:
      ids: (N,) int, LAMMPS atom ids.
      radius: (N,) float, needed for ``order="size"``.
      order: ``"id"`` (ascending id) or ``"size"`` (ascending radius, stable in the id: the
        order of :meth:`granjax.dem.Scene.radii`, small disks first).

    Returns:
      (N,) int indices into the dumped rows.

    Raises:
      ValueError: another ``order``, or ``"size"`` without radii.
    """
    ids = np.asarray(ids)
    if order == "id":
        return np.argsort(ids, kind="stable")
    if order == "size":
        if radius is None:
            raise ValueError("atom_order: order='size' needs the radii (a 'radius' or "
                             "'diameter' column)")
        return np.lexsort((ids, np.asarray(radius)))
    raise ValueError(f"atom_order: order = {order!r} must be 'id' or 'size'")


def compute_columns(compute_id: str, keywords: Sequence[str] | str) -> dict[str, str]:
    """The header names a ``dump local`` gives the columns of one compute, mapped to the
    compute's keywords: ``compute_columns("pf", "fx fy fz p1 p2 p3 p4")`` is
    ``{"c_pf[1]": "fx", "c_pf[2]": "fy", ...}`` (pass it, merged with the ids', as
    ``columns`` to :func:`pair_local` or :func:`from_lammps`)."""
    words = keywords.split() if isinstance(keywords, str) else list(keywords)
    return {f"c_{compute_id}[{k + 1}]": w for k, w in enumerate(words)}


def column_indices(columns: Sequence[str], names: Sequence[str], *,
                   rename: Mapping[str, str] | None = None, where: str = "") -> list[int]:
    """The positions of ``names`` among a dump's ``columns`` (header names, each renamed by
    ``rename`` when it is a key there).

    Raises:
      ValueError: naming the first missing column and listing the header, or a name given
        twice.
    """
    named = [dict(rename or {}).get(c, c) for c in columns]
    index: dict[str, int] = {}
    for k, c in enumerate(named):
        if c in index and c in names:
            raise ValueError(f"{where}column {c!r} appears twice in {list(columns)}")
        index.setdefault(c, k)
    for n in names:
        if n not in index:
            hint = ""
            if any(c.startswith("c_") for c in columns):
                hint = (" (a header that names computes: pass columns=, e.g. "
                        "{**compute_columns('pid', 'patom1 patom2'), "
                        "**compute_columns('pf', 'fx fy fz p1 p2 p3 p4')})")
            raise ValueError(f"{where}no column {n!r} in {list(named)}{hint}")
    return [index[n] for n in names]


class PairLocalRows(NamedTuple):
    """The rows of a pair-local dump, by name.

    Attributes:
      ids: (M, 2) int, the LAMMPS ids of atom 1 and atom 2.
      normal: (M, 2) float, the normal force on atom 1 from atom 2 (``fx fy``).
      shear: (M, 2) float, the shear force on atom 1 from atom 2 (``p1 p2``).
    """

    ids: np.ndarray
    normal: np.ndarray
    shear: np.ndarray


def pair_local(block: DumpBlock, columns: Mapping[str, str] | None = None,
               where: str = "") -> PairLocalRows:
    """The ids and forces of a ``dump local`` block, selected by the names of
    :data:`PAIR_LOCAL_COLUMNS` (never by position).

    Args:
      block: from :func:`read_dump` with ``item="ENTRIES"``.
      columns: header name -> quantity, for headers that do not use the quantities' names
        (:func:`compute_columns`).
      where: a prefix for error messages (the file and timestep).

    Raises:
      ValueError: a column of :data:`PAIR_LOCAL_COLUMNS` is missing (named in the message).
    """
    k = column_indices(block.columns, PAIR_LOCAL_COLUMNS, rename=columns, where=where)
    d = block.data
    return PairLocalRows(d[:, k[0:2]].astype(np.int64).reshape(-1, 2),
                         d[:, k[2:4]].reshape(-1, 2), d[:, k[4:6]].reshape(-1, 2))


def atom_radii(block: DumpBlock) -> np.ndarray | None:
    """(rows,) the radii of an atoms block: its ``radius`` column, or half its ``diameter``
    column; None when it has neither."""
    col = {name: k for k, name in enumerate(block.columns)}
    if "radius" in col:
        return block.data[:, col["radius"]]
    if "diameter" in col:
        return 0.5 * block.data[:, col["diameter"]]
    return None


def from_lammps(
    atoms: str | os.PathLike,
    pairs: str | os.PathLike,
    *,
    columns: Mapping[str, str] | None = None,
    order: str = "id",
    meta: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Converts LAMMPS dumps of a 2D disk simulation into snapshots (the snapshot format).

    Inputs, for every dumped timestep (matched by timestep), plain text or gzipped (``.gz``):

    * ``atoms``: a ``dump custom`` with columns ``id``, ``radius`` (or ``diameter``), ``x``,
      ``y`` (any others are ignored), periodic orthogonal or tilted (``xy``) 2D box;
    * ``pairs``: a ``dump local`` with, per overlapping pair, the two atom ids ``patom1
      patom2`` (``compute property/local patom1 patom2 cutoff radius``) and the force on atom 1
      from atom 2 split as LAMMPS's granular ``pair/local`` gives it: the normal part ``fx fy``
      and the shear part ``p1 p2`` (``compute pair/local fx fy fz p1 p2 p3 cutoff radius``; both
      computes with the same ``cutoff`` so that their rows match). The columns are found by
      their names in the ``ITEM: ENTRIES`` header (``dump_modify colname``); ``fz`` and ``p3``
      may be there or not.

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
      columns: header name -> quantity of :data:`PAIR_LOCAL_COLUMNS`, for a local dump whose
        header names the computes (``c_pid[1]``): see :func:`compute_columns`.
      order: the particle order, ``"id"`` or ``"size"`` (:func:`atom_order`).
      meta: extra metadata merged into each snapshot's ``meta``.

    Returns:
      One mapping per timestep present in both dumps, with the keys of
      ``granjax.io.SNAPSHOT_KEYS`` (``meta`` a dict with ``source``, ``timestep`` and the dump
      paths, then ``meta``); pass it to ``granjax.io.write_snapshot`` or to
      ``granjax.topology.read_snapshot``.

    Raises:
      ValueError: if a dump cannot be parsed, a column is missing (named), an id is unknown,
        the timesteps do not match, or a normal force is clearly negative.
    """
    atom_blocks = read_dump(atoms, "ATOMS")
    pair_blocks = read_dump(pairs, "ENTRIES")
    steps = sorted(set(atom_blocks) & set(pair_blocks))
    if not steps:
        raise ValueError(f"{atoms} and {pairs} share no timestep")
    snapshots = []
    for step in steps:
        block = atom_blocks[step]
        k_id, k_x, k_y = column_indices(block.columns, ("id", "x", "y"),
                                        where=f"{atoms}: timestep {step}: ")
        radii = atom_radii(block)
        if radii is None:
            raise ValueError(f"{atoms}: timestep {step}: no column 'radius' or 'diameter'")
        box, origin = cell_from_bounds(block.bounds)
        ids = block.data[:, k_id].astype(np.int64)
        perm = atom_order(ids, radii, order)
        ids, radii = ids[perm], radii[perm]
        pos = block.data[perm][:, [k_x, k_y]] - origin
        inv = np.linalg.inv(box)
        # wrap into the cell; a position already inside is kept bit for bit
        pos = pos - np.floor(pos @ inv.T) @ box.T
        rows = pair_local(pair_blocks[step], columns, where=f"{pairs}: timestep {step}: ")
        index = {int(a): k for k, a in enumerate(ids)}
        try:
            where = np.array([index[int(a)] for a in rows.ids.ravel()],
                             np.int64).reshape(-1, 2)
        except KeyError as exc:
            raise ValueError(f"{pairs}: timestep {step}: atom id {exc.args[0]} not in "
                             f"{atoms}") from None
        force_on_1 = rows.normal + rows.shear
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


# --- writers -------------------------------------------------------------------------------


def format_dump(timestep: int, box: Any, columns: Sequence[str], data: Any, *,
                item: str = "ATOMS", origin: Any = (0.0, 0.0)) -> str:
    """One block of a LAMMPS text dump: ``dump custom`` (``item="ATOMS"``) or ``dump local``
    (``item="ENTRIES"``).

    Args:
      timestep: the block's timestep.
      box: (2, 2) cell matrix H (upper triangular) or (2,) side lengths; see
        :func:`bounds_from_cell`.
      columns: the header names.
      data: (rows, len(columns)); columns named in :data:`INTEGER_COLUMNS` are written as
        integers, every other with ``%.17g`` (the doubles read back exactly).
      item: ``"ATOMS"`` or ``"ENTRIES"``.
      origin: (2,) the cell's corner.

    Returns:
      The block's text, ending in a newline.

    Raises:
      ValueError: ``data`` not of shape (rows, len(columns)), another ``item``, or a cell
        LAMMPS cannot hold (:func:`bounds_from_cell`).
    """
    if item not in ("ATOMS", "ENTRIES"):
        raise ValueError(f"format_dump: item = {item!r} must be 'ATOMS' or 'ENTRIES'")
    data = np.asarray(data, np.float64).reshape(-1, len(columns))
    header, bounds = bounds_from_cell(box, origin)
    fmt = " ".join("%d" if c in INTEGER_COLUMNS else "%.17g" for c in columns)
    lines = [
        "ITEM: TIMESTEP", str(int(timestep)),
        f"ITEM: NUMBER OF {item}", str(data.shape[0]),
        f"ITEM: {header}",
        *(" ".join(f"{v:.17g}" for v in row) for row in bounds),
        f"ITEM: {item} " + " ".join(columns),
    ]
    ints = [k for k, c in enumerate(columns) if c in INTEGER_COLUMNS]
    values = data.astype(object)
    if ints:
        values[:, ints] = data[:, ints].astype(np.int64)
    body = "\n".join(fmt % tuple(row) for row in values.tolist())
    return "\n".join(lines) + "\n" + (body + "\n" if body else "")


def write_dump(path: str | os.PathLike, blocks: Iterable[str], sync: bool = True) -> Path:
    """Write the blocks of :func:`format_dump` to ``path``, atomically (gzipped if the name
    ends in ``.gz``; ``sync``: fsync before the rename). Returns the path."""
    text = "".join(blocks)
    if Path(path).suffix == ".gz":
        return io.atomic_write_bytes(path, gzip.compress(text.encode("utf-8"), mtime=0), sync)
    return io.atomic_write_text(path, text, sync)


#: Columns of the per-atom dump that :func:`format_snapshot_dumps` writes.
SNAPSHOT_ATOM_COLUMNS: tuple[str, ...] = ("id", "type", "radius", "x", "y", "vx", "vy", "fx", "fy")
#: Columns of the contact (``dump local``) file that :func:`format_snapshot_dumps` writes.
SNAPSHOT_PAIR_COLUMNS: tuple[str, ...] = ("patom1", "patom2", "fx", "fy", "fz", "p1", "p2", "p3")


def format_snapshot_dumps(snapshot: Any, timestep: int | None = None) -> tuple[str, str]:
    """A granjax snapshot as a LAMMPS per-atom dump and a contact ``dump local``, the pair
    that :func:`from_lammps` reads back.

    Atoms (:data:`SNAPSHOT_ATOM_COLUMNS`): id = index + 1, type from
    ``granjax.io.particle_types`` (1 the smallest radius), radius, x, y (the snapshot's
    positions, cell corner at the origin), vx, vy (the snapshot's ``velocities`` when it has
    them, else 0), fx, fy (the net contact force on the disk). Contacts
    (:data:`SNAPSHOT_PAIR_COLUMNS`), one row per contact i < j: the ids of i (atom 1) and j, the
    normal part ``fx fy fz`` and the shear part ``p1 p2 p3`` of the force on atom 1 from atom 2
    (as LAMMPS's ``compute pair/local`` reports them; z parts 0). The box is the snapshot's
    cell, tilted (``xy``) if H[0, 1] != 0. Every float with 17 significant digits.

    Args:
      snapshot: a mapping of ``granjax.io.SNAPSHOT_KEYS`` or a ``granjax.topology.Snapshot``.
      timestep: the dumps' timestep (default: ``meta["step"]`` when it is an integer, else 0).

    Returns:
      (atoms text, contacts text).

    Raises:
      ValueError: a cell LAMMPS cannot hold (H[1, 0] != 0).
    """
    def get(key):
        return snapshot[key] if isinstance(snapshot, Mapping) else getattr(snapshot, key)

    meta = io.snapshot_meta(snapshot)
    if timestep is None:
        step = meta.get("step", 0)
        timestep = step if isinstance(step, int) and not isinstance(step, bool) else 0
    box = np.asarray(get("box"), np.float64)
    pos = np.asarray(get("positions"), np.float64)
    radii = np.asarray(get("radii"), np.float64)
    n = radii.size
    try:
        raw_vel = get("velocities")
    except (KeyError, AttributeError):
        raw_vel = None
    vel = np.zeros((n, 2)) if raw_vel is None else np.asarray(raw_vel, np.float64).reshape(n, 2)
    branch, force, net = io.snapshot_forces(snapshot)
    pairs = np.asarray(get("contacts"), np.int64).reshape(-1, 2)
    unit = branch / np.linalg.norm(branch, axis=1, keepdims=True)
    fn = np.asarray(get("normal_force"), np.float64).reshape(-1)
    normal = fn[:, None] * unit  # the normal part of the force on j from i
    shear = force - normal
    atoms = np.column_stack([np.arange(1, n + 1), io.particle_types(radii), radii, pos, vel, net])
    zero = np.zeros(pairs.shape[0])
    local = np.column_stack([pairs + 1, -normal, zero, -(shear), zero])  # on atom 1 = i
    return (format_dump(timestep, box, SNAPSHOT_ATOM_COLUMNS, atoms),
            format_dump(timestep, box, SNAPSHOT_PAIR_COLUMNS, local, item="ENTRIES"))


def write_snapshot_dumps(snapshot: Any, atoms: str | os.PathLike, pairs: str | os.PathLike,
                         timestep: int | None = None, sync: bool = True) -> tuple[Path, Path]:
    """Write :func:`format_snapshot_dumps` of ``snapshot`` to ``atoms`` and ``pairs``,
    atomically (gzipped where a name ends in ``.gz``; ``sync``: fsync before the rename).
    Returns the two paths."""
    a, p = format_snapshot_dumps(snapshot, timestep)
    return write_dump(atoms, [a], sync), write_dump(pairs, [p], sync)


def write_data_file(path: str | os.PathLike, *, box: Any, positions: Any, diameters: Any,
                    types: Any, ids: Any = None, density: float = 1.0, velocities: Any = None,
                    spins: Any = None, title: str = "granjax", n_types: int | None = None
                    ) -> Path:
    """A LAMMPS data file (``atom_style sphere``, 2D), box corner at the origin, atomically.

    Every number is written with Python's ``repr`` (the shortest string that reads back as
    the same double), so LAMMPS reads the very doubles given.

    Args:
      path: destination.
      box: (2,) side lengths, or (2, 2) upper-triangular cell matrix (tilt ``xy`` = box[0, 1]).
      positions: (N, 2) Cartesian.
      diameters: (N,); types: (N,) int >= 1; ids: (N,) int (default 1..N).
      density: per-atom density column (with ``set ... density/disc`` LAMMPS overrides it).
      velocities: (N, 2), written in a ``Velocities`` section with ``spins`` (N,) as omega_z
        (zeros where not given); no section when both are None.
      title: the first line.
      n_types: the number of atom types (default: the largest type).

    Returns:
      The path written.

    Raises:
      ValueError: shapes that do not match N, a type < 1, or a cell LAMMPS cannot hold.
    """
    h = np.asarray(box, np.float64)
    h = np.diag(h) if h.shape == (2,) else h
    bounds_from_cell(h)  # validates the cell
    x = np.asarray(positions, np.float64).reshape(-1, 2)
    n = x.shape[0]
    d = np.asarray(diameters, np.float64).reshape(-1)
    kinds = np.asarray(types, np.int64).reshape(-1)
    ids = np.arange(1, n + 1) if ids is None else np.asarray(ids, np.int64).reshape(-1)
    for name, a in (("diameters", d), ("types", kinds), ("ids", ids)):
        if a.shape != (n,):
            raise ValueError(f"write_data_file: {name} has shape {a.shape}, expected ({n},)")
    if n and kinds.min() < 1:
        raise ValueError(f"write_data_file: types must be >= 1 (got {int(kinds.min())})")
    r = repr
    lines = [f"# {title}", "", f"{n} atoms",
             f"{n_types if n_types is not None else int(kinds.max(initial=1))} atom types", "",
             f"0.0 {r(float(h[0, 0]))} xlo xhi", f"0.0 {r(float(h[1, 1]))} ylo yhi",
             "-0.5 0.5 zlo zhi"]
    if h[0, 1] != 0.0:
        lines.append(f"{r(float(h[0, 1]))} 0.0 0.0 xy xz yz")
    lines += ["", "Atoms # sphere", ""]
    xs, ds, ks, ii = x.tolist(), d.tolist(), kinds.tolist(), ids.tolist()
    lines += [f"{ii[k]} {ks[k]} {r(ds[k])} {r(float(density))} {r(xs[k][0])} {r(xs[k][1])} 0.0"
              for k in range(n)]
    if velocities is not None or spins is not None:
        v = np.zeros((n, 2)) if velocities is None else np.asarray(velocities, np.float64)
        w = np.zeros(n) if spins is None else np.asarray(spins, np.float64).reshape(-1)
        if v.shape != (n, 2) or w.shape != (n,):
            raise ValueError(f"write_data_file: velocities {v.shape} / spins {w.shape} do not "
                             f"match N={n}")
        vs, ws = v.tolist(), w.tolist()
        lines += ["", "Velocities", ""]
        lines += [f"{ii[k]} {r(vs[k][0])} {r(vs[k][1])} 0.0 0.0 0.0 {r(ws[k])}"
                  for k in range(n)]
    return io.atomic_write_text(path, "\n".join(lines) + "\n")


class DataFile(NamedTuple):
    """A LAMMPS data file of ``atom_style sphere`` (2D), in the file's atom order.

    Attributes:
      box: (2, 2) float, the cell matrix H (columns a = (Lx, 0), b = (xy, Ly)).
      origin: (2,) float, the corner (xlo, ylo).
      ids: (N,) int, atom ids.
      types: (N,) int, atom types.
      diameters: (N,) float, the per-atom diameters.
      density: (N,) float, the per-atom density column.
      positions: (N, 2) float, Cartesian x, y as written (image flags not applied).
      velocities: (N, 2) float, vx, vy (zeros without a ``Velocities`` section).
      spins: (N,) float, omega_z (zeros without a ``Velocities`` section).
    """

    box: np.ndarray
    origin: np.ndarray
    ids: np.ndarray
    types: np.ndarray
    diameters: np.ndarray
    density: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    spins: np.ndarray


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def read_data_file(path: str | os.PathLike) -> DataFile:
    """A LAMMPS data file of ``atom_style sphere`` (what :func:`write_data_file` writes, or
    LAMMPS's ``write_data``; gzipped if ``path`` ends in ``.gz``): the header's counts and box,
    the ``Atoms`` rows (id type diameter density x y z [ix iy iz]) and the ``Velocities`` rows
    (id vx vy vz wx wy wz); other sections (``Masses``, ``Pair Coeffs``, ...) are skipped.

    Raises:
      ValueError: no ``atoms`` count or no ``Atoms`` section, an ``Atoms`` section of
        another style than sphere, rows that are short or fewer or more than the count, or
        ``Velocities`` rows whose ids are not the atoms'.
    """
    header: list[list[str]] = []
    sections: dict[str, tuple[str, list[list[str]]]] = {}
    current = None
    for raw in _read_text(path).splitlines()[1:]:  # the first line is the title
        text, _, comment = raw.partition("#")
        words = text.split()
        if not words:
            continue
        if not _is_number(words[0]):
            current = " ".join(words)
            sections[current] = (comment.strip(), [])
        elif current is None:
            header.append(words)
        else:
            sections[current][1].append(words)
    count, xy = None, 0.0
    lo, hi = np.zeros(2), np.zeros(2)
    for words in header:
        keys = words[-2:]
        if keys[-1] == "atoms":
            count = int(words[0])
        elif keys == ["xlo", "xhi"]:
            lo[0], hi[0] = float(words[0]), float(words[1])
        elif keys == ["ylo", "yhi"]:
            lo[1], hi[1] = float(words[0]), float(words[1])
        elif words[-3:] == ["xy", "xz", "yz"]:
            xy = float(words[0])
    if count is None or "Atoms" not in sections:
        raise ValueError(f"{path}: no 'atoms' count or no 'Atoms' section (not a LAMMPS data "
                         "file?)")
    style, rows = sections["Atoms"]
    if style and style != "sphere":
        raise ValueError(f"{path}: 'Atoms # {style}': only atom_style sphere is read")
    if len(rows) != count or any(len(r) < 7 for r in rows):
        raise ValueError(f"{path}: {len(rows)} 'Atoms' rows (header says {count} atoms), each "
                         "id type diameter density x y z")
    ids = np.array([int(r[0]) for r in rows], np.int64)
    types = np.array([int(r[1]) for r in rows], np.int64)
    values = np.array([r[2:6] for r in rows], np.float64).reshape(count, 4)
    velocities, spins = np.zeros((count, 2)), np.zeros(count)
    if "Velocities" in sections:
        vel = sections["Velocities"][1]
        where = {int(a): k for k, a in enumerate(ids)}
        at = [where.get(int(r[0]), -1) for r in vel]
        if len(vel) != count or min(at, default=0) < 0 or any(len(r) < 7 for r in vel):
            raise ValueError(f"{path}: the 'Velocities' rows (id vx vy vz wx wy wz) are not "
                             f"one per atom ({len(vel)} for {count})")
        v = np.array([r[1:7] for r in vel], np.float64).reshape(-1, 6)
        velocities[at], spins[at] = v[:, :2], v[:, 5]
    return DataFile(np.array([[hi[0] - lo[0], xy], [0.0, hi[1] - lo[1]]]), lo, ids, types,
                    values[:, 0], values[:, 1], values[:, 2:4], velocities, spins)


# --- LAMMPS states in granjax's particle order (numpy; the engine side is granjax.dem.lammps) ---

#: Header names -> quantities of the peer's local dumps (``shared/peers/lammps``,
#: ``tests/data/lammps_xcheck/xcheck.in``): ``compute pid all property/local patom1 patom2`` and
#: ``compute pf all pair/local fx fy fz p1 p2 p3 p4``, dumped as ``c_pid[k]`` and ``c_pf[k]``.
PEER_PAIR_COLUMNS: dict[str, str] = {
    **compute_columns("pid", "patom1 patom2"),
    **compute_columns("pf", "fx fy fz p1 p2 p3 p4"),
}


class LammpsState(NamedTuple):
    """One timestep of a LAMMPS dump in granjax's particle order (small disks first).

    Attributes:
      ids: (N,) int, the LAMMPS atom id of each granjax disk.
      radius: (N,) float, disk radii.
      box: (2,) float, side lengths Lx, Ly (hi - lo).
      position: (N, 2) float, fractional coordinates in [0, 1).
      velocity: (N, 2) float, Cartesian (peculiar) velocities (zero if not dumped).
      spin: (N,) float, angular velocity omega_z (zero if not dumped).
      force: (N, 2) float, the per-atom force fx, fy (NaN if not dumped).
      torque: (N,) float, tq_z (NaN if not dumped).
      timestep: the LAMMPS timestep.
    """

    ids: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    spin: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    timestep: int


def read_states(path: str | os.PathLike, ids: np.ndarray | None = None) -> list[LammpsState]:
    """Every timestep of a LAMMPS ``dump custom`` of a 2D orthogonal periodic box.

    Columns used: ``id``, ``diameter`` or ``radius`` (or neither, if ``ids`` gives the order and
    radii come from elsewhere), ``x y`` (or scaled ``xs ys``), optionally ``vx vy``, ``omegaz``,
    ``fx fy``, ``tqz``.

    Args:
      path: the dump file (text, or gzipped text ending in ``.gz``).
      ids: (N,) the id order to use (e.g. from an earlier :func:`read_state`); by default the
        disks are sorted by radius, stable in the id (granjax's order: small disks first).

    Returns:
      One :class:`LammpsState` per timestep, in timestep order.

    Raises:
      ValueError: a missing column, a tilted box, or ids that do not match.
    """
    out = []
    for step, block in sorted(read_dump(path, "ATOMS").items()):
        bounds, columns, data = block.bounds, block.columns, block.data
        col = {name: k for k, name in enumerate(columns)}
        if bounds.shape[1] > 2 and np.any(bounds[:, 2] != 0):
            raise ValueError(f"{path}: timestep {step}: tilted box (granjax's cell is diagonal)")
        if "id" not in col:
            raise ValueError(f"{path}: timestep {step}: no column 'id' in {columns}")
        lo, hi = bounds[:2, 0], bounds[:2, 1]
        box = hi - lo
        atom_id = data[:, col["id"]].astype(np.int64)
        radius = atom_radii(block)
        if ids is None:
            if radius is None:
                raise ValueError(f"{path}: timestep {step}: no 'radius' or 'diameter' column "
                                 "(give ids)")
            order = atom_order(atom_id, radius, "size")
        else:
            where = {int(a): k for k, a in enumerate(atom_id)}
            missing = [int(a) for a in ids if int(a) not in where]
            if missing or len(ids) != atom_id.size:
                raise ValueError(f"{path}: timestep {step}: ids do not match the dump's "
                                 f"({len(ids)} given, {atom_id.size} dumped)")
            order = np.array([where[int(a)] for a in ids])
        rows = data[order]

        def take(names, fill, rows=rows, col=col):
            if all(n in col for n in names):
                return rows[:, [col[n] for n in names]]
            return np.full((rows.shape[0], len(names)), fill)

        if "x" in col and "y" in col:
            frac = (rows[:, [col["x"], col["y"]]] - lo) / box
        elif "xs" in col and "ys" in col:
            frac = rows[:, [col["xs"], col["ys"]]]
        else:
            raise ValueError(f"{path}: timestep {step}: no columns 'x y' (or 'xs ys')")
        frac = frac - np.floor(frac)
        out.append(LammpsState(
            ids=atom_id[order], radius=None if radius is None else radius[order], box=box,
            position=frac, velocity=take(("vx", "vy"), 0.0), spin=take(("omegaz",), 0.0)[:, 0],
            force=take(("fx", "fy"), np.nan), torque=take(("tqz",), np.nan)[:, 0],
            timestep=int(step)))
    return out


def read_state(path: str | os.PathLike, timestep: int | None = None) -> LammpsState:
    """One timestep (default: the first) of a dump; see :func:`read_states`."""
    states = read_states(path)
    if timestep is None:
        return states[0]
    for s in states:
        if s.timestep == timestep:
            return s
    raise ValueError(f"{path}: no timestep {timestep} (has {[s.timestep for s in states]})")


class PairLocal(NamedTuple):
    """Per-contact forces as LAMMPS's ``compute pair/local`` reports them (read by
    :func:`read_pair_local`, evaluated on a granjax state by
    :func:`granjax.dem.lammps.pair_local_forces`), for pairs (i, j) in granjax's order, i < j.

    Attributes:
      pairs: (M, 2) int, granjax indices i < j.
      normal: (M, 2) float, the normal force on j from i (Cartesian, damping included).
      shear: (M, 2) float, the tangential (shear) force on j from i (Cartesian).
    """

    pairs: np.ndarray
    normal: np.ndarray
    shear: np.ndarray


def read_pair_local(path: str | os.PathLike, ids: np.ndarray, timestep: int,
                    columns: dict[str, str] | None = None) -> PairLocal:
    """A ``dump local`` of ``patom1 patom2 fx fy [fz] p1 p2 [p3]`` (``compute pair/local fx fy
    fz p1 p2 ...``: normal and shear force on atom 1), columns found by name
    (:func:`pair_local`), as forces on j from i in granjax's indices.

    Args:
      path: the dump (text or ``.gz``); ids: (N,) LAMMPS id of each granjax disk; timestep:
        which block; columns: header name -> quantity for a header that names the computes
        (:func:`compute_columns`).

    Raises:
      ValueError: no such timestep, a missing column (named), or an unknown atom id.
    """
    blocks = read_dump(path, "ENTRIES")
    if timestep not in blocks:
        raise ValueError(f"{path}: no timestep {timestep}")
    rows = pair_local(blocks[timestep], columns, where=f"{path}: timestep {timestep}: ")
    index = np.full(int(max(ids.max(), rows.ids.max(initial=0))) + 1, -1)
    index[ids] = np.arange(ids.size)
    a, b = index[rows.ids[:, 0]], index[rows.ids[:, 1]]
    if np.any(a < 0) or np.any(b < 0):
        raise ValueError(f"{path}: timestep {timestep}: unknown atom id")
    swap = a > b
    sign = np.where(swap, 1.0, -1.0)[:, None]  # on atom 1 -> on j from i
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return PairLocal(pairs[order], (sign * rows.normal)[order], (sign * rows.shear)[order])


#: The most distinct sizes that get one LAMMPS atom type each (:func:`write_data_file`,
#: :func:`matched_damping`, as ``granjax.io.particle_types``); more sizes (a continuous
#: distribution) are all type 1, their diameters per atom.
MAX_SIZE_TYPES = 16


def write_state_data_file(path: str | os.PathLike, state: LammpsState, *,
                          density: float = 1.0, title: str = "granjax") -> Path:
    """A LAMMPS data file (atom_style sphere, with Velocities) of ``state``, box origin at 0
    (:func:`write_data_file`), any number of sizes: every atom's diameter, and
    type k the k-th smallest of up to :data:`MAX_SIZE_TYPES` distinct sizes (all type 1
    beyond: a continuous distribution); at least two types are declared (the peer's input
    sets both). :func:`read_state_data_file` reads it back.

    Every number is written with 17 significant digits, so LAMMPS reads the very doubles that
    granjax holds (x = s L with s, L as given).
    """
    types = io.particle_types(state.radius, MAX_SIZE_TYPES)
    return write_data_file(
        path, box=np.asarray(state.box, np.float64), positions=state.position * state.box,
        diameters=2 * state.radius, types=types, ids=state.ids, density=density,
        velocities=state.velocity, spins=state.spin, title=title,
        n_types=max(2, int(types.max(initial=1))))


def read_state_data_file(path: str | os.PathLike) -> LammpsState:
    """The state of a LAMMPS data file (atom_style sphere, an orthogonal periodic box) in
    granjax's order: the disks sorted by diameter, stable in the id (as :func:`read_states`);
    positions fractional in [0, 1), velocities and spins from its ``Velocities`` section
    (zero without one), forces and torques NaN, timestep 0.

    Raises:
      ValueError: a tilted box, or what :func:`read_data_file` refuses.
    """
    data = read_data_file(path)
    if data.box[0, 1] != 0:
        raise ValueError(f"{path}: tilted box (granjax's cell is diagonal)")
    radius = 0.5 * data.diameters
    order = atom_order(data.ids, radius, "size")
    box = np.diag(data.box).copy()
    frac = (data.positions[order] - data.origin) / box
    n = order.size
    return LammpsState(ids=data.ids[order], radius=radius[order], box=box,
                       position=frac - np.floor(frac), velocity=data.velocities[order],
                       spin=data.spins[order], force=np.full((n, 2), np.nan),
                       torque=np.full(n, np.nan), timestep=0)


# --- running LAMMPS --------------------------------------------------------------------------


class LammpsRun(NamedTuple):
    """A finished LAMMPS run.

    Attributes:
      command: the command line run.
      wall_s: wall-clock seconds of the subprocess.
      log: the path of its log file.
    """

    command: tuple[str, ...]
    wall_s: float
    log: Path

    def loop_times(self) -> list[float]:
        """The ``Loop time of`` seconds of every ``run`` in the log (:func:`loop_times`)."""
        return loop_times(self.log.read_text())


def lammps_env(lmp: str | os.PathLike, threads: int = 1,
               base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for ``lmp``: ``base`` (default ``os.environ``) with the ``lib`` folder
    beside the binary's ``bin`` folder (a PyPI ``lammps`` wheel's venv) put first on
    ``LD_LIBRARY_PATH`` and ``OMP_NUM_THREADS=threads``."""
    env = dict(os.environ if base is None else base)
    lib = Path(lmp).parent.parent / "lib"
    old = env.get("LD_LIBRARY_PATH", "")
    env["LD_LIBRARY_PATH"] = f"{lib}:{old}" if old else str(lib)
    env["OMP_NUM_THREADS"] = str(int(threads))
    return env


def run_lammps(args: Sequence[str], *, lmp: str | os.PathLike, cwd: str | os.PathLike,
               ranks: int = 1, mpirun: str | os.PathLike | None = None,
               log: str | os.PathLike = "log.lammps", threads: int = 1,
               variables: Mapping[str, Any] | None = None) -> LammpsRun:
    """Run ``lmp -log LOG -screen none ARGS -var K V ...`` in ``cwd`` (``mpirun -np ranks``
    first when ``ranks > 1``); raises on a non-zero exit.

    Args:
      args: the command-line arguments, e.g. ``["-in", "shear.in"]``.
      lmp: the LAMMPS binary.
      cwd: the working folder (input files, dumps and the log are relative to it).
      ranks: MPI ranks; ``mpirun`` defaults to the ``mpirun`` beside ``lmp``.
      log: the log file (relative to ``cwd``).
      threads: ``OMP_NUM_THREADS``.
      variables: ``-var`` name -> value (floats with ``repr``: LAMMPS gets the very doubles).

    Returns:
      :class:`LammpsRun`.

    Raises:
      ValueError: ``ranks < 1``.
      subprocess.CalledProcessError: LAMMPS failed (its log says why).
    """
    if int(ranks) < 1:
        raise ValueError(f"run_lammps: ranks = {ranks!r} must be >= 1")
    cmd = [str(lmp), "-log", str(log), "-screen", "none", *map(str, args)]
    for k, v in (variables or {}).items():
        cmd += ["-var", str(k), repr(v) if isinstance(v, float) else str(v)]
    if ranks > 1:
        runner = Path(lmp).parent / "mpirun" if mpirun is None else Path(mpirun)
        cmd = [str(runner), "-np", str(int(ranks)), *cmd]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=lammps_env(lmp, threads), check=True,
                   stdout=subprocess.DEVNULL)
    return LammpsRun(tuple(cmd), time.perf_counter() - t0, Path(cwd, log))


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+)")


def loop_times(log: str) -> list[float]:
    """The seconds of every ``Loop time of`` line of a LAMMPS log text, in order."""
    return [float(m.group(1)) for m in _LOOP.finditer(log)]
