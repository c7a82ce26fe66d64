"""Biaxial compression at constant mean stress: the host loop, snapshots, history, resume.

The width shrinks by ``increment`` of engineering strain per step (Lx = Lx0 (1 - n inc),
exact at every step n), the height is servoed on p = (s11 + s22)/2 (:mod:`granjax.dem.cell`).
Files written under ``out`` (snapshots and checkpoints atomically):

- ``snapshots/``: the snapshot format of DESIGN.md, one per assembly and requested strain
  (strain 0 = the compacted state), named by :func:`granjax.runs.snapshot_name`;
- ``history.csv``: one row per assembly per recorded step, columns :data:`HISTORY_COLUMNS`,
  appended by :class:`granjax.runs.HistoryWriter`;
- ``checkpoint.npz``: everything the next step depends on (positions, velocities, spins,
  forces, cell, servo state, tangential history and the neighbor list it is aligned with,
  the per-assembly parameters with each assembly's radii),
  written at the start, at every snapshot, every ``checkpoint_seconds`` and when the run
  ends. A run resumed from it writes snapshots bit-identical to those of an uninterrupted run
  (the neighbor lists are kept in canonical (i, j) order, so neither the rebuild cadence nor a
  reallocation changes a bit of the dynamics; tested).

With several processes (:mod:`granjax.distributed`) process 0 alone reads and writes ``out``
(the others receive the checkpoint from it); the writing process holds ``out``
(:func:`granjax.runs.hold`) and removes the temporary files of a killed run; a full disk stops
the run with :class:`granjax.runs.DiskFullError`, the last good checkpoint intact.

History rows are written every ``record_strain`` (1e-3) of strain; the inertial number is the
definition of DESIGN.md, I = (increment / dt) d_mean sqrt(rho / p), constant over a run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from granjax import __version__, distributed, io, runs
from granjax.dem import driver, neighbors
from granjax.dem.compaction import Assemblies, progress_bar
from granjax.dem.integrator import DEMState
from granjax.dem.scene import Scene
from granjax.runs import HISTORY_COLUMNS, read_history, snapshot_name

__all__ = ["HISTORY_COLUMNS", "SNAPSHOT_FIELDS", "ShearResult", "history_rows", "host_state",
           "read_history", "shear", "snapshot", "snapshot_name", "stage_lists"]

CHECKPOINT = runs.CHECKPOINT
#: The shear stage's cells are sized for this fraction of its narrowest side (the servoed
#: height may fall a little below its start).
SIDE_MARGIN = 0.97


class ShearResult(NamedTuple):
    """What :func:`shear` returns.

    Attributes:
      assemblies: the final :class:`Assemblies` (state at the end of the run).
      history: (R, 9) float array, columns :data:`HISTORY_COLUMNS`.
      snapshots: {(assembly, requested strain): snapshot dict} of the snapshots taken in
        this call.
      inertial_number: (B,) I per assembly.
    """

    assemblies: Assemblies
    history: np.ndarray
    snapshots: dict
    inertial_number: np.ndarray


def _inertial_numbers(scene: Scene, kn: np.ndarray) -> np.ndarray:
    return np.array([scene.inertial_number(float(k)) for k in kn])


#: The state fields a snapshot reads (host copies, :func:`host_state`).
SNAPSHOT_FIELDS = ("position", "velocity", "box", "stress", "step", "porosity",
                   "normal_force", "tangential_force")


def host_state(state: DEMState, fields: Sequence[str] = SNAPSHOT_FIELDS) -> dict:
    """Host (numpy) copies of ``fields`` of a batched state and its pair list ``idx``, in
    one device-to-host transfer."""
    return jax.device_get({"idx": state.neighbors.idx,
                           **{f: getattr(state, f) for f in fields}})


def stage_lists(eng: driver.Engine, state: DEMState, params, strain: float) -> DEMState:
    """``state`` with neighbor lists sized once for a biaxial stage to ``strain``: cells for
    the narrowest cell it reaches (the width at ``strain``, or the height), pair slots and
    buffers for the present pairs (:func:`granjax.dem.neighbors.stage_spec`)."""
    box0 = np.asarray(state.box, np.float64)
    min_side = SIDE_MARGIN * min(float(np.min(box0[:, 0])) * (1 - strain),
                                 float(np.min(box0[:, 1])))
    return driver.reallocate(eng, state, radius=params.radius, min_side=min_side)


def snapshot(scene: Scene, asm: Assemblies, params, state, a: int, seed: int,
             inertial_number: float) -> dict:
    """The snapshot of assembly ``a`` (host dict in the DESIGN.md format).

    ``state``: the batched :class:`DEMState`, or its :func:`host_state` copy."""
    host = state if isinstance(state, dict) else host_state(state)
    idx = np.asarray(host["idx"][a])
    position = np.asarray(host["position"][a])
    box = np.asarray(host["box"][a], np.float64)
    branch, shift = neighbors.host_branches(position, np.asarray(host["box"][a]), idx)
    n = scene.n_disks
    radius = np.asarray(params.radius, np.float64)[a]
    valid = (idx[0] < n) & (idx[1] < n)
    ii, jj = np.minimum(idx[0], n - 1), np.minimum(idx[1], n - 1)
    dist = np.sqrt(np.sum(branch.astype(np.float64) ** 2, axis=1))
    touching = valid & (dist < radius[ii] + radius[jj]) & (dist > 0)
    stress = np.asarray(host["stress"][a], np.float64)
    step = int(host["step"][a])
    strain = step * scene.increment
    kn = float(asm.normal_stiffness[a])
    fn = np.asarray(host["normal_force"][a], np.float64)[touching]
    meta = {
        "assembly": int(a), "seed": int(seed), "step": step, "strain": float(strain),
        "friction": float(asm.friction[a]), "normal_stiffness": kn,
        "tangential_stiffness": kn * float(asm.stiffness_ratio[a]),
        "stress": stress.tolist(), "pressure_target": scene.pressure * kn,
        "dt": float(np.asarray(params.dt)[a]), "inertial_number": float(inertial_number),
        "increment": scene.increment, "damping_ratio": scene.damping_ratio,
        "porosity": float(host["porosity"][a]),
        "mean_overlap_over_mean_radius": float(fn.mean() / kn / radius.mean()) if fn.size else 0.0,
        "dtype": scene.dtype, "n_disks": n, "version": __version__,
    }
    return {
        "box": np.diag(box),
        "positions": position.astype(np.float64) * box,
        "radii": radius,
        "contacts": np.stack([idx[0][touching], idx[1][touching]], axis=1),
        "shifts": shift[touching],
        "normal_force": fn,
        "tangential_force": np.asarray(host["tangential_force"][a], np.float64)[touching],
        "meta": meta,
        "velocities": np.asarray(host["velocity"][a], np.float64),
    }


def history_rows(scene: Scene, summary: driver.ChunkSummary, inertial: np.ndarray
                 ) -> np.ndarray:
    """(B, 9) rows of ``history.csv`` (columns :data:`HISTORY_COLUMNS`) from a chunk's
    host summary."""
    stress = np.asarray(summary.stress, np.float64)
    b = stress.shape[0]
    s11, s22 = stress[:, 0, 0], stress[:, 1, 1]
    total = s11 + s22
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(total != 0, (s11 - s22) / np.where(total != 0, total, 1.0), 0.0)
    values = {"assembly": np.arange(b), "strain": np.asarray(summary.step) * scene.increment,
              "s11": s11, "s22": s22, "p": 0.5 * total, "q_over_p": ratio,
              "porosity": np.asarray(summary.porosity, np.float64),
              "contacts_per_disk": 2 * np.asarray(summary.contacts) / scene.n_disks,
              "inertial_number": inertial}
    return np.stack([np.asarray(values[c], np.float64) for c in HISTORY_COLUMNS], axis=1)


def shear(scene: Scene, state: Assemblies | None, *, strain: float | None = None,
          snapshots: Sequence[float] | None = None, out: str | Path | None = None,
          resume: bool = False, progress: bool = True, record_strain: float = 1e-3,
          checkpoint_seconds: float = 600.0, chunk_length: int = 256,
          force_rebuild: bool = False, stop_after_steps: int | None = None,
          devices: int | None = None) -> ShearResult:
    """Biaxial compression of a batch at constant mean stress.

    Args:
      scene: the scene (increment, p, servo, contact law defaults).
      state: compacted :class:`Assemblies` (from :func:`granjax.dem.compact`); ``None``
        with ``resume=True`` (the state comes from ``out/checkpoint.npz``).
      strain: final engineering strain (default ``scene.strain``).
      snapshots: strains of the snapshots (default ``scene.snapshot_strains``); each is
        rounded to a whole step; 0 is the compacted state.
      out: output folder (snapshots, history.csv, checkpoint.npz); ``None`` writes nothing.
      resume: continue from ``out/checkpoint.npz`` up to ``strain``.
      progress: tqdm bar.
      record_strain: strain between history rows.
      checkpoint_seconds: wall time between checkpoints (besides snapshots and the end).
      chunk_length: steps per compiled chunk.
      force_rebuild: rebuild the neighbor lists every step (tests).
      stop_after_steps: stop (with a checkpoint) after this many steps of this call, as if
        interrupted (tests of resume).
      devices: shard the batch over the first ``devices`` JAX devices (None: all that JAX
        sees; with several processes, of each process). Outputs and checkpoints do not
        depend on it (a run may resume on another layout, or another number of processes).

    Returns:
      :class:`ShearResult`.

    Raises:
      ValueError: bad arguments (before anything is compiled).
      DEMError: a loud failure (what was written before stays valid).
      granjax.runs.RunLockedError: ``out`` is held by another live run.
      granjax.runs.DiskFullError: ``out``'s device is full (the last good checkpoint
        intact).
    """
    strain, snapshots, out = _checked(scene, state, strain, snapshots, record_strain, out,
                                      resume)  # before the folder is touched
    writes = out is not None and distributed.is_writer()
    with contextlib.ExitStack() as stack:
        distributed.from_writer(lambda: stack.enter_context(runs.hold(out)) and None
                                if writes else None)
        return _shear(scene, state, strain=strain, snaps=snapshots, out=out,
                      resume=resume, progress=progress, record_strain=record_strain,
                      checkpoint_seconds=checkpoint_seconds, chunk_length=chunk_length,
                      force_rebuild=force_rebuild, stop_after_steps=stop_after_steps,
                      devices=devices, writes=writes)


def _resume_arrays(out: Path):
    """(checkpoint path, its arrays, the history rows it counts) of a run folder."""
    ckpt, arrays = runs.load_latest_checkpoint(out)
    info = json.loads(str(arrays["info"]))
    if "extra.history" in arrays:  # a checkpoint that carried the rows itself
        history = arrays["extra.history"]
    else:  # history.csv holds them: the first history_rows (forced to disk before)
        history = runs.read_history(out / runs.HISTORY)[:int(info["history_rows"])]
    return ckpt, arrays, history


def _checked(scene, state, strain, snapshots, record_strain, out, resume):
    """(strain, snapshot strains, out as a Path or None), or ValueError naming the argument."""
    strain = scene.strain if strain is None else float(strain)
    snaps = scene.snapshot_strains if snapshots is None else tuple(float(s) for s in snapshots)
    if not strain > 0:
        raise ValueError(f"shear: strain = {strain} must be > 0")
    for s in snaps:
        if s < 0 or s > strain + 1e-12:
            raise ValueError(f"shear: snapshot strain {s} is outside [0, strain = {strain}]")
    if not record_strain > 0:
        raise ValueError(f"shear: record_strain = {record_strain} must be > 0")
    out = None if out is None else Path(out)
    if resume and out is None:
        raise ValueError("shear: resume=True needs out (the folder with checkpoint.npz)")
    if not resume and state is None:
        raise ValueError("shear: state is None (give compacted Assemblies, or resume=True)")
    return strain, snaps, out


def _shear(scene, state, *, strain, snaps, out, resume, progress, record_strain,
           checkpoint_seconds, chunk_length, force_rebuild, stop_after_steps, devices,
           writes):
    if resume:
        def read():
            if not ((out / CHECKPOINT).exists() or (out / runs.CHECKPOINT_PREVIOUS).exists()):
                raise ValueError(f"shear: resume=True but {out / CHECKPOINT} does not exist")
            return _resume_arrays(out)

        ckpt, arrays, history = distributed.from_writer(read)
        friction = json.loads(str(arrays["info"]))["friction"]
    else:
        friction = None if state is None else state.friction
    frictionless = friction is not None and bool(np.all(np.asarray(friction) == 0))
    eng = driver.engine_for(scene, "biaxial", force_rebuild=force_rebuild,
                            chunk_length=chunk_length, devices=devices,
                            frictionless=frictionless)
    inc = scene.increment
    final_step = int(round(strain / inc))
    snap_strain = {int(round(s / inc)): s for s in snaps}  # step -> requested strain
    snap_steps = sorted(snap_strain)
    record_every = max(1, int(round(record_strain / inc)))

    if resume:
        st, params, info, extra = driver.read_checkpoint(ckpt, eng, arrays)
        saved = Scene.from_json(info["scene"])
        if dataclasses.replace(saved, strain=scene.strain,
                               snapshot_strains=scene.snapshot_strains) != scene:
            raise runs.CheckpointError(
                f"{ckpt}: the checkpoint belongs to another scene (it holds "
                f"{saved.to_json()}; the run asks for {scene.to_json()})", ckpt)
        asm = Assemblies(scene, tuple(info["seeds"]), st, np.asarray(info["friction"]),
                         np.asarray(info["normal_stiffness"]), np.asarray(info["stiffness_ratio"]),
                         np.asarray(info["compaction_steps"]))
    else:
        asm = state
        params = driver.make_params(scene, friction=asm.friction,
                                    normal_stiffness=asm.normal_stiffness,
                                    stiffness_ratio=asm.stiffness_ratio, stage="shear",
                                    seeds=asm.seeds)
        st = asm.state.set(box0=asm.state.box, step=np.zeros(asm.size, np.int32),
                           done=np.zeros(asm.size, bool))
        st = stage_lists(eng, st, params, strain)
        history = np.zeros((0, len(HISTORY_COLUMNS)))
    inertial = _inertial_numbers(scene, asm.normal_stiffness)
    step = int(np.asarray(st.step)[0])
    if final_step < step:
        raise ValueError(f"shear: strain = {strain} is below the checkpoint's strain "
                         f"{step * inc}")
    taken: dict = {}
    info = {
        "scene": scene.to_json(), "seeds": list(asm.seeds),
        "friction": np.asarray(asm.friction).tolist(),
        "normal_stiffness": np.asarray(asm.normal_stiffness).tolist(),
        "stiffness_ratio": np.asarray(asm.stiffness_ratio).tolist(),
        "compaction_steps": np.asarray(asm.compaction_steps).tolist(),
        "version": __version__,
    }
    writer = None
    if writes:
        with runs.stop_when_full(out, runs.HISTORY):
            if resume:  # rows appended after the checkpoint are dropped: they come again
                writer = runs.HistoryWriter(out / runs.HISTORY)
                writer.truncate(history.shape[0])
            else:
                writer = runs.HistoryWriter(out / runs.HISTORY, new=True)
    rows = [history]

    def checkpoint(state_now):
        if writes:
            with runs.stop_when_full(out, "the checkpoint"):
                writer.sync()  # the rows the checkpoint counts are on disk before it
                driver.write_checkpoint(out / CHECKPOINT, state_now, params,
                                        dict(info, step=int(np.asarray(state_now.step)[0]),
                                             history_rows=sum(r.shape[0] for r in rows)))

    def record(k, summary):
        if k % record_every == 0 or k == final_step:
            last = rows[-1]
            if last.size == 0 or last[-1, runs.column("strain")] < k * inc - 0.5 * inc:
                new_rows = history_rows(scene, summary, inertial)
                rows.append(new_rows)
                if writer is not None:
                    with runs.stop_when_full(out, f"{runs.HISTORY}"):
                        writer.append(new_rows)

    def snapshots_at(k, state_now):
        host = host_state(state_now)
        for a in range(asm.size):
            snap = snapshot(scene, asm, params, host, a, asm.seeds[a], inertial[a])
            taken[(a, snap_strain[k])] = snap
            if writes:
                name = runs.snapshot_name(a, snap_strain[k])
                with runs.stop_when_full(out, f"the snapshot {name}"):
                    io.write_snapshot(out / runs.SNAPSHOTS / name, **snap)

    last_ckpt = [time.monotonic()]

    def on_chunk(k, state_now, summary):
        record(k, summary)
        if k in snap_strain:
            snapshots_at(k, state_now)
            checkpoint(state_now)
            last_ckpt[0] = time.monotonic()
        elif time.monotonic() - last_ckpt[0] > checkpoint_seconds:
            checkpoint(state_now)
            last_ckpt[0] = time.monotonic()
        if bar is not None and rows[-1].size:
            bar.set_postfix(q_over_p=f"{rows[-1][-1, runs.column('q_over_p')]:.3f}")
        return False

    bar = None
    if not resume:
        on_chunk(0, st, driver.summary_of(st))
        if 0 not in snap_strain:
            checkpoint(st)
    bar = progress_bar(progress, total=final_step, desc="shear")
    if bar is not None:
        bar.update(step)
    limit = final_step if stop_after_steps is None else min(final_step, step + stop_after_steps)
    events = list(range((step // record_every + 1) * record_every, limit, record_every))
    events += [s for s in snap_steps if s > step]
    try:
        st, step = driver.run_until(eng, st, params, limit, stage="shear", start=step,
                                    events=events, on_chunk=on_chunk, progress=bar)
        checkpoint(st)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
    final = Assemblies(scene, asm.seeds, st, asm.friction, asm.normal_stiffness,
                       asm.stiffness_ratio, asm.compaction_steps)
    return ShearResult(final, np.concatenate(rows), taken, inertial)


