"""What a run records, kept apart from the loop that runs it (diffrax's ``SaveAt`` and
progress meter beside its solver).

A recorder is an object with four methods, all optional (:class:`Recorder`):

- ``events(run)``: the loop steps at which a chunk must end for it (records, snapshots);
- ``open(run, state, summary)``: before the first chunk (``run.resume`` says whether the run
  continues from a checkpoint: a writer then cuts what was written after it);
- ``chunk(run, k, state, summary)``: after every chunk, at loop step ``k``; a true return
  value stops the run there;
- ``close(run, k, state)``: after the last chunk (also when the run stops on an error).

They are called in the order of the list :func:`granjax.dem.run` is given (a
:class:`Checkpoints` after the recorders whose files it counts). ``run`` is the
:class:`granjax.dem.loop.Run` (scene, stage, assemblies, params, per-assembly increments and
final steps, inertial numbers, the output folder), ``summary`` the chunk's
:class:`granjax.dem.ChunkSummary` (host arrays). Each assembly's own step is
``summary.step``; an assembly that reached its final step is frozen there.

The recorders here: :class:`History` (``history.csv`` rows every Δstrain), :class:`Snapshots`
(the snapshot format at strains), :class:`Checkpoints` (by wall time, at snapshots and at the
end), :class:`Progress` (a tqdm bar), :class:`Trajectory` (frames every Δstrain, one GSD
file per assembly) and :class:`Callback` (any user callable).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence

import jax
import numpy as np

from granjax import io, runs

#: The state fields a snapshot reads (host copies, :func:`host_state`).
SNAPSHOT_FIELDS = ("position", "velocity", "box", "stress", "step", "porosity",
                   "normal_force", "tangential_force", "tilt", "spin", "rolling_moment")


class Recorder:
    """The recorder protocol (every method optional; this base does nothing)."""

    def events(self, run) -> Sequence[int]:
        return ()

    def open(self, run, state, summary) -> None:
        return None

    def chunk(self, run, k: int, state, summary) -> bool | None:
        return None

    def close(self, run, k: int, state) -> None:
        return None


def host_state(state, fields: Sequence[str] = SNAPSHOT_FIELDS) -> dict:
    """Host (numpy) copies of ``fields`` of a batched state and its pair list ``idx``, in
    one device-to-host transfer (a field the state does not hold, as ``rolling_moment``
    without a rolling part, is left out)."""
    return jax.device_get({"idx": state.neighbors.idx,
                           **{f: getattr(state, f) for f in fields
                              if getattr(state, f) is not None}})


def history_rows(run, summary, assemblies=None) -> np.ndarray:
    """(len(assemblies), 13) rows of ``history.csv`` (columns
    :data:`granjax.runs.HISTORY_COLUMNS`) from a chunk's host summary, for ``assemblies``
    (default all, in order)."""
    stress = np.asarray(summary.stress, np.float64)
    b = stress.shape[0]
    sel = np.arange(b) if assemblies is None else np.asarray(assemblies, np.int64)
    stress = stress[sel]
    step = np.asarray(summary.step)[sel]
    inc = run.increments[sel]
    s11, s22, s12 = stress[:, 0, 0], stress[:, 1, 1], 0.5 * (stress[:, 0, 1] + stress[:, 1, 0])
    total = s11 + s22
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(total != 0, (s11 - s22) / np.where(total != 0, total, 1.0), 0.0)
        tau = np.where(total != 0, 2 * s12 / np.where(total != 0, total, 1.0), 0.0)
    box = np.asarray(summary.box, np.float64)[sel]
    box0 = np.asarray(summary.box0, np.float64)[sel]
    strain = run.stage.strain_at(step, inc)
    if run.stage.tilted:
        tilt = np.asarray(summary.tilt, np.float64)[sel]
        tilt0 = np.asarray(summary.tilt0, np.float64)[sel]
        flips = np.asarray(summary.flips, np.float64)[sel]
        shear = (tilt + flips * box0[:, 0] - tilt0) / box0[:, 1]
        if run.stage.name == "simple_shear":
            shear = strain
    else:
        shear = box[:, 1] / box0[:, 1] - box[:, 0] / box0[:, 0]
    n = run.scene.n_disks
    values = {"assembly": sel, "strain": strain,
              "s11": s11, "s22": s22, "p": 0.5 * total, "q_over_p": ratio,
              "porosity": np.asarray(summary.porosity, np.float64)[sel],
              "contacts_per_disk": 2 * np.asarray(summary.contacts)[sel] / n,
              "inertial_number": run.inertial[sel], "s12": s12, "shear_strain": shear,
              "tau_over_p": tau, "path_strain": run.stage.path_at(step, inc)}
    return np.stack([np.asarray(values[c], np.float64) for c in runs.HISTORY_COLUMNS], axis=1)


class History(Recorder):
    """Rows of ``history.csv`` every ``every_strain`` of path strain (or ``every_steps``),
    and at each assembly's final step; kept in ``rows`` and appended to ``out/history.csv``
    (:class:`granjax.runs.HistoryWriter`) when the run writes a folder.

    Args:
      every_strain: path strain between rows (default 1e-3).
      every_steps: steps between rows instead (overrides ``every_strain``).
    """

    def __init__(self, every_strain: float = 1e-3, every_steps: int | None = None):
        if every_steps is None and not (np.isfinite(every_strain) and every_strain > 0):
            raise ValueError(f"History: every_strain = {every_strain} is out of range "
                             "(allowed: > 0)")
        if every_steps is not None and (int(every_steps) != every_steps or every_steps < 1):
            raise ValueError(f"History: every_steps = {every_steps} is out of range (allowed: "
                             "an integer >= 1)")
        self.every_strain, self.every_steps = float(every_strain), every_steps
        self.rows: list[np.ndarray] = []
        self.writer = None
        self._last = None

    def period(self, run) -> np.ndarray:
        """(B,) steps between rows of each assembly."""
        if self.every_steps is not None:
            return np.full(run.size, int(self.every_steps))
        return np.maximum(1, np.rint(self.every_strain / np.abs(run.increments))).astype(int)

    def events(self, run):
        every = self.period(run)
        out = set()
        for a in range(run.size):
            first = (run.start // every[a] + 1) * every[a]
            out.update(range(int(first), int(run.final_steps[a]), int(every[a])))
            out.add(int(run.final_steps[a]))
        return sorted(out)

    @property
    def table(self) -> np.ndarray:
        """(R, 13) every row of this run (those before a resume included)."""
        if not self.rows:
            return np.zeros((0, len(runs.HISTORY_COLUMNS)))
        return np.concatenate(self.rows)

    @property
    def count(self) -> int:
        return sum(r.shape[0] for r in self.rows)

    def open(self, run, state, summary):
        self._every = self.period(run)
        self._last = np.full(run.size, -1, np.int64)
        if run.resume:
            history = run.resumed_history
            if history is None:
                history = np.zeros((0, len(runs.HISTORY_COLUMNS)))
            self.rows = [history]
            for a in range(run.size):
                mine = history[history[:, 0] == a]
                if mine.size:
                    self._last[a] = int(run.stage.step_of(mine[-1, runs.column("path_strain")],
                                                          run.increments[a:a + 1])[0])
        else:
            self.rows = []
        if run.writes:
            with runs.stop_when_full(run.out, runs.HISTORY):
                if run.resume:  # rows appended after the checkpoint are dropped: they come again
                    self.writer = runs.HistoryWriter(run.out / runs.HISTORY)
                    self.writer.truncate(self.count)
                else:
                    self.writer = runs.HistoryWriter(run.out / runs.HISTORY, new=True)
        if not run.resume:
            self.chunk(run, run.start, state, summary)

    def chunk(self, run, k, state, summary):
        step = np.asarray(summary.step, np.int64)
        due = ((step % self._every == 0) | (step == run.final_steps)) & (step > self._last)
        if not due.any():
            return None
        new = history_rows(run, summary, np.nonzero(due)[0])
        self._last = np.where(due, step, self._last)
        self.rows.append(new)
        if self.writer is not None:
            with runs.stop_when_full(run.out, runs.HISTORY):
                self.writer.append(new)
        return None

    def sync(self):
        """Force the rows written so far to disk (before a checkpoint counts them)."""
        if self.writer is not None:
            self.writer.sync()

    def close(self, run, k, state):
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def snapshot(run, host: dict, a: int) -> dict:
    """The snapshot of assembly ``a`` (host dict in the snapshot format) from
    :func:`host_state` copies ``host`` of the batch."""
    scene, asm, params = run.scene, run.assemblies, run.host_params
    idx = np.asarray(host["idx"][a])
    position = np.asarray(host["position"][a])
    box = np.asarray(host["box"][a], np.float64)
    tilt = float(host["tilt"][a]) if run.stage.tilted else 0.0
    from granjax.dem import neighbors

    branch, shift = neighbors.host_branches(position, np.asarray(host["box"][a]), idx, tilt)
    n = scene.n_disks
    radius = np.asarray(params.radius, np.float64)[a]
    valid = (idx[0] < n) & (idx[1] < n)
    ii, jj = np.minimum(idx[0], n - 1), np.minimum(idx[1], n - 1)
    dist = np.sqrt(np.sum(branch.astype(np.float64) ** 2, axis=1))
    touching = valid & (dist < radius[ii] + radius[jj]) & (dist > 0)
    stress = np.asarray(host["stress"][a], np.float64)
    step = int(host["step"][a])
    inc = run.increments[a:a + 1]
    strain = float(run.stage.strain_at(np.array([step]), inc)[0])
    kn = float(asm.normal_stiffness[a])
    fn = np.asarray(host["normal_force"][a], np.float64)[touching]
    meta = {
        "assembly": int(a), "seed": int(asm.seeds[a]), "step": step, "strain": strain,
        "friction": float(asm.friction[a]), "normal_stiffness": kn,
        "tangential_stiffness": kn * float(asm.stiffness_ratio[a]),
        "stress": stress.tolist(), "pressure_target": float(asm.pressure[a]) * kn,
        "dt": float(np.asarray(params.dt)[a]), "inertial_number": float(run.inertial[a]),
        "increment": float(run.increments[a]), "damping_ratio": float(asm.damping[a]),
        "porosity": float(host["porosity"][a]),
        "mean_overlap_over_mean_radius": float(fn.mean() / kn / radius.mean()) if fn.size else 0.0,
        "dtype": scene.dtype, "n_disks": n, "version": run.version,
    }
    if "rolling_moment" in host:
        meta.update(rolling_friction=float(asm.rolling_friction[a]),
                    rolling_stiffness=kn * float(asm.rolling_stiffness[a]))
    if scene.law != "linear":  # the law and the geometric overlap (fn / kn is no overlap)
        over = (radius[ii] + radius[jj] - dist)[touching]
        meta.update(law=scene.law, modulus=float(asm.modulus[a]) if asm.modulus is not None
                    else scene.modulus, poisson_ratio=float(asm.poisson_ratio[a]),
                    tangential_law=scene.tangential_law,
                    mean_overlap_over_mean_radius=float(over.mean() / radius.mean())
                    if over.size else 0.0)
    if run.stage.name != "biaxial" or run.stage.cyclic:
        meta["stage"] = run.stage.name
        meta["path_strain"] = float(run.stage.path_at(np.array([step]), inc)[0])
    h = np.diag(box)
    if run.stage.tilted:
        h[0, 1] = tilt
        meta["tilt"] = tilt
    return {
        "box": h,
        "positions": position.astype(np.float64) @ h.T if run.stage.tilted
        else position.astype(np.float64) * box,
        "radii": radius,
        "contacts": np.stack([idx[0][touching], idx[1][touching]], axis=1),
        "shifts": shift[touching],
        "normal_force": fn,
        "tangential_force": np.asarray(host["tangential_force"][a], np.float64)[touching],
        "meta": meta,
        "velocities": np.asarray(host["velocity"][a], np.float64),
        **({"rolling_moment": np.asarray(host["rolling_moment"][a], np.float64)[touching]}
           if "rolling_moment" in host else {}),
    }


class Snapshots(Recorder):
    """Snapshots (the snapshot format) of every assembly at path strains (or steps), kept in
    ``taken`` {(assembly, strain): snapshot} and written to ``out/snapshots/``, named by
    :func:`granjax.runs.snapshot_name`.

    Args:
      strains: path strains (each rounded to a whole step of each assembly; 0 is the
        stage's start).
      steps: steps instead of strains (named by the strain they reach).
    """

    def __init__(self, strains: Sequence[float] = (), steps: Sequence[int] | None = None):
        self.strains = tuple(float(s) for s in strains)
        self.steps = None if steps is None else tuple(int(s) for s in steps)
        self.taken: dict = {}

    def targets(self, run) -> np.ndarray:
        """(S, B) the step of each snapshot for each assembly."""
        if self.steps is not None:
            return np.array([[s] * run.size for s in self.steps], np.int64).reshape(-1, run.size)
        return np.array([run.stage.step_of(s, run.increments) for s in self.strains],
                        np.int64).reshape(-1, run.size)

    def labels(self, run) -> list:
        if self.steps is None:
            return list(self.strains)
        return [None] * len(self.steps)

    def events(self, run):
        t = self.targets(run)
        return sorted({int(x) for x in t.ravel() if x > run.start})

    def open(self, run, state, summary):
        self._targets, self._labels = self.targets(run), self.labels(run)
        self.written = False
        if not run.resume:
            self.chunk(run, run.start, state, summary)

    def chunk(self, run, k, state, summary):
        step = np.asarray(summary.step, np.int64)
        due = [(s, a) for s in range(len(self._labels)) for a in range(run.size)
               if step[a] == self._targets[s, a] and (k == self._targets[s, a])]
        self.written = bool(due)
        if not due:
            return None
        host = host_state(state)
        for s, a in due:
            snap = snapshot(run, host, a)
            label = self._labels[s]
            if label is None:
                label = float(run.stage.path_at(np.array([step[a]]), run.increments[a:a + 1])[0])
            self.taken[(a, label)] = snap
            if run.writes:
                name = runs.snapshot_name(a, label)
                with runs.stop_when_full(run.out, f"the snapshot {name}"):
                    io.write_snapshot(run.out / runs.SNAPSHOTS / name, **snap)
        return None


class Checkpoints(Recorder):
    """``out/checkpoint.npz`` (:func:`granjax.dem.checkpoint.write`): at the start of a
    fresh run, after each chunk in which ``snapshots`` wrote, every ``seconds`` of wall
    time, and at the end; the rows of ``history`` are forced to disk first and counted in it.

    Args:
      seconds: wall time between checkpoints.
      history: the :class:`History` recorder of the run (or None).
      snapshots: the :class:`Snapshots` recorder of the run (or None).
    """

    def __init__(self, seconds: float = 600.0, history: History | None = None,
                 snapshots: Snapshots | None = None):
        if not seconds > 0:
            raise ValueError(f"Checkpoints: seconds = {seconds} is out of range (allowed: > 0)")
        self.seconds, self.history, self.snapshots = float(seconds), history, snapshots
        self.last = time.monotonic()

    def write(self, run, k, state):
        """Write one checkpoint now (no-op for a run without a folder)."""
        if not run.writes:
            return
        from granjax.dem import checkpoint

        with runs.stop_when_full(run.out, "the checkpoint"):
            if self.history is not None:
                self.history.sync()
            info = dict(run.info, step=int(np.asarray(state.step)[0]), loop_step=int(k),
                        history_rows=self.history.count if self.history is not None else 0)
            checkpoint.write(run.out / runs.CHECKPOINT, state, run.params, info)
        self.last = time.monotonic()

    def open(self, run, state, summary):
        self.last = time.monotonic()
        if not run.resume:
            self.write(run, run.start, state)

    def chunk(self, run, k, state, summary):
        if self.snapshots is not None and self.snapshots.written:
            self.write(run, k, state)
        elif time.monotonic() - self.last > self.seconds:
            self.write(run, k, state)
        return None

    def close(self, run, k, state):
        if state is not None:  # a clean end (the loop passes None after an error)
            self.write(run, k, state)


class Progress(Recorder):
    """A tqdm bar over the run's loop steps, with the batch's largest q/p (None bar when
    ``enabled`` is false).

    Args:
      enabled: show the bar.
      desc: its label (default the stage's name).
    """

    def __init__(self, enabled: bool = True, desc: str | None = None):
        self.enabled, self.desc, self.bar, self._k = bool(enabled), desc, None, 0

    def open(self, run, state, summary):
        if not self.enabled:
            return
        from tqdm.auto import tqdm

        self.bar = tqdm(total=run.stop, desc=self.desc or run.stage.name, unit="step",
                        leave=False)
        self.bar.update(run.start)
        self._k = run.start

    def chunk(self, run, k, state, summary):
        if self.bar is None:
            return None
        self.bar.update(k - self._k)
        self._k = k
        s = np.asarray(summary.stress, np.float64)
        total = s[:, 0, 0] + s[:, 1, 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.where(total != 0, (s[:, 0, 0] - s[:, 1, 1]) / np.where(total, total, 1), 0)
        self.bar.set_postfix(q_over_p=f"{q[-1]:.3f}")
        return None

    def close(self, run, k, state):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class Callback(Recorder):
    """Any user callable ``fn(k, state, summary)`` after every chunk (and with
    ``every_steps``, chunks also end every that many steps); a true return value stops the
    run.

    Args:
      fn: the callable (loop step, batched state, :class:`granjax.dem.ChunkSummary`).
      every_steps: make chunks end at multiples of this many steps (None: the loop's own
        chunks).
    """

    def __init__(self, fn: Callable, every_steps: int | None = None):
        if not callable(fn):
            raise ValueError(f"Callback: fn = {fn!r} is out of range (allowed: a callable)")
        self.fn, self.every_steps = fn, every_steps

    def events(self, run):
        if self.every_steps is None:
            return ()
        e = int(self.every_steps)
        return range((run.start // e + 1) * e, run.stop, e)

    def chunk(self, run, k, state, summary):
        return bool(self.fn(k, state, summary))


class Trajectory(Recorder):
    """Frames every ``every_strain`` of path strain appended to one GSD file per assembly,
    ``out/trajectory/a{assembly:03d}.gsd`` (:mod:`granjax.trajectory`: positions, radii,
    velocities, spins, the cell; the contacts and forces of the snapshot format in its log,
    so that a frame reads back as a snapshot). A resumed run cuts frames after its
    checkpoint.

    Args:
      every_strain: path strain between frames (> 0).
      folder: where the files go (default ``out/trajectory``; needed for a run without
        ``out``).
    """

    def __init__(self, every_strain: float, folder=None):
        if not (np.isfinite(every_strain) and every_strain > 0):
            raise ValueError(f"Trajectory: every_strain = {every_strain} is out of range "
                             "(allowed: > 0)")
        self.every_strain, self.folder = float(every_strain), folder
        self.writers: list = []

    def _period(self, run):
        return np.maximum(1, np.rint(self.every_strain / np.abs(run.increments))).astype(int)

    def events(self, run):
        every = self._period(run)
        out = set()
        for a in range(run.size):
            first = (run.start // every[a] + 1) * every[a]
            out.update(range(int(first), int(run.final_steps[a]) + 1, int(every[a])))
        return sorted(out)

    def open(self, run, state, summary):
        from pathlib import Path

        from granjax import trajectory

        folder = Path(self.folder) if self.folder is not None else (
            None if run.out is None else run.out / trajectory.FOLDER)
        self._every = self._period(run)
        self._last = np.full(run.size, -1, np.int64)
        if folder is None or not (run.writes or self.folder is not None):
            return
        folder.mkdir(parents=True, exist_ok=True)
        self.writers = [trajectory.TrajectoryWriter(
            folder / trajectory.trajectory_name(a), resume_step=run.start if run.resume else None)
            for a in range(run.size)]
        if run.resume:
            self._last[:] = run.start
        else:
            self.chunk(run, run.start, state, summary)

    def chunk(self, run, k, state, summary):
        if not self.writers:
            return None
        step = np.asarray(summary.step, np.int64)
        due = (step % self._every == 0) & (step > self._last)
        if not due.any():
            return None
        host = host_state(state)
        for a in np.nonzero(due)[0]:
            snap = snapshot(run, host, int(a))
            self.writers[a].append(snap, spins=np.asarray(host["spin"][a], np.float64))
        self._last = np.where(due, step, self._last)
        return None

    def close(self, run, k, state):
        for w in self.writers:
            w.close()
        self.writers = []


def info_json(run) -> str:
    """The checkpoint record of a run as JSON (what resume reads back)."""
    return json.dumps(run.info)
