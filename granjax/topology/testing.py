"""Small periodic test scenes in host numpy: lattices on the torus and random packings.

Snapshot mappings that :func:`granjax.topology.read_snapshot` reads, made without the DEM
(as ``freud.data`` makes its test systems), for tests, examples and the studies of
``experiments/``::

    from granjax.topology import testing

    snap, graph, faces = testing.analysed(testing.lattice("triangular", 8, 8))
    snap, graph, faces = testing.analysed(testing.random_packing(60, seed=1))
"""

from __future__ import annotations

import numpy as np

from granjax.topology._faces import faces
from granjax.topology._graph import load_bearing_graph
from granjax.topology._snapshot import read_snapshot

#: The kinds of :func:`lattice`.
LATTICES = ("triangular", "rhombic", "square", "sheared-square", "honeycomb")


def pair_contacts(box, positions, cutoff):
    """All pairs closer than ``cutoff`` (array or scalar per pair), brute force over 3x3 images.

    Returns (contacts (M, 2) with i < j, shifts (M, 2)); a pair closer than the cutoff
    through two images (a cell under two cutoffs wide) is listed once per image.
    """
    n = positions.shape[0]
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
    return np.concatenate(contacts), np.concatenate(shifts)


def snapshot_dict(box, positions, radii, contacts, shifts, normal_force=None) -> dict:
    """A snapshot mapping (the keys of :func:`~granjax.topology.read_snapshot`) from arrays:
    unit normal forces unless given, no tangential force, empty metadata."""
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
    """(N, 2) positions moved into the cell ``box`` (columns are the cell vectors)."""
    frac = positions @ np.linalg.inv(box).T
    return (frac - np.floor(frac)) @ box.T


def lattice(kind, nx, ny, jitter=0.02, seed=0, a=1.0, bond=1.2) -> dict:
    """A periodic lattice of disks of diameter ``a`` with jittered sites, as a snapshot
    mapping; contacts are the lattice bonds (centre distance < ``bond`` × a).

    Args:
      kind: "triangular" (rectangular cell; ny even), "rhombic" (triangular lattice in a
        skewed 60-degree cell), "square", "sheared-square" (square lattice in a cell sheared
        by 2a), "honeycomb" (skewed cell; nx, ny multiples of 3).
      nx, ny: sites along the two cell vectors.
      jitter: uniform displacement of each site coordinate, at most ``jitter`` × a.
      seed: of the jitter.
      a: lattice spacing, length units.
      bond: contact cutoff in units of a.

    Raises:
      ValueError: an unknown kind, or nx, ny that the kind does not allow.
    """
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    if kind == "triangular":
        if ny % 2:
            raise ValueError(f"lattice: ny = {ny} must be even for a triangular lattice")
        box = np.array([[nx * a, 0.0], [0.0, ny * a * np.sqrt(3) / 2]])
        pos = np.stack([(i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2], 1)
    elif kind in ("rhombic", "honeycomb"):
        a1, a2 = np.array([a, 0.0]), np.array([a / 2, a * np.sqrt(3) / 2])
        box = np.stack([nx * a1, ny * a2], 1)
        pos = i[:, None] * a1 + j[:, None] * a2
        if kind == "honeycomb":
            if nx % 3 or ny % 3:
                raise ValueError(f"lattice: nx, ny = {nx}, {ny} must be multiples of 3 for a "
                                 "honeycomb lattice")
            keep = (i - j) % 3 != 0
            pos = pos[keep]
    elif kind == "square":
        box = np.diag([nx * a, ny * a])
        pos = np.stack([i * a, j * a], 1).astype(float)
    elif kind == "sheared-square":
        box = np.array([[nx * a, 2 * a], [0.0, ny * a]])
        pos = np.stack([i * a, j * a], 1).astype(float)
    else:
        raise ValueError(f"lattice: kind = {kind!r}, expected one of {LATTICES}")
    pos = pos + jitter * a * rng.uniform(-1, 1, pos.shape)
    pos = wrap(box, pos + 0.1 * a)
    contacts, shifts = pair_contacts(box, pos, bond * a)
    return snapshot_dict(box, pos, np.full(pos.shape[0], 0.5 * a), contacts, shifts)


def random_packing(n=60, seed=0, phi=0.84, size_ratio=1.4, iterations=400,
                   overlap=1.002) -> dict:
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
    """(Snapshot, ContactGraph, Faces) of a snapshot mapping: read, load-bearing graph at
    ``force_tol``, faces."""
    snap = read_snapshot(snapshot_mapping)
    graph = load_bearing_graph(snap, force_tol=force_tol)
    return snap, graph, faces(graph)
