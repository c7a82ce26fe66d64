"""Shear a batch with the standard recorders: :func:`shear` (biaxial compression at
constant mean stress by default, any stage of :mod:`granjax.dem.stages`), snapshots,
history, checkpoints, resume.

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
definition of DESIGN.md, I = (increment / dt) d_mean sqrt(rho / p), constant over a run and
per assembly. :func:`shear` is :func:`granjax.dem.run` with the recorders
:class:`~granjax.dem.recorders.History`, :class:`~granjax.dem.recorders.Snapshots`,
:class:`~granjax.dem.recorders.Checkpoints`, :class:`~granjax.dem.recorders.Progress` (and
a :class:`~granjax.dem.recorders.Trajectory` when asked), plus any of the caller's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from granjax import runs
from granjax.dem import lists, loop, recorders
from granjax.dem.assemblies import Assemblies
from granjax.dem.recorders import SNAPSHOT_FIELDS, host_state
from granjax.dem.scene import Scene
from granjax.dem.stages import Biaxial, Stage
from granjax.runs import HISTORY_COLUMNS, read_history, snapshot_name

__all__ = ["HISTORY_COLUMNS", "SNAPSHOT_FIELDS", "ShearResult", "host_state", "read_history",
           "shear", "snapshot_name", "stage_lists"]

CHECKPOINT = runs.CHECKPOINT


class ShearResult(NamedTuple):
    """What :func:`shear` returns.

    Attributes:
      assemblies: the final :class:`Assemblies` (state at the end of the run).
      history: (R, 13) float array, columns :data:`HISTORY_COLUMNS`.
      snapshots: {(assembly, requested strain): snapshot dict} of the snapshots taken in
        this call.
      inertial_number: (B,) I per assembly.
      stage: the stage that ran.
    """

    assemblies: Assemblies
    history: np.ndarray
    snapshots: dict
    inertial_number: np.ndarray
    stage: Stage | None = None


def stage_lists(eng, state, params, strain: float):
    """``state`` with neighbor lists sized once for a biaxial stage to ``strain``
    (:meth:`granjax.dem.Biaxial.list_sizing`: cells for the narrowest cell it reaches, pair
    slots and buffers for the present pairs)."""
    sizing = Biaxial(strain=strain).list_sizing(np.asarray(state.box, np.float64), None)
    return lists.reallocate(eng, state, radius=params.radius, **sizing)


def shear(scene: Scene, state: Assemblies | None, *, strain: float | None = None,
          snapshots: Sequence[float] | None = None, out: str | Path | None = None,
          resume: bool = False, progress: bool = True, record_strain: float = 1e-3,
          checkpoint_seconds: float = 600.0, chunk_length: int = 256,
          force_rebuild: bool = False, stop_after_steps: int | None = None,
          devices: int | None = None, stage: Stage | None = None,
          trajectory: float | None = None, recorders_extra: Sequence = ()) -> ShearResult:
    """Shear a batch (biaxial compression at constant mean stress unless ``stage`` says
    otherwise), with history, snapshots, checkpoints and a progress bar.

    Args:
      scene: the scene (increment, p, servo, contact law defaults).
      state: compacted :class:`Assemblies` (from :func:`granjax.dem.compact`); ``None``
        with ``resume=True`` (the state comes from ``out/checkpoint.npz``).
      strain: final engineering strain (default ``scene.strain``; unused with ``stage``).
      snapshots: path strains of the snapshots (default ``scene.snapshot_strains``, those
        within the stage's path); each is rounded to a whole step; 0 is the start.
      out: output folder (snapshots, history.csv, checkpoint.npz); ``None`` writes nothing.
      resume: continue from ``out/checkpoint.npz`` up to ``strain`` (or ``stage``'s end).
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
      stage: the stage (default :class:`~granjax.dem.Biaxial` to ``strain`` at the
        scene's increment).
      trajectory: path strain between trajectory frames (``out/trajectory/*.gsd``), or None.
      recorders_extra: more recorders, called after the standard ones.

    Returns:
      :class:`ShearResult`.

    Raises:
      ValueError: bad arguments (before anything is compiled).
      DEMError: a loud failure (what was written before stays valid).
      granjax.runs.RunLockedError: ``out`` is held by another live run.
      granjax.runs.DiskFullError: ``out``'s device is full (the last good checkpoint
        intact).
    """
    strain, snaps, out = _checked(scene, state, strain, snapshots, record_strain, out, resume,
                                  stage)
    if stage is None:
        stage = Biaxial(strain=strain, increment=scene.increment)
    if resume:
        _check_resumed_scene(scene, out)
    elif state is not None:  # the run's scene is ``scene`` (the packings' may be another)
        state = state.with_scene(scene)
    history = recorders.History(every_strain=record_strain)
    snapshot_rec = recorders.Snapshots(snaps)
    recs = [history, snapshot_rec]
    if trajectory is not None:
        recs.append(recorders.Trajectory(trajectory))
    recs += [recorders.Checkpoints(checkpoint_seconds, history=history,
                                   snapshots=snapshot_rec),
             recorders.Progress(progress, desc="shear"), *recorders_extra]
    result = loop.run(stage, state, recs, out=out, resume=resume, chunk_length=chunk_length,
                      devices=devices, force_rebuild=force_rebuild,
                      stop_after_steps=stop_after_steps)
    return ShearResult(result.assemblies, history.table, snapshot_rec.taken,
                       result.run.inertial, result.run.stage)


def _check_resumed_scene(scene: Scene, out: Path) -> None:
    """CheckpointError when ``out``'s checkpoint belongs to another scene."""
    try:
        info = runs.checkpoint_info(out)
    except (FileNotFoundError, runs.CheckpointError):
        return  # the loop reports a missing or damaged checkpoint
    saved = Scene.from_json(info["scene"])
    if dataclasses.replace(saved, strain=scene.strain,
                           snapshot_strains=scene.snapshot_strains) != scene:
        ckpt = out / CHECKPOINT
        raise runs.CheckpointError(
            f"{ckpt}: the checkpoint belongs to another scene (it holds "
            f"{saved.to_json()}; the run asks for {scene.to_json()})", ckpt)


def _checked(scene, state, strain, snapshots, record_strain, out, resume, stage):
    """(strain, snapshot strains, out as a Path or None), or ValueError naming the argument."""
    strain = scene.strain if strain is None else float(strain)
    reach = strain if stage is None or not hasattr(stage, "total_path") else stage.total_path()
    snaps = scene.snapshot_strains if snapshots is None else tuple(float(s) for s in snapshots)
    if snapshots is None and stage is not None:
        snaps = tuple(s for s in snaps if s <= reach + 1e-12)
    if not strain > 0:
        raise ValueError(f"shear: strain = {strain} must be > 0")
    for s in snaps:
        if s < 0 or s > reach + 1e-12:
            raise ValueError(f"shear: snapshot strain {s} is outside [0, strain = {reach}]")
    if not record_strain > 0:
        raise ValueError(f"shear: record_strain = {record_strain} must be > 0")
    out = None if out is None else Path(out)
    if resume and out is None:
        raise ValueError("shear: resume=True needs out (the folder with checkpoint.npz)")
    if not resume and state is None:
        raise ValueError("shear: state is None (give compacted Assemblies, or resume=True)")
    return strain, snaps, out
