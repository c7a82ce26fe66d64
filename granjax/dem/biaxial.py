"""Biaxial compression at constant mean stress: the host loop, snapshots, history, resume.

The width shrinks by ``increment`` of engineering strain per step (Lx = Lx0 (1 - n inc),
exact at every step n), the height is servoed on p = (s11 + s22)/2 (:mod:`granjax.dem.cell`).
Files written under ``out`` (all atomically):

- ``snapshots/a{assembly:03d}_strain{strain:.5f}.npz``: the snapshot format of DESIGN.md,
  one per assembly and requested strain (strain 0 = the compacted state);
- ``history.csv``: one row per assembly per recorded step, columns :data:`HISTORY_COLUMNS`;
- ``checkpoint.npz``: everything the next step depends on (positions, velocities, spins,
  forces, cell, servo state, tangential history and the neighbor list it is aligned with),
  written at the start, at every snapshot, every ``checkpoint_seconds`` and when the run
  ends. A run resumed from it writes snapshots bit-identical to those of an uninterrupted run
  (the neighbor lists are kept in canonical (i, j) order, so neither the rebuild cadence nor a
  reallocation changes a bit of the dynamics; tested).

History rows are written every ``record_strain`` (1e-3) of strain; the inertial number is the
definition of DESIGN.md, I = (increment / dt) d_mean sqrt(rho / p), constant over a run.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from granjax import __version__, io
from granjax.dem import cell, driver
from granjax.dem.compaction import Assemblies, _bar
from granjax.dem.integrator import DEMState, pair_geometry
from granjax.dem.scene import Scene

HISTORY_COLUMNS = ("assembly", "strain", "s11", "s22", "p", "q_over_p", "porosity",
                   "contacts_per_disk", "inertial_number")
CHECKPOINT = "checkpoint.npz"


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


def snapshot_name(assembly: int, strain: float) -> str:
    return f"a{assembly:03d}_strain{strain:.5f}.npz"


def _inertial_numbers(scene: Scene, kn: np.ndarray) -> np.ndarray:
    return np.array([scene.inertial_number(float(k)) for k in kn])


@jax.jit
def _geometry_batch(position, box, idx):
    return jax.vmap(pair_geometry)(position, box, idx)


def snapshot(scene: Scene, asm: Assemblies, params, state: DEMState, a: int, seed: int,
             inertial_number: float) -> dict:
    """The snapshot of assembly ``a`` (host dict in the DESIGN.md format)."""
    geom = _geometry_batch(state.position[a:a + 1], state.box[a:a + 1],
                           state.neighbors.idx[a:a + 1])
    branch = np.asarray(geom.branch[0])
    shift = np.asarray(geom.shift[0])
    idx = np.asarray(state.neighbors.idx[a])
    n = scene.n_disks
    radius = np.asarray(params.radius[a], np.float64)
    valid = (idx[0] < n) & (idx[1] < n)
    ii, jj = np.minimum(idx[0], n - 1), np.minimum(idx[1], n - 1)
    dist = np.sqrt(np.sum(branch.astype(np.float64) ** 2, axis=1))
    touching = valid & (dist < radius[ii] + radius[jj]) & (dist > 0)
    box = np.asarray(state.box[a], np.float64)
    stress = np.asarray(state.stress[a], np.float64)
    step = int(np.asarray(state.step[a]))
    strain = step * scene.increment
    kn = float(asm.normal_stiffness[a])
    fn = np.asarray(state.normal_force[a], np.float64)[touching]
    meta = {
        "assembly": int(a), "seed": int(seed), "step": step, "strain": float(strain),
        "friction": float(asm.friction[a]), "normal_stiffness": kn,
        "tangential_stiffness": kn * float(asm.stiffness_ratio[a]),
        "stress": stress.tolist(), "pressure_target": scene.pressure * kn,
        "dt": float(np.asarray(params.dt[a])), "inertial_number": float(inertial_number),
        "increment": scene.increment, "damping_ratio": scene.damping_ratio,
        "porosity": float(np.asarray(state.porosity[a])),
        "mean_overlap_over_mean_radius": float(fn.mean() / kn / radius.mean()) if fn.size else 0.0,
        "dtype": scene.dtype, "n_disks": n, "version": __version__,
    }
    return {
        "box": np.diag(box),
        "positions": np.asarray(state.position[a], np.float64) * box,
        "radii": radius,
        "contacts": np.stack([idx[0][touching], idx[1][touching]], axis=1),
        "shifts": shift[touching],
        "normal_force": fn,
        "tangential_force": np.asarray(state.tangential_force[a], np.float64)[touching],
        "meta": meta,
    }


def _history_rows(scene: Scene, state: DEMState, params, inertial: np.ndarray) -> np.ndarray:
    stress = np.asarray(state.stress, np.float64)
    b = stress.shape[0]
    rows = np.empty((b, len(HISTORY_COLUMNS)))
    rows[:, 0] = np.arange(b)
    rows[:, 1] = np.asarray(state.step) * scene.increment
    rows[:, 2] = stress[:, 0, 0]
    rows[:, 3] = stress[:, 1, 1]
    rows[:, 4] = np.asarray(cell.mean_stress(stress))
    rows[:, 5] = np.asarray(cell.stress_ratio(stress))
    rows[:, 6] = np.asarray(state.porosity, np.float64)
    rows[:, 7] = 2 * np.asarray(state.contacts) / scene.n_disks
    rows[:, 8] = inertial
    return rows


def _write_history(path: Path, rows: np.ndarray) -> None:
    lines = [",".join(HISTORY_COLUMNS)]
    for r in rows:
        lines.append(",".join([str(int(r[0]))] + [repr(float(x)) for x in r[1:]]))
    io.atomic_write_text(path, "\n".join(lines) + "\n")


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
        sees). Outputs and checkpoints do not depend on it (a run may resume on another
        layout).

    Returns:
      :class:`ShearResult`.

    Raises:
      ValueError: bad arguments (before anything is compiled).
      DEMError: a loud failure (what was written before stays valid).
    """
    strain = scene.strain if strain is None else float(strain)
    snaps = scene.snapshot_strains if snapshots is None else tuple(float(s) for s in snapshots)
    if not strain > 0:
        raise ValueError(f"shear: strain = {strain} must be > 0")
    for s in snaps:
        if s < 0 or s > strain + 1e-12:
            raise ValueError(f"shear: snapshot strain {s} is outside [0, strain = {strain}]")
    if record_strain <= 0:
        raise ValueError(f"shear: record_strain = {record_strain} must be > 0")
    out = None if out is None else Path(out)
    if resume and out is None:
        raise ValueError("shear: resume=True needs out (the folder with checkpoint.npz)")
    eng = driver.engine_for(scene, "biaxial", force_rebuild=force_rebuild,
                            chunk_length=chunk_length, devices=devices)
    inc = scene.increment
    final_step = int(round(strain / inc))
    snap_strain = {int(round(s / inc)): s for s in snaps}  # step -> requested strain
    snap_steps = sorted(snap_strain)
    record_every = max(1, int(round(record_strain / inc)))

    if resume:
        ckpt = out / CHECKPOINT
        if not ckpt.exists():
            raise ValueError(f"shear: resume=True but {ckpt} does not exist")
        st, params, info, extra = driver.read_checkpoint(ckpt, eng)
        saved = Scene.from_json(info["scene"])
        if saved.increment != scene.increment or saved.n_disks != scene.n_disks:
            raise ValueError("shear: the scene differs from the checkpoint's (increment/disks)")
        asm = Assemblies(scene, tuple(info["seeds"]), st, np.asarray(info["friction"]),
                         np.asarray(info["normal_stiffness"]), np.asarray(info["stiffness_ratio"]),
                         np.asarray(info["compaction_steps"]))
        history = extra.get("history", np.zeros((0, len(HISTORY_COLUMNS))))
    else:
        if state is None:
            raise ValueError("shear: state is None (give compacted Assemblies, or resume=True)")
        asm = state
        params = driver.make_params(scene, friction=asm.friction,
                                    normal_stiffness=asm.normal_stiffness,
                                    stiffness_ratio=asm.stiffness_ratio, stage="shear")
        st = asm.state.set(box0=asm.state.box, step=jnp.zeros_like(asm.state.step),
                           done=jnp.zeros_like(asm.state.done))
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

    def checkpoint(state_now, hist):
        if out is not None:
            driver.write_checkpoint(out / CHECKPOINT, state_now, params,
                                    dict(info, step=int(np.asarray(state_now.step)[0])),
                                    extra={"history": hist})

    def events_at(k, state_now, hist):
        if k % record_every == 0 or k == final_step:
            if hist.size == 0 or hist[-1, 1] < k * inc - 0.5 * inc:
                hist = np.concatenate([hist, _history_rows(scene, state_now, params, inertial)])
                if out is not None:
                    _write_history(out / "history.csv", hist)
        if k in snap_steps:
            for a in range(asm.size):
                snap = snapshot(scene, asm, params, state_now, a, asm.seeds[a], inertial[a])
                taken[(a, snap_strain[k])] = snap
                if out is not None:
                    io.write_snapshot(out / "snapshots" / snapshot_name(a, snap_strain[k]),
                                      **snap)
            checkpoint(state_now, hist)
        return hist

    if not resume:
        history = events_at(0, st, history)
        checkpoint(st, history)
    bar = _bar(progress, total=final_step, desc="shear")
    if bar is not None:
        bar.update(step)
    last_ckpt = time.monotonic()
    limit = final_step if stop_after_steps is None else min(final_step, step + stop_after_steps)
    try:
        while step < limit:
            nxt = min(limit, step + eng.chunk_length, (step // record_every + 1) * record_every)
            later = [s for s in snap_steps if s > step]
            if later:
                nxt = min(nxt, later[0])
            st = driver.advance(eng, st, params, nxt - step, stage="shear")
            if bar is not None:
                bar.update(nxt - step)
            step = nxt
            history = events_at(step, st, history)
            if bar is not None:
                bar.set_postfix(q_over_p=f"{history[-1, 5]:.3f}" if history.size else "-")
            if time.monotonic() - last_ckpt > checkpoint_seconds:
                checkpoint(st, history)
                last_ckpt = time.monotonic()
    finally:
        if bar is not None:
            bar.close()
    checkpoint(st, history)
    final = Assemblies(scene, asm.seeds, st, asm.friction, asm.normal_stiffness,
                       asm.stiffness_ratio, asm.compaction_steps)
    return ShearResult(final, history, taken, inertial)


def read_history(path) -> np.ndarray:
    """history.csv -> (R, 9) float array (columns :data:`HISTORY_COLUMNS`)."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def read_meta(path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["meta"]))
