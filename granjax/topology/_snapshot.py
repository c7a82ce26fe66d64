"""Reading and validating snapshots (the snapshot format of :mod:`granjax.io`)."""

from __future__ import annotations

import json
import math
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granjax.io import SNAPSHOT_KEYS, snapshot_format_version

OPTIONAL_KEYS: tuple[str, ...] = ("tangential_force", "meta")
REQUIRED_KEYS: tuple[str, ...] = tuple(k for k in SNAPSHOT_KEYS if k not in OPTIONAL_KEYS)
"""Keys a snapshot must hold; ``tangential_force`` (default zeros) and ``meta`` may be absent."""


@dataclass(frozen=True)
class Snapshot:
    """One validated snapshot on the host.

    Attributes:
      box: (2, 2) float, cell matrix H (columns are the cell vectors), length units; det H > 0.
      positions: (N, 2) float, Cartesian centres.
      radii: (N,) float, > 0.
      contacts: (M, 2) int, pairs i < j (pairs given as i > j are swapped on reading and their
        shift negated; the normal and tangential force keep their values, see ``read_snapshot``).
      shifts: (M, 2) int, image offsets: branch i->j = positions[j] + H @ shift - positions[i].
      normal_force: (M,) float, >= 0, force units.
      tangential_force: (M,) float, signed along t = (-n_y, n_x).
      meta: the decoded JSON metadata (empty when absent).
      source: where the snapshot came from (a path, or ``"<mapping>"``).
      velocities: (N, 2) float, the disks' velocities (length per time unit), or None where
        the file has none (the key is optional).
    """

    box: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    contacts: np.ndarray
    shifts: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    meta: dict = field(default_factory=dict)
    source: str = "<mapping>"
    velocities: np.ndarray | None = None

    @property
    def num_particles(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_contacts(self) -> int:
        return int(self.contacts.shape[0])

    @property
    def branch(self) -> np.ndarray:
        """(M, 2) float, branch vectors i->j, length units."""
        return branch_vectors(self.box, self.positions, self.contacts, self.shifts)


def branch_vectors(box: np.ndarray, positions: np.ndarray, pairs: np.ndarray,
                   shifts: np.ndarray) -> np.ndarray:
    """(M, 2) float, branch vectors i->j of the (M, 2) pairs (i, j) with (M, 2) image shifts:
    positions[j] + H @ shift - positions[i], in the length units of ``positions``."""
    i, j = pairs.T
    return positions[j] + shifts @ box.T - positions[i]


def _array(name: str, value: Any, ndim: int, kind: str, shape: tuple) -> np.ndarray:
    """Converts one entry and checks its dimension, dtype kind and shape (freud-style)."""
    a = np.asarray(value)
    if kind == "i":
        if a.size and a.dtype.kind not in "iu":
            raise ValueError(f"{name}: dtype {a.dtype}, expected an integer array")
        a = a.astype(np.int64)
    else:
        if a.dtype.kind not in "iuf":
            raise ValueError(f"{name}: dtype {a.dtype}, expected a real array")
        a = a.astype(np.float64)
    if a.size == 0 and a.ndim != ndim:
        a = a.reshape((0,) + tuple(shape[1:]))
    if a.ndim != ndim or any(
        s is not None and s != t for s, t in zip(shape, a.shape, strict=False)
    ):
        dims = ["?" if s is None else str(s) for s in shape]
        want = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
        raise ValueError(f"{name}: shape {a.shape}, expected {want}")
    if kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(
            f"{name}: non-finite value at index {np.argwhere(~np.isfinite(a))[0].tolist()}"
        )
    return a


_NPY_HEADER = re.compile(
    r"\{'descr': '([<>|=]?[a-zA-Z]\d*)', 'fortran_order': (False|True), "
    r"'shape': \(((?:\d+, ?)*\d*)\), \}\s*\Z"
)


def _zip_members(buf: bytes) -> list[tuple] | None:
    """(name, its bytes, flags, method, CRC, compressed size, size, local header offset) of
    each member
    of a plain zip archive (no comment, no zip64 records, nothing before or after the
    archive), from its central directory; None for any other file."""
    if len(buf) < 22 or buf[-22:-18] != b"PK\x05\x06":
        return None
    _, disk, cd_disk, on_disk, count, cd_size, cd_offset, comment = struct.unpack_from(
        "<4s4H2LH", buf, len(buf) - 22
    )
    if disk or cd_disk or on_disk != count or comment or cd_offset + cd_size != len(buf) - 22:
        return None
    members = []
    at = cd_offset
    for _ in range(count):
        if buf[at : at + 4] != b"PK\x01\x02":
            return None
        fields = struct.unpack_from("<4H3L3H", buf, at + 8)
        flags, method, _, _, crc, packed, size, name_len, extra_len, note_len = fields
        (offset,) = struct.unpack_from("<L", buf, at + 42)
        if 0xFFFFFFFF in (packed, size, offset):
            return None
        raw = buf[at + 46 : at + 46 + name_len]
        name = raw.decode("utf-8" if flags & 0x800 else "cp437")
        members.append((name, raw, flags, method, crc, packed, size, offset))
        at += 46 + name_len + extra_len + note_len
    return members if at == cd_offset + cd_size else None


def _read_npz(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of an uncompressed ``.npz`` (as ``numpy.savez`` writes it), from one read of
    the file; None for anything else (compressed or encrypted members, other member names,
    object or structured dtypes, a bad CRC, an unreadable file, a zip that is not plain),
    which ``numpy.load`` reads (or rejects) instead. The arrays are read-only views of the
    file's bytes."""
    try:
        buf = path.read_bytes()
    except OSError:
        return None
    members = _zip_members(buf)
    if members is None:
        return None
    view = memoryview(buf)
    out: dict[str, np.ndarray] = {}
    for name, raw, flags, method, crc, packed, size, start in members:
        if method != zipfile.ZIP_STORED or flags & 0x1 or not name.endswith(".npy"):
            return None
        if name[:-4] in out or packed != size or buf[start : start + 4] != b"PK\x03\x04":
            return None
        name_len, extra_len = struct.unpack_from("<HH", buf, start + 26)
        if buf[start + 30 : start + 30 + name_len] != raw:  # as zipfile checks
            return None
        begin = start + 30 + name_len + extra_len
        data = view[begin : begin + size]
        if len(data) != size or zlib.crc32(data) != crc:
            return None
        if bytes(data[:6]) != b"\x93NUMPY" or data[6] not in (1, 2, 3):
            return None
        major = data[6]
        if major == 1:
            (size,) = struct.unpack_from("<H", data, 8)
            offset = 10
        else:
            (size,) = struct.unpack_from("<I", data, 8)
            offset = 12
        header = bytes(data[offset : offset + size]).decode("utf8" if major == 3 else "latin1")
        match = _NPY_HEADER.match(header)
        if match is None:
            return None
        dtype = np.dtype(match[1])
        if dtype.hasobject or dtype.fields is not None:
            return None
        shape = tuple(int(d) for d in match[3].split(",") if d.strip())
        items = math.prod(shape)
        offset += size
        if offset + items * dtype.itemsize != len(data):
            return None
        array = np.frombuffer(data, dtype=dtype, count=items, offset=offset)
        out[name[:-4]] = array.reshape(shape, order="F" if match[2] == "True" else "C")
    return out


def read_snapshot(
    source: str | os.PathLike | Mapping[str, Any], *, name: str | None = None
) -> Snapshot:
    """Reads one snapshot from an ``.npz`` path or an in-memory mapping of the same keys.

    Every defect raises a ``ValueError`` whose message starts with the source name and names the
    key and the offending entry: ``missing key 'contacts'``, ``contacts: index 7 out of range
    [0, 5) at contact 3``, ``contacts: i == j (particle 2 touches itself) at contact 1``,
    ``shifts: shape (3, 3), expected (3, 2)``, ``normal_force: negative value -0.1 at contact 2``,
    as well as wrong shapes or dtypes of the other keys, non-finite values, a cell with
    det H <= 0, non-positive radii, zero-length branch vectors and duplicate contacts.

    Args:
      source: path to a ``.npz`` file, or a mapping with the keys of :data:`REQUIRED_KEYS` (plus
        optionally ``tangential_force`` and ``meta``).
      name: label used in error messages and stored as ``source`` (default: the path).

    Returns:
      The validated :class:`Snapshot` (float64 / int64 arrays). Contacts given as i > j are
      swapped to i < j with the shift negated; n and t both flip with the swap and the force on
      the other particle is the reaction, so the normal and tangential components are unchanged.

    Raises:
      ValueError: on any defect, before anything is returned.
    """
    if isinstance(source, Mapping):
        label = name or "<mapping>"
        data = dict(source)
    else:
        label = name or str(source)
        path = Path(source)
        data = _read_npz(path)
        if data is None:
            try:
                with np.load(path, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
            except (OSError, ValueError, zipfile.BadZipFile) as exc:
                raise ValueError(f"{label}: cannot read as .npz ({exc})") from exc
    try:
        return _validate(data, label)
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None


def _has_duplicate_rows(key: np.ndarray, n: int) -> bool:
    """Whether two rows (i, j, shift x, shift y) of ``key`` (M, 4) int are equal, with
    ``0 <= i, j < n``: one integer per row where it fits in int64, else a row sort."""
    low_x, low_y = int(key[:, 2].min()), int(key[:, 3].min())
    span_x, span_y = int(key[:, 2].max()) - low_x + 1, int(key[:, 3].max()) - low_y + 1
    if n * n * span_x * span_y < 2**62:
        code = ((key[:, 0] * n + key[:, 1]) * span_x + (key[:, 2] - low_x)) * span_y + (
            key[:, 3] - low_y
        )
        code.sort()
        return bool(np.any(code[1:] == code[:-1]))
    rows = key[np.lexsort(key.T[::-1])]
    return bool(np.any(np.all(rows[1:] == rows[:-1], axis=1)))


def _validate(data: dict[str, Any], label: str) -> Snapshot:
    snapshot_format_version(data)  # 0 (no key) or this granjax's; a newer one is refused
    for key in REQUIRED_KEYS:
        if key not in data:
            raise ValueError(f"missing key {key!r}")
    box = _array("box", data["box"], 2, "f", (2, 2))
    if np.linalg.det(box) <= 0:
        raise ValueError(f"box: det H = {np.linalg.det(box):.6g}, expected > 0 (right-handed cell)")
    positions = _array("positions", data["positions"], 2, "f", (None, 2))
    n = positions.shape[0]
    radii = _array("radii", data["radii"], 1, "f", (n,))
    if np.any(radii <= 0):
        k = int(np.argmax(radii <= 0))
        raise ValueError(f"radii: non-positive value {radii[k]:.6g} at particle {k}")
    contacts = _array("contacts", data["contacts"], 2, "i", (None, 2))
    m = contacts.shape[0]
    shifts = _array("shifts", data["shifts"], 2, "i", (m, 2))
    normal = _array("normal_force", data["normal_force"], 1, "f", (m,))
    tangential = _array("tangential_force", data.get("tangential_force", np.zeros(m)), 1, "f", (m,))
    bad = (contacts < 0) | (contacts >= n)
    if np.any(bad):
        k = int(np.argmax(bad.any(axis=1)))
        idx = int(contacts[k][bad[k]][0])
        raise ValueError(f"contacts: index {idx} out of range [0, {n}) at contact {k}")
    same = contacts[:, 0] == contacts[:, 1]
    if np.any(same):
        k = int(np.argmax(same))
        raise ValueError(
            f"contacts: i == j (particle {contacts[k, 0]} touches itself) at contact {k}"
        )
    if np.any(normal < 0):
        k = int(np.argmax(normal < 0))
        raise ValueError(f"normal_force: negative value {normal[k]:.6g} at contact {k}")
    swap = contacts[:, 0] > contacts[:, 1]
    contacts = np.where(swap[:, None], contacts[:, ::-1], contacts)
    shifts = np.where(swap[:, None], -shifts, shifts)
    if m and _has_duplicate_rows(np.concatenate([contacts, shifts], axis=1), n):
        key = np.concatenate([contacts, shifts], axis=1)  # say which (sorted first)
        uniq, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
        if np.any(counts > 1):
            row = uniq[np.argmax(counts > 1)]
            dup = np.flatnonzero(np.all(key == row, axis=1))
            raise ValueError(
                f"contacts: duplicate contact {row[:2].tolist()} with shift {row[2:].tolist()} "
                f"at contacts {dup.tolist()}"
            )
    snap_meta: dict = {}
    if "meta" in data:
        raw = data["meta"]
        raw = raw.item() if isinstance(raw, np.ndarray) else raw
        if isinstance(raw, bytes):
            raw = raw.decode()
        if isinstance(raw, Mapping):
            snap_meta = dict(raw)
        else:
            try:
                snap_meta = json.loads(str(raw)) if str(raw) else {}
            except json.JSONDecodeError as exc:
                raise ValueError(f"meta: not valid JSON ({exc})") from None
            if not isinstance(snap_meta, dict):
                raise ValueError("meta: expected a JSON object")
    snap = Snapshot(
        box=box,
        positions=positions,
        radii=radii,
        contacts=contacts,
        shifts=shifts,
        normal_force=normal,
        tangential_force=tangential,
        meta=snap_meta,
        source=label,
        velocities=None if data.get("velocities") is None else _array(
            "velocities", data["velocities"], 2, "f", (n, 2)),
    )
    if m:
        branch = snap.branch
        zero = np.add.reduce(branch * branch, axis=1) == 0  # the squared norm numpy's norm takes
        if zero.any():
            k = int(np.argmax(zero))
            raise ValueError(f"contacts: zero-length branch vector at contact {k}")
    return snap
