"""Test helpers for the topology tests: lattices on the torus and small random packings.

Everything is host numpy and small; the packings are made here (not by the DEM) so that the
topology tests do not depend on it.
"""

from __future__ import annotations

import numpy as np

from granjax import topology


def pair_contacts(box, positions, cutoff):
    """All pairs closer than ``cutoff`` (array or scalar per pair), brute force over 3x3 images.

    Returns (contacts (M, 2) with i < j, shifts (M, 2)); a pair can touch through two images
    only in tiny cells, which the callers avoid.
    """
    n = positions.shape[0]
    inv = np.linalg.inv(box)
    cut = np.broadcast_to(np.asarray(cutoff, dtype=float), (n, n))
    contacts, shifts = [], []
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            s = np.array([sx, sy])
            d = positions[None, :, :] + box @ s - positions[:, None, :]
            dist = np.linalg.norm(d, axis=-1)
            i, j = np.nonzero(dist < cut)
            keep = i < j
            contacts.append(np.stack([i[keep], j[keep]], 1))
            shifts.append(np.tile(s, (keep.sum(), 1)))
    del inv
    return np.concatenate(contacts), np.concatenate(shifts)


def snapshot_dict(box, positions, radii, contacts, shifts, normal_force=None):
    m = contacts.shape[0]
    return {
        "box": np.asarray(box, float),
        "positions": np.asarray(positions, float),
        "radii": np.asarray(radii, float),
        "contacts": np.asarray(contacts, np.int64).reshape(-1, 2),
        "shifts": np.asarray(shifts, np.int64).reshape(-1, 2),
        "normal_force": np.ones(m) if normal_force is None else np.asarray(normal_force, float),
        "tangential_force": np.zeros(m),
        "meta": "{}",
    }


def wrap(box, positions):
    frac = positions @ np.linalg.inv(box).T
    return (frac - np.floor(frac)) @ box.T


def lattice(kind, nx, ny, jitter=0.02, seed=0, a=1.0):
    """A periodic lattice with jittered sites; contacts are the lattice bonds (distance < 1.2 a).

    kind: "triangular" (rectangular cell), "rhombic" (triangular lattice in a skewed
    60-degree cell), "square", "sheared-square" (square lattice in a cell sheared by 2a),
    "honeycomb" (skewed cell; nx, ny multiples of 3).
    """
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    if kind == "triangular":
        assert ny % 2 == 0
        box = np.array([[nx * a, 0.0], [0.0, ny * a * np.sqrt(3) / 2]])
        pos = np.stack([(i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2], 1)
    elif kind in ("rhombic", "honeycomb"):
        a1, a2 = np.array([a, 0.0]), np.array([a / 2, a * np.sqrt(3) / 2])
        box = np.stack([nx * a1, ny * a2], 1)
        pos = i[:, None] * a1 + j[:, None] * a2
        if kind == "honeycomb":
            assert nx % 3 == 0 and ny % 3 == 0
            keep = (i - j) % 3 != 0
            pos = pos[keep]
    elif kind == "square":
        box = np.diag([nx * a, ny * a])
        pos = np.stack([i * a, j * a], 1).astype(float)
    elif kind == "sheared-square":
        box = np.array([[nx * a, 2 * a], [0.0, ny * a]])
        pos = np.stack([i * a, j * a], 1).astype(float)
    else:
        raise ValueError(kind)
    pos = pos + jitter * a * rng.uniform(-1, 1, pos.shape)
    pos = wrap(box, pos + 0.1 * a)
    contacts, shifts = pair_contacts(box, pos, 1.2 * a)
    return snapshot_dict(box, pos, np.full(pos.shape[0], 0.5 * a), contacts, shifts)


def random_packing(n=60, seed=0, phi=0.84, size_ratio=1.4, iterations=400, overlap=1.002):
    """A small dense bidisperse packing in a periodic square cell, numpy only.

    Random disks are relaxed by repeated overlap removal (soft repulsion, gradient steps on
    the squared overlap) at a target area fraction above jamming; contacts are then the pairs
    closer than ``overlap`` times the radii sum, and normal forces their overlaps (so some are
    tiny). Radii: half small (d = 1) and half large (d = size_ratio).
    """
    rng = np.random.default_rng(seed)
    d = np.where(np.arange(n) % 2 == 0, 1.0, size_ratio)
    r = d / 2
    side = np.sqrt(np.sum(np.pi * r**2) / phi)
    box = np.diag([side, side])
    pos = rng.uniform(0, side, (n, 2))
    rsum = r[:, None] + r[None, :]
    for _ in range(iterations):
        dx = pos[None, :, :] - pos[:, None, :]
        dx -= side * np.round(dx / side)
        dist = np.linalg.norm(dx, axis=-1) + np.eye(n)
        ov = np.clip(rsum - dist, 0, None) * (1 - np.eye(n))
        push = (ov / dist)[:, :, None] * dx
        pos = pos - 0.5 * push.sum(axis=1)
        pos = np.mod(pos, side)
    contacts, shifts = pair_contacts(box, pos, rsum * overlap)
    dx = pos[contacts[:, 1]] + shifts @ box.T - pos[contacts[:, 0]]
    gap = rsum[contacts[:, 0], contacts[:, 1]] * overlap - np.linalg.norm(dx, axis=1)
    return snapshot_dict(box, pos, r, contacts, shifts, normal_force=gap)


def analysed(snapshot_mapping, force_tol=0.0):
    snap = topology.read_snapshot(snapshot_mapping)
    graph = topology.load_bearing_graph(snap, force_tol=force_tol)
    return snap, graph, topology.faces(graph)
