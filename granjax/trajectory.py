"""Trajectories: granjax snapshots appended as frames to one GSD file per assembly.

Why GSD (HOOMD-blue's format, through its ``gsd`` package): OVITO reads it natively (cell,
positions, diameters, velocities, types, and ``log/particles/*`` as particle properties); the
``gsd`` package is small, well kept and versioned with HOOMD; a file is a sequence of frames
that are appended one at a time (a frame is committed whole or not at all, so a run stopped
mid-write leaves the frames before it readable); and its ``log/`` chunks hold arbitrary
per-frame arrays of any dtype, so a frame carries *everything* a granjax snapshot carries,
exactly (float64 and int64), beside the float32 view that other tools read.

The layout of one frame (``H = [[Lx, t], [0, Ly]]`` the granjax cell matrix, columns the cell
vectors; ``x`` the granjax positions; ``s = H^-1 x`` their fractional coordinates):

================================== ============ =================================================
chunk                              shape, dtype meaning
================================== ============ =================================================
``configuration/step``             (1,) uint64  the snapshot's step
``configuration/dimensions``       (1,) uint8   2
``configuration/box``              (6,) float32 [Lx, Ly, 1, xy = t / Ly, 0, 0]
``particles/N``                    (1,) uint32  N
``particles/position``             (N, 3) f32   x - H (1/2, 1/2) wrapped into the centred box
                                                [-L/2, L/2) (GSD's convention), z = 0
``particles/image``                (N, 3) int32 the wraps: floor(s), z = 0
``particles/diameter``             (N,) f32     2 r
``particles/velocity``             (N, 3) f32   velocities, z = 0 (when given)
``particles/typeid``               (N,) uint32  types T1, T2, ... by radius
                                                (:func:`granjax.io.particle_types`)
``log/particles/spin``             (N,) f64     angular velocity about z, rad per time unit
                                                (when given; OVITO shows it as the property
                                                ``spin``). ``particles/angmom`` is not used: it is
                                                the quaternion-conjugate momentum, not ω.
``log/granjax/box``                (2, 2) f64   H, exact
``log/granjax/positions``          (N, 2) f64   x, exact
``log/granjax/radii``              (N,) f64     r, exact
``log/granjax/velocities``         (N, 2) f64   exact (when given)
``log/granjax/contacts``           (C, 2) int64 the snapshot's contacts i < j
``log/granjax/shifts``             (C, 2) int64 image offsets (branch i->j = x[j] + H shift - x[i])
``log/granjax/normal_force``       (C,) f64     >= 0
``log/granjax/tangential_force``   (C,) f64     signed, along t = (-n_y, n_x)
``log/granjax/rolling_moment``     (C,) f64     rolling moment on i (when the snapshot has one)
``log/granjax/stress``             (2, 2) f64   σ (when given, or the meta's ``stress``)
``log/granjax/strain``             (1,) f64     the strain (when given, or the meta's ``strain``)
``log/granjax/meta``               (B,) uint8   the snapshot's JSON metadata, UTF-8 bytes
================================== ============ =================================================

Only the exact ``log/granjax/*`` chunks are read back: :func:`frame_snapshot` gives the dict
that ``numpy.load`` gives for the ``.npz`` that :func:`granjax.io.write_snapshot` writes from
the same snapshot (same keys, dtypes and values), so ``granjax analyze`` and ``granjax export``
read trajectories as they read snapshots (:func:`snapshot_sources`).

``gsd`` is an optional dependency (the ``trajectory`` extra); it is imported when a trajectory
is written or read, never by ``import granjax``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granjax import io
from granjax.io import SNAPSHOT_FORMAT_VERSION
from granjax.io._snapshot import snapshot_arrays

#: The prefix of granjax's exact record in a frame's log chunks.
LOG = "granjax/"
#: The per-particle log quantity (``log/particles/spin``) of the spins.
SPIN = "particles/spin"
#: The folder of a run that holds its trajectories (``trajectory/a000.gsd``, ...).
FOLDER = "trajectory"
SUFFIX = ".gsd"

_ARRAY_KEYS = ("box", "positions", "radii", "contacts", "shifts", "normal_force",
               "tangential_force")
_REQUIRED_LOG = frozenset(LOG + key for key in _ARRAY_KEYS + ("meta",))


def _gsd():
    """The ``gsd.hoomd`` and ``gsd.fl`` modules, or an ImportError naming the extra."""
    try:
        import gsd.fl
        import gsd.hoomd
    except ImportError as exc:
        raise ImportError(
            "granjax.trajectory needs the 'gsd' package (HOOMD's GSD format): install it with "
            "pip install 'granjax[trajectory]' (or pip install gsd)"
        ) from exc
    return gsd.hoomd, gsd.fl


def trajectory_name(assembly: int) -> str:
    """The file name of assembly ``assembly``'s trajectory in a run's :data:`FOLDER`:
    ``a{assembly:03d}.gsd`` (the stem of the snapshots' names).

    Raises:
      ValueError: a negative or non-integer assembly.
    """
    if int(assembly) != assembly or assembly < 0:
        raise ValueError(f"trajectory_name: assembly = {assembly!r} must be an integer >= 0")
    return f"a{int(assembly):03d}{SUFFIX}"


# --- the snapshot in its .npz form -------------------------------------------------------------


def _normalise(snapshot: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The snapshot as :func:`granjax.io.write_snapshot` stores it (float64, int64, ``meta`` a
    0-d str array), checked as it checks."""
    for key in ("contacts", "shifts"):  # pairs, before they are reshaped to (C, 2)
        shape = np.shape(snapshot[key])
        if int(np.prod(shape)) % 2:
            raise ValueError(f"TrajectoryWriter.append: {key} has shape {shape}, "
                             "expected (C, 2)")
    arrays = snapshot_arrays(
        snapshot["box"], snapshot["positions"], snapshot["radii"], snapshot["contacts"],
        snapshot["shifts"], snapshot["normal_force"], snapshot["tangential_force"],
        snapshot.get("velocities"), caller="TrajectoryWriter.append",
        rolling_moment=snapshot.get("rolling_moment"))
    meta = snapshot.get("meta", {})
    if isinstance(meta, np.ndarray):
        meta = meta.item()
    if isinstance(meta, bytes):
        meta = meta.decode()
    arrays["meta"] = np.asarray(meta if isinstance(meta, str) else json.dumps(dict(meta)))
    return arrays


# --- writing -------------------------------------------------------------------------------


def _centred(box: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """(GSD box (6,) float32, positions (N, 3) float32 in the centred box, images (N, 3)
    int32) of granjax's cell ``box`` (2, 2) and ``positions`` (N, 2).

    The float32 positions are nudged by one ulp where rounding put them on the box's upper
    face, so every one lies in [-L/2, L/2) as read in the float32 box."""
    lx, t, ly = box[0, 0], box[0, 1], box[1, 1]
    gbox = np.array([lx, ly, 1.0, t / ly, 0.0, 0.0], np.float32)
    frac = positions @ np.linalg.inv(box).T  # s = H^-1 x
    image = np.floor(frac)
    centred = (frac - image - 0.5) @ box.T
    pos = np.zeros((positions.shape[0], 3), np.float32)
    pos[:, :2] = centred
    glx, gly, gxy = (float(v) for v in gbox[[0, 1, 3]])
    for axis in (1, 0):  # y first: the x fraction depends on y
        for _ in range(8):
            col = pos[:, axis].astype(np.float64)
            if axis == 1:
                f = col / gly
            else:
                f = (col - gxy * pos[:, 1].astype(np.float64)) / glx
            hi, lo = f >= 0.5, f < -0.5
            if not (hi.any() or lo.any()):
                break
            pos[hi, axis] = np.nextafter(pos[hi, axis], np.float32(-np.inf))
            pos[lo, axis] = np.nextafter(pos[lo, axis], np.float32(np.inf))
    images = np.zeros((positions.shape[0], 3), np.int32)
    images[:, :2] = image.astype(np.int32)
    return gbox, pos, images


def _optional(value, meta: Mapping, key: str):
    return meta.get(key) if value is None else value


class TrajectoryWriter:
    """Appends snapshots as frames to one GSD file (see the module's table for a frame).

    Args:
      path: the ``.gsd`` file (its folder is made), e.g. ``RUN/trajectory/a000.gsd``
        (:func:`trajectory_name`).
      resume_step: ``None``: start a new file (an existing one is replaced). An int >= 0:
        resume a run from its checkpoint at this step: the existing file keeps its frames
        with step <= ``resume_step`` (the frames after are dropped, rewritten into a
        temporary file renamed over the old one) and new frames are appended after them;
        without a file, a new one is started.

    Every :meth:`append` is flushed to the file before it returns, so a checkpoint taken after
    it finds the frame on disk. Every frame carries the optional quantities of the first
    (spins, velocities, stress, strain: all or none of each), since GSD readers take a
    quantity that a frame lacks from frame 0. Use as a context manager or call :meth:`close`.

    Raises:
      ValueError: ``resume_step`` negative; a file to resume that is not a GSD file of the
        hoomd schema.
      ImportError: the ``gsd`` package is missing (the ``trajectory`` extra).
    """

    def __init__(self, path: str | os.PathLike, *, resume_step: int | None = None):
        hoomd, fl = _gsd()
        self.path = Path(path)
        if resume_step is not None and (int(resume_step) != resume_step or resume_step < 0):
            raise ValueError(
                f"TrajectoryWriter: resume_step = {resume_step!r} must be an integer >= 0 or None")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        steps: list[int] = []
        if resume_step is not None and self.path.exists():
            steps = _truncate(self.path, int(resume_step))
        else:
            from granjax import __version__
            with fl.open(str(self.path), "w", application=f"granjax {__version__}",
                         schema="hoomd", schema_version=[1, 4]):
                pass
        self._file = hoomd.open(str(self.path), "r+")
        self._last_step = steps[-1] if steps else None
        self._frames = len(steps)
        #: the optional quantities (log chunk names) of frame 0, which every frame must carry
        self._optional: frozenset[str] | None = None
        if steps:
            names = self._file.file.find_matching_chunk_names("log/")
            self._optional = frozenset(
                name[4:] for name in names if self._file.file.chunk_exists(frame=0, name=name)
            ) - _REQUIRED_LOG

    def __len__(self) -> int:
        """The number of frames in the file."""
        return self._frames

    @property
    def last_step(self) -> int | None:
        """The step of the last frame (``None`` for an empty file)."""
        return self._last_step

    def append(self, snapshot: Mapping[str, Any] | None = None, *, spins: Any = None,
               step: int | None = None, strain: float | None = None, stress: Any = None,
               **fields: Any) -> int:
        """Append one frame.

        Args:
          snapshot: a snapshot dict (the keys of :data:`granjax.io.SNAPSHOT_KEYS`, optionally
            ``velocities``; ``meta`` a mapping or its JSON string), as
            :func:`granjax.dem.biaxial.snapshot` returns it; or ``None`` with the same keys
            given as keyword ``fields`` (which also override the dict's entries):
            box (2, 2) float, H = [[Lx, t], [0, Ly]] (upper triangular, Lx, Ly > 0);
            positions (N, 2) float, Cartesian; radii (N,) float; contacts (C, 2) int;
            shifts (C, 2) int; normal_force (C,) float; tangential_force (C,) float;
            velocities (N, 2) float or absent; meta mapping or JSON str.
          spins: (N,) float, angular velocities about z (rad per time unit), or ``None``.
          step: the frame's step (default ``meta["step"]``); must exceed the last frame's.
          strain: the strain (default ``meta["strain"]``, else not recorded).
          stress: (2, 2) float, the stress tensor (default ``meta["stress"]``, else not
            recorded).

        Returns:
          The frame's index in the file.

        Raises:
          ValueError: a missing or unknown key, a shape that does not match, a cell that is
            not upper triangular with positive diagonal, no step, a step not after the last
            frame's, non-finite positions.
        """
        hoomd, _ = _gsd()
        source = dict(snapshot or {})
        source.update(fields)
        unknown = set(source) - set(io.SNAPSHOT_KEYS) - {"velocities", "rolling_moment"}
        if unknown:
            raise ValueError(f"TrajectoryWriter.append: unknown keys {sorted(unknown)} (expected "
                             f"{list(io.SNAPSHOT_KEYS)} and optionally 'velocities', "
                             "'rolling_moment')")
        missing = [k for k in _ARRAY_KEYS if k not in source]
        if missing:
            raise ValueError(f"TrajectoryWriter.append: missing keys {missing}")
        arrays = _normalise(source)
        try:
            meta = io.snapshot_meta(arrays)
        except ValueError as exc:
            raise ValueError(f"TrajectoryWriter.append: meta is not valid JSON ({exc})") from None
        box, pos = arrays["box"], arrays["positions"]
        n = pos.shape[0]
        if box[1, 0] != 0 or not (box[0, 0] > 0 and box[1, 1] > 0):
            raise ValueError(
                f"TrajectoryWriter.append: box = {box.tolist()} must be upper triangular "
                "[[Lx, t], [0, Ly]] with Lx, Ly > 0 (GSD's cell)")
        if not np.all(np.isfinite(pos)):
            raise ValueError("TrajectoryWriter.append: positions has non-finite values")
        step = _optional(step, meta, "step")
        if step is None or int(step) != step or step < 0:
            raise ValueError(f"TrajectoryWriter.append: step = {step!r} must be an integer >= 0 "
                             "(given, or the meta's 'step')")
        step = int(step)
        if self._last_step is not None and step <= self._last_step:
            raise ValueError(f"TrajectoryWriter.append: step = {step} must exceed the last "
                             f"frame's step {self._last_step} ({self.path})")
        strain = _optional(strain, meta, "strain")
        stress = _optional(stress, meta, "stress")
        log: dict[str, np.ndarray] = {}
        if spins is not None:
            spins = np.ascontiguousarray(spins, dtype=np.float64)
            if spins.shape != (n,):
                raise ValueError(f"TrajectoryWriter.append: spins has shape {spins.shape}, "
                                 f"expected ({n},)")
            log[SPIN] = spins
        for key, value in arrays.items():
            if key != "meta":
                log[LOG + key] = np.ascontiguousarray(value)
        if stress is not None:
            stress = np.ascontiguousarray(stress, dtype=np.float64)
            if stress.shape != (2, 2):
                raise ValueError(f"TrajectoryWriter.append: stress has shape {stress.shape}, "
                                 "expected (2, 2)")
            log[LOG + "stress"] = stress
        if strain is not None:
            log[LOG + "strain"] = np.array([float(strain)], np.float64)
        log[LOG + "meta"] = np.frombuffer(str(arrays["meta"]).encode("utf-8"), np.uint8).copy()

        optional = frozenset(log) - _REQUIRED_LOG
        if self._optional is not None and optional != self._optional:
            which = sorted(optional ^ self._optional)[0]
            how = "missing from" if which in self._optional else "new in"
            raise ValueError(
                f"TrajectoryWriter.append: {which} is {how} this frame, unlike frame 0 of "
                f"{self.path}: every frame of a trajectory "
                "carries the same quantities (spins, velocities, stress, strain), as GSD readers "
                "take a quantity a frame lacks from frame 0")
        gbox, gpos, images = _centred(box, pos)
        frame = hoomd.Frame()
        frame.configuration.step = step
        frame.configuration.dimensions = 2
        frame.configuration.box = gbox
        frame.particles.N = n
        types = io.particle_types(arrays["radii"])
        frame.particles.types = [f"T{k}" for k in range(1, int(types.max(initial=1)) + 1)]
        frame.particles.typeid = (types - 1).astype(np.uint32)
        frame.particles.position = gpos
        frame.particles.image = images
        frame.particles.diameter = (2.0 * arrays["radii"]).astype(np.float32)
        if "velocities" in arrays:
            vel = np.zeros((n, 3), np.float32)
            vel[:, :2] = arrays["velocities"]
            frame.particles.velocity = vel
        frame.log = log
        self._file.append(frame)
        self._file.flush()
        self._last_step = step
        self._frames += 1
        self._optional = optional
        return self._frames - 1

    def flush(self) -> None:
        """Write buffered data to the file (each :meth:`append` already does)."""
        self._file.flush()

    def close(self) -> None:
        """Close the file (again: nothing)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _open_error(path: Path, exc: BaseException) -> ValueError:
    return ValueError(f"{path}: cannot read as a GSD trajectory ({exc})")


def _frame_steps(f) -> list[int]:
    """The ``configuration/step`` of every frame of an open ``gsd.fl`` file (a frame without
    the chunk has frame 0's, else 0: the hoomd schema's defaults)."""
    steps, default = [], 0
    for k in range(f.nframes):
        if f.chunk_exists(frame=k, name="configuration/step"):
            value = int(f.read_chunk(frame=k, name="configuration/step")[0])
            if k == 0:
                default = value
        else:
            value = default
        steps.append(value)
    return steps


def _truncate(path: Path, step: int) -> list[int]:
    """Keep the frames of ``path`` up to the first with step > ``step``; returns their steps.

    The kept frames are copied chunk by chunk (bytes unchanged) into a temporary file beside
    ``path``, which is then renamed over it; nothing is rewritten when every frame is kept."""
    _, fl = _gsd()
    try:
        src = fl.open(str(path), "r")
    except (OSError, RuntimeError, ValueError) as exc:
        raise _open_error(path, exc) from exc
    with src:
        if src.schema != "hoomd":
            raise ValueError(f"{path}: a GSD file of schema {src.schema!r}, expected 'hoomd'")
        steps = _frame_steps(src)
        keep = next((k for k, s in enumerate(steps) if s > step), len(steps))
        if keep == len(steps):
            return steps
        tmp = path.with_name(f".{path.name}.truncate")
        names = src.find_matching_chunk_names("")
        try:
            with fl.open(str(tmp), "w", application=src.application, schema=src.schema,
                         schema_version=list(src.schema_version)) as dst:
                for k in range(keep):
                    for name in names:
                        if src.chunk_exists(frame=k, name=name):
                            dst.write_chunk(name, src.read_chunk(frame=k, name=name))
                    dst.end_frame()
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
    return steps[:keep]


# --- reading -------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrajectoryFrame:
    """One frame of a trajectory, read back exactly.

    Attributes:
      index: the frame's index in the file.
      name: ``{file stem}_strain{strain:.5f}`` like a snapshot's name (``a000_strain0.10000``);
        ``_step{step}`` is added where two frames of the file would share a name (a strain
        revisited by cyclic loading), and ``{stem}_step{step}`` is used without a strain.
      step: the step.
      strain: the strain, or ``None`` where none was recorded.
      snapshot: the snapshot dict, as ``numpy.load`` gives it from the ``.npz`` of
        :func:`granjax.io.write_snapshot`: box (2, 2) f8, positions (N, 2) f8, radii (N,) f8,
        contacts (C, 2) i8, shifts (C, 2) i8, normal_force (C,) f8, tangential_force (C,) f8,
        velocities (N, 2) f8 (where recorded), meta () str (JSON).
      spins: (N,) float64, angular velocities, or ``None``.
      stress: (2, 2) float64, or ``None``.
    """

    index: int
    name: str
    step: int
    strain: float | None
    snapshot: dict[str, np.ndarray]
    spins: np.ndarray | None
    stress: np.ndarray | None


def _open_read(path: Path):
    hoomd, _ = _gsd()
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        return hoomd.open(str(path), "r")
    except (OSError, RuntimeError, ValueError) as exc:
        raise _open_error(path, exc) from exc


def _convert(path: Path, index: int, frame) -> tuple[int, float | None, dict, Any, Any]:
    """(step, strain, snapshot dict, spins, stress) of one ``gsd.hoomd`` frame."""
    log = frame.log
    missing = [k for k in _ARRAY_KEYS + ("meta",) if LOG + k not in log]
    if missing:
        raise ValueError(f"{path}: frame {index} has no log/{LOG}{missing[0]}: not a trajectory "
                         "written by granjax.trajectory")

    def exact(key, dtype, shape):
        return np.array(log[LOG + key], dtype=dtype).reshape(shape)

    pos = exact("positions", np.float64, (-1, 2))
    contacts = exact("contacts", np.int64, (-1, 2))
    snap = {
        "box": exact("box", np.float64, (2, 2)),
        "positions": pos,
        "radii": exact("radii", np.float64, (-1,)),
        "contacts": contacts,
        "shifts": exact("shifts", np.int64, (-1, 2)),
        "normal_force": exact("normal_force", np.float64, (-1,)),
        "tangential_force": exact("tangential_force", np.float64, (-1,)),
    }
    if LOG + "velocities" in log:
        snap["velocities"] = exact("velocities", np.float64, (-1, 2))
    if LOG + "rolling_moment" in log:
        snap["rolling_moment"] = exact("rolling_moment", np.float64, (-1,))
    raw = log[LOG + "meta"]
    text = raw if isinstance(raw, str) else np.asarray(raw, np.uint8).tobytes().decode("utf-8")
    snap["meta"] = np.asarray(text)
    # the snapshot format's version, as granjax.io.write_snapshot stores it
    snap["format_version"] = np.asarray(SNAPSHOT_FORMAT_VERSION, np.int64)
    strain = float(log[LOG + "strain"][0]) if LOG + "strain" in log else None
    spins = np.array(log[SPIN], np.float64).reshape(-1) if SPIN in log else None
    stress = exact("stress", np.float64, (2, 2)) if LOG + "stress" in log else None
    return int(frame.configuration.step), strain, snap, spins, stress


def _names(stem: str, steps: list[int], strains: list[float | None]) -> list[str]:
    base = [f"{stem}_step{s}" if e is None else f"{stem}_strain{e:.5f}"
            for s, e in zip(steps, strains, strict=True)]
    counts: dict[str, int] = {}
    for b in base:
        counts[b] = counts.get(b, 0) + 1
    return [b if counts[b] == 1 or b.endswith(f"_step{s}") else f"{b}_step{s}"
            for b, s in zip(base, steps, strict=True)]


def read_trajectory(path: str | os.PathLike) -> list[TrajectoryFrame]:
    """Every frame of a trajectory, in file order.

    Args:
      path: a ``.gsd`` file written by :class:`TrajectoryWriter`.

    Returns:
      One :class:`TrajectoryFrame` per frame.

    Raises:
      ValueError: a missing or unreadable file, or a frame without granjax's record.
      ImportError: the ``gsd`` package is missing.
    """
    path = Path(path)
    with _open_read(path) as traj:
        rows = [(k, *_convert(path, k, frame)) for k, frame in enumerate(traj)]
    names = _names(path.stem, [r[1] for r in rows], [r[2] for r in rows])
    return [TrajectoryFrame(k, name, step, strain, snap, spins, stress)
            for (k, step, strain, snap, spins, stress), name in zip(rows, names, strict=True)]


def frame_snapshot(path: str | os.PathLike, index: int) -> dict[str, np.ndarray]:
    """The snapshot dict of frame ``index`` (negative counts from the end) of a trajectory:
    what ``numpy.load`` gives from the ``.npz`` that :func:`granjax.io.write_snapshot` writes
    from the appended snapshot (see :attr:`TrajectoryFrame.snapshot`).

    Raises:
      ValueError: a missing or unreadable file, ``index`` out of range, or a frame without
        granjax's record.
    """
    path = Path(path)
    with _open_read(path) as traj:
        count = len(traj)
        if int(index) != index or not -count <= index < count:
            raise ValueError(f"frame_snapshot: index = {index!r} out of range for {count} "
                             f"frame(s) in {path}")
        k = int(index) % count
        return _convert(path, k, traj[k])[2]


def frame_count(path: str | os.PathLike) -> int:
    """The number of frames of a trajectory.

    Raises:
      ValueError: a missing or unreadable file.
    """
    with _open_read(Path(path)) as traj:
        return len(traj)


# --- command-line inputs -------------------------------------------------------------------


def trajectory_files(item: str | os.PathLike) -> list[Path]:
    """The trajectories one command-line input names: a ``.gsd`` file itself; for a folder
    without snapshots (``snapshots/*.npz`` of a run folder), its ``trajectory/*.gsd``, else
    its own ``*.gsd`` (sorted); [] otherwise (a run folder with snapshots gives its
    snapshots, as before trajectories existed)."""
    from granjax import runs

    p = Path(item)
    if p.is_file():
        return [p] if p.suffix == SUFFIX else []
    if not p.is_dir() or runs.snapshot_files(p):
        return []
    found = sorted(q for q in (p / FOLDER).glob(f"*{SUFFIX}") if q.is_file())
    return found or sorted(q for q in p.glob(f"*{SUFFIX}") if q.is_file())


def snapshot_sources(inputs) -> list[tuple[str, str | None, Path | dict]]:
    """The snapshots that command-line ``inputs`` name, each as (name, label, source):
    for ``.npz`` snapshots (:func:`granjax.runs.snapshot_inputs`) the file's stem, ``None``
    and the path; for every frame of the trajectories of :func:`trajectory_files` the frame's
    name, ``"FILE[INDEX]"`` and its snapshot dict. ``granjax.topology.read_snapshot(source,
    name=label)`` reads either.

    Raises:
      ValueError: an input that does not exist, an unreadable trajectory, or no snapshot at all.
      ImportError: a trajectory to read without the ``gsd`` package.
    """
    from granjax import runs

    items: list[tuple[str, str | None, Path | dict]] = []
    for item in inputs:
        gsd_files = trajectory_files(item)
        if gsd_files:
            for g in gsd_files:
                items.extend((fr.name, f"{g}[{fr.index}]", fr.snapshot)
                             for fr in read_trajectory(g))
            continue
        try:
            paths = runs.snapshot_inputs([item])
        except ValueError:
            if Path(item).exists():  # a folder without snapshots: judged with the others
                continue
            raise
        items.extend((p.stem, None, p) for p in paths)
    if not items:
        raise ValueError(f"no .npz snapshot found in {' '.join(map(str, inputs))} "
                         "(and no .gsd trajectory)")
    return items


__all__ = [
    "FOLDER",
    "TrajectoryFrame",
    "TrajectoryWriter",
    "frame_count",
    "frame_snapshot",
    "read_trajectory",
    "snapshot_sources",
    "trajectory_files",
    "trajectory_name",
]
