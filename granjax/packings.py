"""Compacted packings rebuilt from strain-0 snapshots, so that a study can shear the same
packings as a reference run without compacting them again.

A run of :func:`granjax.dem.shear` writes the compacted state as the strain-0 snapshot
(``a{k:03d}_strain0.00000.npz``): positions, radii and the cell, at rest (compaction stops
when the kinetic energy per disk is below ``Scene.kinetic_tolerance``). The snapshot lacks
velocities, spins, the tangential springs and the servo state; for the default frictionless
compaction (``Scene.compaction_friction = 0``) the springs are zero there and the velocities
negligible, so :func:`from_snapshots` restarts the shear stage from zero velocities, zero
springs and a zero servo state. The rebuilt contact stress is checked against the
snapshot's on every call (``check``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from granjax import runs


def strain_zero_files(run) -> list[tuple[int, Path]]:
    """(assembly, path) of the strain-0 snapshots of a run folder, sorted by assembly."""
    out = []
    for path in runs.snapshot_files(run):
        a, s = runs.parse_snapshot_name(path.name)
        if s == 0.0:
            out.append((a, path))
    return out


def from_snapshots(scene, paths: Sequence, *, friction=None, check: float | str | None = "auto"):
    """Compacted :class:`granjax.dem.Assemblies` from strain-0 snapshot files.

    Args:
      scene: the :class:`granjax.dem.Scene` to shear with (its dtype and dt_ratio; its disks of
        each snapshot's ``meta.seed`` must be the snapshot's radii).
      paths: snapshot files, one per assembly (the batch order).
      friction: shear-stage μ per assembly (default: each snapshot's ``meta.friction``).
      check: largest allowed |p_rebuilt / p_snapshot - 1| (None: no check; "auto": the
        compaction's own ``scene.pressure_tolerance`` in float64, 1e-2 in float32). The
        stress is rebuilt from positions alone, so it differs from the snapshot's by the
        dropped damping forces (velocities below the kinetic tolerance: up to 5e-5 in p on
        the paper's scene, 5e-4 at 40 disks) and the dtype's rounding (float32 fractional
        positions of a 28-diameter cell round at ~2e-6 d, ~1 % of the overlaps at
        p = 2e-4 kn: ~2e-4 in p).

    Returns:
      :class:`granjax.dem.Assemblies`, ``compaction_steps`` -1 (unknown).

    Raises:
      ValueError: radii or sizes that differ from the scene's, a snapshot that is not at
        strain 0, or a rebuilt stress outside ``check``.
    """
    import jax.numpy as jnp

    from granjax.dem import cell, engine

    if not paths:
        raise ValueError("from_snapshots: no snapshot files")
    pos, boxes, metas = [], [], []
    for k, path in enumerate(paths):
        with np.load(path, allow_pickle=False) as z:
            box = np.asarray(z["box"], np.float64)
            meta = json.loads(str(z["meta"]))
            radii = np.asarray(z["radii"])
            radius = scene.radii(int(meta.get("seed", k)))
            if radii.shape != radius.shape or not np.allclose(radii, radius, rtol=0,
                                                              atol=1e-12):
                raise ValueError(f"from_snapshots: {path}: radii differ from the scene's")
            if float(meta.get("strain", 0.0)) != 0.0:
                raise ValueError(f"from_snapshots: {path} is at strain {meta['strain']}, not 0")
            side = np.diag(box)
            frac = np.asarray(z["positions"], np.float64) / side
            pos.append(frac - np.floor(frac))
            boxes.append(side)
            metas.append(meta)
    b = len(pos)
    mu = np.asarray([m["friction"] for m in metas], np.float64) if friction is None else (
        engine.per_assembly("friction", friction, scene.friction, b))
    kn = np.asarray([m.get("normal_stiffness", scene.normal_stiffness) for m in metas])
    ratio = np.asarray([m.get("tangential_stiffness", kn[k] * scene.stiffness_ratio) / kn[k]
                        for k, m in enumerate(metas)])
    seeds = tuple(int(m.get("seed", k)) for k, m in enumerate(metas))
    from granjax.dem.assemblies import assemble

    packed = assemble(scene, np.stack(pos), np.stack(boxes), seeds=seeds, friction=mu,
                      normal_stiffness=kn, stiffness_ratio=ratio)
    state = packed.state
    if check == "auto":
        check = scene.pressure_tolerance if scene.dtype == "float64" else 1e-2
    if check is not None:
        p = np.asarray(cell.mean_stress(state.stress), np.float64)
        p_ref = np.array([0.5 * np.trace(np.asarray(m["stress"])) for m in metas])
        err = np.abs(p / p_ref - 1)
        if np.any(err > check):
            a = int(np.argmax(err))
            raise ValueError(f"from_snapshots: assembly {a}: rebuilt p differs from the "
                             f"snapshot's by {err[a]:.2e} (> {check})")
    return packed.__class__(scene, seeds, state.set(step=jnp.zeros_like(state.step)), mu, kn,
                            ratio, np.full(b, -1, np.int64))
