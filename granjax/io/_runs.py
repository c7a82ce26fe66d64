"""The run folder's formats: file names, history.csv, snapshot names, run records, merging.

A run folder (written by :func:`granjax.dem.shear`, joined from parts by :func:`merge`):

- :data:`HISTORY` (``history.csv``): a header line naming the columns
  (:data:`HISTORY_COLUMNS`), then one line per assembly per recorded step; ``assembly`` as an
  integer, every other value as ``repr(float)`` (the shortest text that reads back to the
  same float). Lines are only ever appended whole (:class:`HistoryWriter`); a last line
  without its newline, or with the wrong number of fields, is what a run killed mid-append
  leaves and is ignored by :func:`read_history`.
- :data:`SNAPSHOTS` (``snapshots/``): one ``.npz`` per assembly and strain
  (:func:`granjax.io.write_snapshot`), named by :func:`snapshot_name`.
- :data:`CHECKPOINT` (``checkpoint.npz``): the state of a run
  (:func:`granjax.dem.checkpoint.write`); :func:`checkpoint_info` reads its JSON record
  without JAX.
- :data:`LOCK` (``run.lock``): held (``flock``) by the one process writing the folder
  (:class:`RunLock`), naming its pid and host; left behind when the run ends or dies, where
  it marks the folder as a run's without blocking the next one.
- :data:`RUN_RECORD` (``run.json``, ``granjax shear``), :data:`COMPACTION`
  (``compaction.json``), :data:`MERGED` (``merged.json``, :func:`merge`): JSON records;
  :func:`read_run_info` reads the run's scene and friction from whichever is there.

Also the paper's critical-state window :data:`WINDOW`. The paper's scene itself (the 468:208
mixture, the snapshot strains) is :class:`granjax.dem.Scene`'s defaults.

No JAX here.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import socket
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from granjax.io import _files as io

#: Columns of ``history.csv``, in the order :class:`HistoryWriter` writes them: the assembly
#: (integer id), the stage's signed strain (biaxial: the compressive engineering strain
#: 1 - Lx/Lx0; simple shear: the shear strain gamma), the stress diagonal s11, s22 (force per
#: length, units of kn), p = (s11 + s22)/2, q/p = (s11 - s22)/(s11 + s22), the porosity,
#: contacts per disk (2 M / N), the inertial number, then the shear stress s12 (compression
#: positive: s12 < 0 where the shear strain is > 0, the top moving towards +x), the shear
#: strain (simple shear: gamma; biaxial: the engineering shear strain e_x - e_y =
#: Ly/Ly0 - Lx/Lx0), tau/p = s12 / p, and the accumulated path strain (the strain of a
#: monotonic stage; the sum of |d strain| of a cyclic one).
HISTORY_COLUMNS: tuple[str, ...] = ("assembly", "strain", "s11", "s22", "p", "q_over_p",
                                    "porosity", "contacts_per_disk", "inertial_number",
                                    "s12", "shear_strain", "tau_over_p", "path_strain")
#: The columns of history files written before ``s12`` .. ``path_strain`` (read back with
#: those as NaN, ``path_strain`` as ``strain``: they were monotonic biaxial runs).
PAPER_HISTORY_COLUMNS: tuple[str, ...] = HISTORY_COLUMNS[:9]
#: File names inside a run folder.
HISTORY = "history.csv"
SNAPSHOTS = "snapshots"
CHECKPOINT = "checkpoint.npz"
CHECKPOINT_PREVIOUS = "checkpoint.prev.npz"
RUN_RECORD = "run.json"
COMPACTION = "compaction.json"
MERGED = "merged.json"
LOCK = "run.lock"
#: The paper's critical-state window of strain (snapshots and history rows in it are analysed).
WINDOW: tuple[float, float] = (0.16, 0.25)
#: Snapshot file names (:func:`snapshot_name`): group 1 the assembly, group 2 the strain.
SNAPSHOT_PATTERN = re.compile(r"a(\d+)_strain([0-9.]+)\.npz$")

_INTEGER_COLUMNS = frozenset({"assembly"})


# --- history.csv -------------------------------------------------------------------------------

def column(name: str, columns: Sequence[str] = HISTORY_COLUMNS) -> int:
    """Index of the column ``name`` in ``columns`` (default :data:`HISTORY_COLUMNS`).

    Raises:
      ValueError: ``name`` is not one of ``columns``.
    """
    columns = tuple(columns)
    if name not in columns:
        raise ValueError(f"column: name = {name!r} is not a history column (allowed: "
                         f"{', '.join(columns)})")
    return columns.index(name)


def _check_columns(columns: Sequence[str]) -> tuple[str, ...]:
    columns = tuple(columns)
    if not columns:
        raise ValueError("history: columns is empty")
    for c in columns:
        if not isinstance(c, str) or not c or any(ch in c for ch in ",\n\r#"):
            raise ValueError(f"history: column name {c!r} must be a non-empty str without "
                             "',', '#' or line breaks")
    if len(set(columns)) != len(columns):
        raise ValueError(f"history: columns {columns} repeat a name")
    return columns


def _header(columns: tuple[str, ...]) -> bytes:
    return (",".join(columns) + "\n").encode()


def _format_rows(rows, columns: tuple[str, ...], path: Path) -> bytes:
    """(R, C) rows -> the complete lines of history.csv (b"" for R = 0)."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(columns):
        raise ValueError(f"{path}: rows of shape {rows.shape}, expected (R, {len(columns)}) "
                         f"for the columns {', '.join(columns)}")
    whole = [k for k, c in enumerate(columns) if c in _INTEGER_COLUMNS]
    for k in whole:
        v = rows[:, k]
        if not np.all(np.isfinite(v) & (v == np.round(v))):
            raise ValueError(f"{path}: column {columns[k]!r} holds values that are not "
                             "integers")
    lines = []
    for r in rows.tolist():
        for k in whole:
            r[k] = int(r[k])
        lines.append(",".join(map(repr, r)))
    return ("\n".join(lines) + "\n").encode() if lines else b""


def read_history(path: str | os.PathLike,
                 columns: Sequence[str] = HISTORY_COLUMNS) -> np.ndarray:
    """Read ``history.csv`` by the names in its header.

    A last line without its newline, or with the wrong number of fields, is ignored (what a
    run killed mid-append leaves); floats read back bit for bit what was written.

    Args:
      path: the file.
      columns: the columns to return, in this order (the file may hold more, in any order).
        A file of :data:`PAPER_HISTORY_COLUMNS` reads its missing new columns as NaN
        (``path_strain`` as its ``strain``).

    Returns:
      (R, len(columns)) float64 array; (0, len(columns)) for a file with only its header.

    Raises:
      ValueError: no header line, a column of ``columns`` missing from the header, or a line
        before the last with the wrong number of fields (naming the file).
    """
    path = Path(path)
    columns = _check_columns(columns)
    lines = path.read_text(encoding="utf-8").split("\n")
    # the element after the last newline: "" for a complete file, else a partial line
    lines.pop()
    if not lines:
        raise ValueError(f"{path}: no header line (an empty history)")
    names = [h.strip() for h in lines[0].rstrip("\r").lstrip("#").split(",")]
    where = {c: k for k, c in enumerate(names)}
    older = set(PAPER_HISTORY_COLUMNS) <= set(names)  # a file from before the new columns
    for c in columns:
        if c not in where and not (older and c in HISTORY_COLUMNS):
            raise ValueError(f"{path}: no column {c!r} (the header has {', '.join(names)})")
    body = lines[1:]
    width = len(names)
    if body and body[-1].count(",") != width - 1:
        body.pop()
    for k, line in enumerate(body):
        if line.count(",") != width - 1:
            raise ValueError(f"{path}: line {k + 2} has {line.count(',') + 1} fields, "
                             f"expected {width}")
    if not body:
        return np.zeros((0, len(columns)))
    table = np.loadtxt(body, delimiter=",", dtype=np.float64, ndmin=2)

    def col(c):
        if c in where:
            return table[:, where[c]]
        if c == "path_strain":
            return table[:, where["strain"]]
        return np.full(table.shape[0], np.nan)

    return np.stack([col(c) for c in columns], axis=1)


def write_history(path: str | os.PathLike, rows,
                  columns: Sequence[str] = HISTORY_COLUMNS) -> Path:
    """Write a whole ``history.csv`` atomically (temporary file + rename), in the format of
    :class:`HistoryWriter`.

    Args:
      path: the file (its folder is created).
      rows: (R, len(columns)) values; the ``assembly`` column must hold integers.
      columns: the header.

    Returns:
      the path.

    Raises:
      ValueError: rows of another width, or a non-integer assembly.
    """
    path = Path(path)
    columns = _check_columns(columns)
    return io.atomic_write_bytes(path, _header(columns) + _format_rows(rows, columns, path))


def _end_of_last_line(f, size: int) -> int:
    """Offset just after the last b"\\n" of the open binary file ``f`` (0 if none)."""
    pos = size
    while pos > 0:
        start = max(0, pos - 65536)
        f.seek(start)
        chunk = f.read(pos - start)
        k = chunk.rfind(b"\n")
        if k >= 0:
            return start + k + 1
        pos = start
    return 0


class HistoryWriter:
    """The appending writer of ``history.csv``.

    Opening an existing file checks its header against ``columns`` and cuts off a last line
    without its newline (left by a run killed mid-append). :meth:`append` adds complete lines
    with one ``os.write`` on a file opened in append mode, so an append costs what it writes;
    the lines reach the operating system at once (nothing is buffered in this process) but
    are not forced to disk: :meth:`sync` does that (call it before writing a checkpoint that
    counts the rows). One writer per file at a time.

    Args:
      path: the file (created with its header if missing or empty; its folder too).
      columns: the header (default :data:`HISTORY_COLUMNS`).
      new: start the file afresh (header only), replacing whatever is there.

    Raises:
      ValueError: the existing file's header differs from ``columns`` (naming the file).
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str] = HISTORY_COLUMNS, *,
                 new: bool = False):
        self.path = Path(path)
        self.columns = _check_columns(columns)
        self._header = _header(self.columns)
        self._fd: int | None = None
        if new:
            write_history(self.path, np.zeros((0, len(self.columns))), self.columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            self._prepare(fd)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd

    def _prepare(self, fd: int) -> None:
        size = os.fstat(fd).st_size
        with open(self.path, "rb") as f:
            first = f.readline()
            if first.endswith(b"\n"):
                if first != self._header:
                    raise ValueError(f"{self.path}: header {first.decode(errors='replace')!r}"
                                     f" differs from the columns {','.join(self.columns)!r}")
                end = _end_of_last_line(f, size)
            elif self._header.startswith(first):
                end = 0  # empty, or a header cut short
            else:
                raise ValueError(f"{self.path}: not a history file with the columns "
                                 f"{','.join(self.columns)!r} (no header line)")
        if end < size:
            os.ftruncate(fd, end)
        if end == 0:
            self._write(fd, self._header)

    @staticmethod
    def _write(fd: int, data: bytes) -> None:
        done = os.write(fd, data)
        while done < len(data):  # a short write (a full disk, a signal): finish or raise
            done += os.write(fd, data[done:])

    def _open_fd(self) -> int:
        if self._fd is None:
            raise ValueError(f"{self.path}: the HistoryWriter is closed")
        return self._fd

    def append(self, rows) -> None:
        """Append ``rows``, (R, len(columns)), as R complete lines (one ``os.write``).

        Raises:
          ValueError: rows of another width, a non-integer assembly, or a closed writer.
        """
        fd = self._open_fd()
        data = _format_rows(rows, self.columns, self.path)
        if data:
            self._write(fd, data)

    def sync(self) -> None:
        """Force the appended lines to disk (``os.fsync``)."""
        os.fsync(self._open_fd())

    def truncate(self, n_rows: int) -> None:
        """Cut the file back to its header and its first ``n_rows`` complete rows, atomically
        (temporary file + rename); appends continue after them.

        Raises:
          ValueError: ``n_rows`` < 0, or the file holds fewer complete rows.
        """
        self._open_fd()
        n_rows = int(n_rows)
        if n_rows < 0:
            raise ValueError(f"{self.path}: truncate: n_rows = {n_rows} must be >= 0")
        lines = self.path.read_bytes().split(b"\n")
        complete = len(lines) - 2  # the header, and what follows the last newline
        if complete < n_rows:
            raise ValueError(f"{self.path}: truncate: the file holds {complete} complete "
                             f"rows, fewer than n_rows = {n_rows}")
        io.atomic_write_bytes(self.path, b"\n".join(lines[:1 + n_rows]) + b"\n")
        os.close(self._fd)
        self._fd = None
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def close(self) -> None:
        """Close the file (again: nothing)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> HistoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- snapshots ---------------------------------------------------------------------------------

def compaction_packings(record) -> list[dict]:
    """The per-assembly entries of a ``compaction.json`` record: ``{"packings": [...]}``, or
    the bare list older runs wrote."""
    if isinstance(record, dict):
        return list(record.get("packings", []))
    return list(record)


def snapshot_name(assembly: int, strain: float) -> str:
    """The file name of the snapshot of ``assembly`` at ``strain``:
    ``a{assembly:03d}_strain{strain:.5f}.npz``.

    Raises:
      ValueError: a negative assembly, or a strain that is negative or not finite.
    """
    if int(assembly) != assembly or assembly < 0:
        raise ValueError(f"snapshot_name: assembly = {assembly!r} must be an integer >= 0")
    if not (np.isfinite(strain) and strain >= 0):
        raise ValueError(f"snapshot_name: strain = {strain!r} must be finite and >= 0")
    return f"a{int(assembly):03d}_strain{float(strain):.5f}.npz"


def parse_snapshot_name(name: str | os.PathLike) -> tuple[int, float]:
    """(assembly, strain) of a snapshot file name (a path: its last component).

    Raises:
      ValueError: not a name of the form :func:`snapshot_name` writes.
    """
    base = Path(name).name
    m = SNAPSHOT_PATTERN.fullmatch(base)
    if m is not None and m.group(2).count(".") <= 1 and m.group(2) != ".":
        return int(m.group(1)), float(m.group(2))
    raise ValueError(f"parse_snapshot_name: {base!r} is not a snapshot name "
                     "(a{assembly:03d}_strain{strain:.5f}.npz)")


def snapshot_inputs(inputs) -> list[Path]:
    """The snapshot files named by command-line ``inputs``: a run folder gives its
    :func:`snapshot_files`, another folder every ``.npz`` below it (sorted), a file itself.

    Raises:
      ValueError: an input that does not exist, or no snapshot at all.
    """
    paths: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            paths.extend(snapshot_files(p) or sorted(q for q in p.rglob("*.npz") if q.is_file()))
        elif p.is_file():
            paths.append(p)
        else:
            raise ValueError(f"{item}: no such file or folder")
    if not paths:
        raise ValueError(f"no .npz snapshot found in {' '.join(map(str, inputs))}")
    return paths


def snapshot_files(run: str | os.PathLike) -> list[Path]:
    """The snapshot files of a run folder (``run/snapshots``), sorted by (assembly, strain);
    files with other names are left out ([] without the folder)."""
    keyed = []
    folder = Path(run, SNAPSHOTS)
    if not folder.is_dir():
        return []
    for path in folder.glob("*.npz"):
        try:
            keyed.append((parse_snapshot_name(path.name), path.name, path))
        except ValueError:
            continue
    return [path for _, _, path in sorted(keyed)]


# --- run metadata ------------------------------------------------------------------------------

class CheckpointError(ValueError):
    """A checkpoint that cannot be trusted: unreadable, truncated, its checksum wrong, or of
    another scene; ``path`` names the file."""

    def __init__(self, message: str, path: str | os.PathLike | None = None):
        super().__init__(message)
        self.path = None if path is None else Path(path)


def checkpoint_checksum(arrays) -> str:
    """SHA-256 (hex) over a checkpoint's arrays: names in sorted order, each with its dtype,
    shape and bytes (the entry ``checksum`` itself left out)."""
    h = hashlib.sha256()
    for name in sorted(k for k in arrays if k != "checksum"):
        a = np.ascontiguousarray(np.asarray(arrays[name]))
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(path: str | os.PathLike, arrays) -> Path:
    """Write a checkpoint (``.npz``) with its :func:`checkpoint_checksum`, keeping the one it
    replaces as :data:`CHECKPOINT_PREVIOUS` beside it: a temporary file is written and forced
    to disk, the present checkpoint renamed to the previous, the temporary file renamed to
    ``path``. A kill at any moment leaves a complete checkpoint under one of the two names.
    Returns ``path``."""
    path = Path(path)
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    arrays["checksum"] = np.asarray(checkpoint_checksum(arrays))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".npz")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # what a plain open gives, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            os.replace(path, path.parent / CHECKPOINT_PREVIOUS)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load_checkpoint(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays of a checkpoint, verified against its checksum (a checkpoint written before
    checksums were kept is read as it is).

    Raises:
      FileNotFoundError: no such file.
      CheckpointError: unreadable or truncated, or its checksum does not match (naming it).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no checkpoint")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile, EOF and format errors of a damaged file
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(e).__name__}: {e})",
                              path) from e
    if "info" not in data:
        raise CheckpointError(f"{path}: not a granjax checkpoint (no 'info')", path)
    if "checksum" in data and str(data["checksum"]) != checkpoint_checksum(data):
        raise CheckpointError(f"{path}: checksum mismatch (the file is corrupted)", path)
    return data


def load_latest_checkpoint(run: str | os.PathLike) -> tuple[Path, dict[str, np.ndarray]]:
    """The newest trustworthy checkpoint of a run folder and its verified arrays:
    :data:`CHECKPOINT`, or, when that is missing or damaged, :data:`CHECKPOINT_PREVIOUS`
    (with a warning naming the bad file).

    Raises:
      FileNotFoundError: the folder holds neither.
      CheckpointError: both are damaged (naming both).
    """
    run = Path(run)
    errors = []
    for name in (CHECKPOINT, CHECKPOINT_PREVIOUS):
        path = run / name
        if not path.exists():
            continue
        try:
            data = load_checkpoint(path)
        except CheckpointError as e:
            errors.append(str(e))
            continue
        if errors:
            warnings.warn(f"{errors[0]}; using the previous checkpoint {path}", stacklevel=2)
        return path, data
    if errors:
        raise CheckpointError("; ".join(errors) + " (no trustworthy checkpoint left)",
                              run / CHECKPOINT)
    raise FileNotFoundError(f"{run}: no {CHECKPOINT} (nor {CHECKPOINT_PREVIOUS})")


def latest_checkpoint(run: str | os.PathLike) -> Path:
    """The path of :func:`load_latest_checkpoint`."""
    return load_latest_checkpoint(run)[0]


def checkpoint_info(run: str | os.PathLike) -> dict:
    """The JSON record (``info``) of the run's :func:`latest_checkpoint`: the scene
    (``Scene.to_json`` text), seeds, friction, stiffnesses, compaction steps and step of the
    run.

    Raises:
      FileNotFoundError: no checkpoint.
      CheckpointError: no trustworthy checkpoint.
    """
    return json.loads(str(load_latest_checkpoint(run)[1]["info"]))


def _read_json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def read_run_info(run: str | os.PathLike) -> dict:
    """Assemblies, disks, increment, friction per assembly, dt and I of a run folder.

    The scene comes from ``merged.json`` (a run joined by :func:`merge`), else ``run.json``,
    else ``checkpoint.npz``; the friction per assembly from ``merged.json``, else the
    checkpoint, else the scene's for every assembly; the assemblies and the mean inertial
    number from ``history.csv``.

    Returns:
      {"assemblies": B, "disks": N, "increment", "friction": [B floats], "dt",
      "inertial_number", "scene": :class:`granjax.dem.Scene`}.

    Raises:
      ValueError: no scene in any record, or a history without rows.
      FileNotFoundError: no ``history.csv``.
    """
    from granjax.dem.scene import Scene

    run = Path(run)
    scene = friction = None
    merged = _read_json(run / MERGED)
    if merged is not None and "scene" in merged:
        scene = Scene.from_json(json.dumps(merged["scene"]))
        friction = [float(m) for m in merged["friction"]]
    if scene is None:
        record = _read_json(run / RUN_RECORD)
        if record is not None:
            scene = Scene.from_json(json.dumps(record["scene"]))
    if (scene is None or friction is None) and (run / CHECKPOINT).exists():
        info = checkpoint_info(run)
        scene = Scene.from_json(info["scene"]) if scene is None else scene
        friction = [float(m) for m in info["friction"]]
    hist = read_history(run / HISTORY, ("assembly", "strain", "inertial_number"))
    if hist.shape[0] == 0:
        raise ValueError(f"{run / HISTORY}: the history has no rows")
    if scene is None:
        raise ValueError(f"{run}: no {MERGED}, {RUN_RECORD} or {CHECKPOINT} (cannot read the "
                         "scene)")
    inertial = []
    for a in np.unique(hist[:, 0]):
        rows = hist[hist[:, 0] == a]
        strain = np.round(rows[:, 1], 9)
        inertial.append(rows[np.flatnonzero(strain == strain.min())[-1], 2])
    b = len(inertial)
    return {"assemblies": b, "disks": scene.n_disks, "increment": scene.increment,
            "friction": friction or [scene.friction] * b, "dt": scene.dt(),
            "inertial_number": float(np.mean(inertial)), "scene": scene}


# --- the folder's writer: its lock, its temporary files, a full disk ---------------------------

class RunLockedError(RuntimeError):
    """The run folder is held by a live run (``holder``: its pid and host, as it wrote
    them)."""

    def __init__(self, message: str, holder: dict | None = None):
        super().__init__(message)
        self.holder = holder or {}


class RunLock:
    """The exclusive hold of one process on a run folder: ``folder/run.lock``, locked with
    ``fcntl.flock`` and holding ``{"pid", "host"}`` of its holder.

    The operating system releases the lock when its holder exits or is killed, so the file a
    dead run leaves (a stale lock) blocks nothing; it stays as the mark of a run folder.
    Acquiring also removes the temporary files (``.NAME.*.tmp`` / ``.npz``) of atomic
    writes a killed run left in the folder and in ``snapshots/``. Use :func:`hold`.

    Raises (``acquire``):
      RunLockedError: another live process holds the folder (naming its pid and host).
    """

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self.path = self.folder / LOCK
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        import fcntl

        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
            except ValueError:
                holder = {}
            os.close(fd)
            raise RunLockedError(
                f"{self.folder}: the folder is held by a live run (pid "
                f"{holder.get('pid', '?')} on host {holder.get('host', '?')}, lock file "
                f"{self.path}); wait for it to end, or choose another folder", holder) from None
        except OSError as e:  # a file system without flock: no hold, said aloud
            warnings.warn(f"{self.path}: cannot lock the run folder ({e}); two runs into it "
                          "would not be refused", stacklevel=3)
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode(),
                  0)
        self._fd = fd
        remove_temporaries(self.folder)
        return self

    def release(self) -> None:
        """Let go of the folder (the file stays; again: nothing)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


_HELD: dict[Path, list] = {}


@contextlib.contextmanager
def hold(folder: str | os.PathLike) -> Iterator[RunLock]:
    """Hold ``folder`` (:class:`RunLock`) for the ``with`` block; nested holds of one folder
    by one process share the lock.

    Raises:
      RunLockedError: another live process holds it.
    """
    key = Path(folder).resolve()
    entry = _HELD.get(key)
    if entry is None:
        entry = _HELD[key] = [RunLock(folder).acquire(), 0]
    entry[1] += 1
    try:
        yield entry[0]
    finally:
        entry[1] -= 1
        if entry[1] == 0:
            del _HELD[key]
            entry[0].release()


_TEMPORARY = re.compile(r"\..+\.[A-Za-z0-9_]+\.(tmp|npz)$")


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files of atomic writes (``.NAME.XXXX.tmp`` / ``.npz``, never
    renamed: their writer was killed) from ``folder`` and ``folder/snapshots``; returns
    them. Call only while holding the folder."""
    removed = []
    for where in (Path(folder), Path(folder, SNAPSHOTS)):
        if not where.is_dir():
            continue
        for path in where.iterdir():
            if _TEMPORARY.fullmatch(path.name) and path.is_file():
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed


#: The errors of a full device (or quota).
DISK_FULL = frozenset({errno.ENOSPC, errno.EDQUOT})


class DiskFullError(OSError):
    """A run stopped because its folder's device is full; what it wrote before (the last
    good checkpoint among it) is intact."""


@contextlib.contextmanager
def stop_when_full(folder: str | os.PathLike, what: str) -> Iterator[None]:
    """Turn a full disk (ENOSPC, EDQUOT) while writing ``what`` into the run ``folder`` into
    :class:`DiskFullError` with a message naming the folder and the checkpoint to resume
    from."""
    try:
        yield
    except OSError as e:
        if e.errno not in DISK_FULL or isinstance(e, DiskFullError):
            raise
        folder = Path(folder)
        last = [folder / n for n in (CHECKPOINT, CHECKPOINT_PREVIOUS) if (folder / n).exists()]
        kept = (f"its last good checkpoint {last[0]} is intact: free space, then resume "
                "(--resume)" if last else "no checkpoint was written yet")
        raise DiskFullError(e.errno, f"{folder}: no space left on the device while writing "
                            f"{what} ({e.strerror}); the run stopped, {kept}",
                            e.filename) from e


# --- merged runs -------------------------------------------------------------------------------

def merge(parts: Sequence[str | os.PathLike], dest: str | os.PathLike, *,
          assemblies: Sequence[int] | None = None, record: dict | None = None) -> Path:
    """Join run folders into one run folder: histories concatenated and snapshots hard-linked
    (copied where links fail), assemblies renumbered in order.

    Part k's assembly a becomes a + assemblies[0] + ... + assemblies[k - 1]. ``dest/snapshots``
    is rebuilt from scratch; ``dest/history.csv`` is written atomically, then
    ``dest/merged.json`` (when ``record`` is given), which marks the merge as finished.

    Args:
      parts: run folders (``history.csv``, ``snapshots/``), in assembly order.
      dest: the merged folder (created).
      assemblies: assemblies of each part (default: 1 + the largest assembly in its history).
      record: written as ``dest/merged.json`` after ``{"parts": P, "assemblies": B}``; with
        ``"scene"`` (``Scene.to_json`` as a dict) and ``"friction"`` (B floats) it is what
        :func:`read_run_info` reads.

    Returns:
      ``dest``.

    Raises:
      ValueError: no parts, ``assemblies`` of another length, or an assembly of a part (in
        its history or its snapshots) outside 0 .. assemblies[k] - 1.
    """
    parts = [Path(q) for q in parts]
    dest = Path(dest)
    if not parts:
        raise ValueError("merge: parts is empty")
    a_col = column("assembly")
    histories = [read_history(q / HISTORY) for q in parts]
    if assemblies is None:
        assemblies = [int(h[:, a_col].max()) + 1 if h.size else 0 for h in histories]
    assemblies = [int(n) for n in assemblies]
    if len(assemblies) != len(parts):
        raise ValueError(f"merge: assemblies has {len(assemblies)} entries for {len(parts)} "
                         "parts")
    snaps = dest / SNAPSHOTS
    if snaps.exists():
        shutil.rmtree(snaps)
    snaps.mkdir(parents=True)
    offset = 0
    for q, h, size in zip(parts, histories, assemblies, strict=True):
        if h.size and (h[:, a_col].min() < 0 or h[:, a_col].max() >= size):
            raise ValueError(f"merge: {q / HISTORY} has assemblies outside 0..{size - 1}")
        h[:, a_col] += offset
        for f in snapshot_files(q):
            a, s = parse_snapshot_name(f.name)
            if a >= size:
                raise ValueError(f"merge: {f} is outside the part's assemblies 0..{size - 1}")
            target = snaps / snapshot_name(a + offset, s)
            try:
                os.link(f, target)
            except OSError:
                shutil.copy2(f, target)
        offset += size
    write_history(dest / HISTORY, np.concatenate(histories))
    if record is not None:
        io.atomic_write_json(dest / MERGED, {"parts": len(parts), "assemblies": offset,
                                             **record})
    return dest
