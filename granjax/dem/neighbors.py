"""Space and neighbors from jax-md, with the pieces jax-md leaves to us.

- Positions are fractional (``space.periodic_general(..., fractional_coordinates=True)``), so
  the cell H = diag(Lx, Ly) may change every step; the box is passed at every call (jax-md
  #271: fractional vs Cartesian units). The cell stays diagonal, so the minimum image is exact
  while both sides exceed twice the list radius (jax-md #200 concerns sheared cells).
- ``partition.neighbor_list`` in the OrderedSparse format (pairs i < j) is built with
  ``dr_threshold = 0`` so that its ``update`` always rebuilds: the decision to rebuild is ours,
  per assembly, and includes the cell's strain since the last build, which jax-md's own check
  misses (DESIGN.md). A rebuild is needed when
  ``2 max|H (s - s_ref)| + max|L / L_ref - 1| (cutoff + skin) > skin``.
- After each rebuild the pairs are sorted by (i, j), so that the list content in the touching
  range does not depend on when it was built; the tangential history is carried over by
  matching (i, j) ids, never lost.
- Lists are allocated on the host, outside jit and vmap (jax-md #101), from one
  ``neighbor_list()`` object, with a capacity shared by the batch; overflow bits
  (``error.code & 7``; bit 8 MALFORMED_BOX is set by jax-md even for a valid box) are checked
  by the host, which reallocates or stops.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space

#: Overflow bits of jax-md's PartitionErrorCode that we act on (neighbor list overflow,
#: cell list overflow, cell size too small).
OVERFLOW_BITS = 1 | 2 | 4


class NeighborSpec(NamedTuple):
    """Static shape of a neighbor list (what a checkpoint needs to rebuild the same one).

    Attributes:
      capacity: pair slots of jax-md's build (its ``max_occupancy``).
      cell_list_capacity: particles per cell, or -1 when no cell list is used.
      cell_size: fractional cell size, or -1.0 when no cell list is used.
      pair_capacity: pair slots C kept after the per-pair filter (:func:`rebuild`); -1 (a
        checkpoint from before the filter) means ``capacity``.
    """

    capacity: int
    cell_list_capacity: int
    cell_size: float
    pair_capacity: int = -1

    @property
    def slots(self) -> int:
        """The pair slots C of the stored list."""
        return self.capacity if self.pair_capacity < 0 else self.pair_capacity


def make_space():
    """``(displacement_fn, shift_fn)`` of jax-md's periodic_general in fractional coordinates."""
    return space.periodic_general(jnp.eye(2), fractional_coordinates=True)


def make_neighbor_fns(displacement_fn, list_radius: float, capacity_multiplier: float = 1.25):
    """One jax-md ``neighbor_list`` object (OrderedSparse, always-rebuild update)."""
    return partition.neighbor_list(
        displacement_fn,
        jnp.eye(2),
        list_radius,
        dr_threshold=0.0,
        capacity_multiplier=capacity_multiplier,
        fractional_coordinates=True,
        format=partition.NeighborListFormat.OrderedSparse,
    )


def box_matrix(box: jnp.ndarray) -> jnp.ndarray:
    """(2,) side lengths -> (2, 2) cell matrix H = diag(Lx, Ly)."""
    return jnp.diag(box)


def wrap(position: jnp.ndarray) -> jnp.ndarray:
    """Fractional coordinates into [0, 1) (mod may round a tiny negative up to exactly 1)."""
    s = jnp.mod(position, 1.0)
    return jnp.where(s >= 1.0, s - 1.0, s)


def canonical_order(idx: jnp.ndarray, n: int) -> jnp.ndarray:
    """Sort the (2, C) pair list by (i, j); padding pairs (= n) go last."""
    key = idx[0].astype(jnp.int64 if jax.config.jax_enable_x64 else jnp.int32) * (n + 1) + idx[1]
    order = jnp.argsort(key, stable=True)
    return idx[:, order]


def carry_history(old_idx, old_values, new_idx, n: int):
    """Values aligned with ``old_idx`` re-aligned with ``new_idx`` by matching (i, j) ids.

    Args:
      old_idx: (2, C_old) int pairs (padding = n).
      old_values: (C_old, ...) per-pair values (e.g. the tangential spring).
      new_idx: (2, C_new) int pairs.
      n: number of particles.

    Returns:
      (C_new, ...) values; zero for pairs new to the list and for padding.
    """
    itype = jnp.int64 if jax.config.jax_enable_x64 else jnp.int32
    key_old = old_idx[0].astype(itype) * (n + 1) + old_idx[1]
    key_new = new_idx[0].astype(itype) * (n + 1) + new_idx[1]
    order = jnp.argsort(key_old, stable=True)
    sorted_old = key_old[order]
    pos = jnp.clip(jnp.searchsorted(sorted_old, key_new), 0, key_old.shape[0] - 1)
    found = (sorted_old[pos] == key_new) & (new_idx[0] < n) & (new_idx[1] < n)
    picked = old_values[order[pos]]
    mask = found.reshape(found.shape + (1,) * (old_values.ndim - 1))
    return jnp.where(mask, picked, jnp.zeros_like(picked))


def needs_rebuild(position, box, reference_position, reference_box, cutoff, skin):
    """Per-assembly rebuild test including the cell strain since the last build.

    Args:
      position, reference_position: (N, 2) fractional, now and at the last build.
      box, reference_box: (2,) side lengths now and at the last build.
      cutoff: largest contact distance; skin: list radius minus cutoff.

    Returns:
      bool scalar.
    """
    ds = position - reference_position
    ds = ds - jnp.round(ds)
    # component by component: a sum over the trailing axis of 2 becomes a slow library
    # reduction on XLA's CPU (16 us of a grouped step, measured); the same arithmetic
    dx, dy = ds[..., 0] * box[..., 0:1], ds[..., 1] * box[..., 1:2]
    disp = jnp.sqrt(jnp.max(dx * dx + dy * dy, axis=-1))
    strain = jnp.max(jnp.abs(box / reference_box - 1))
    return 2 * disp + strain * (cutoff + skin) > skin


def pair_filter(idx, position, box, radius, skin):
    """(C,) bool: valid pairs closer than their own contact distance plus the skin,
    ``|l| < r_i + r_j + skin``.

    jax-md lists every pair within the one list radius (the largest contact distance plus the
    skin); a pair of small disks can touch only at 1.0, not 1.5, so about a third of those
    pairs can never touch before the next rebuild. The rebuild criterion
    (:func:`needs_rebuild`) guarantees it: a pair farther than r_i + r_j + skin at the build
    comes within r_i + r_j only after 2 max|displacement| + strain (r_i + r_j + skin) > skin,
    and the criterion, with the larger cutoff + skin, rebuilds before that.
    """
    n = position.shape[0]
    i, j = idx[0], idx[1]
    take = lambda x, k: jnp.take(x, k, axis=0, mode="clip")  # noqa: E731
    d = space.periodic_displacement(1.0, take(position, j) - take(position, i)) * box
    reach = take(radius, i) + take(radius, j) + skin
    return (i < n) & (j < n) & (jnp.sum(d * d, axis=-1) < reach * reach)


def rebuild(neighbor_fns, nbrs, position, box, n: int, radius=None, skin=None):
    """Rebuild one assembly's list in canonical (i, j) order.

    Args:
      neighbor_fns, nbrs: the jax-md object and the list to rebuild (its static capacities).
      position: (N, 2) fractional; box: (2,) side lengths; n: N.
      radius: (N,) radii and ``skin``: with both, keep only the pairs of
        :func:`pair_filter`, in the list's own number of slots (``nbrs.idx.shape[1]``, fewer
        than jax-md's); more pairs than slots set jax-md's overflow bit. Without them, every
        pair of jax-md's build is kept.
    """
    new = neighbor_fns.update(position, nbrs, box=box_matrix(box))
    if radius is None:
        return dataclasses.replace(new, idx=canonical_order(new.idx, n))
    keep = pair_filter(new.idx, position, box, radius, skin)
    slots = nbrs.idx.shape[-1]
    idx = canonical_order(jnp.where(keep[None], new.idx, n), n)
    if idx.shape[-1] < slots:  # more slots than jax-md's buffer (a tight spec in tests)
        idx = jnp.pad(idx, ((0, 0), (0, slots - idx.shape[-1])), constant_values=n)
    idx = idx[:, :slots]
    err = new.error.update(partition.PartitionErrorCode.NEIGHBOR_LIST_OVERFLOW,
                           jnp.sum(keep) > slots)
    return dataclasses.replace(new, idx=idx, error=err)


def _template(neighbor_fns, position, side: float, list_radius: float,
              spec: NeighborSpec | None):
    """Allocate one list on the host for a square cell of ``side``; with ``spec``, force its
    static capacities to ``spec`` (the cell size is reproduced through the allocation box)."""
    if spec is not None:
        if spec.cell_size > 0:
            side = (round(1.0 / spec.cell_size) + 0.5) * list_radius
        else:
            side = 2.5 * list_radius  # fewer than 3 cells per side: jax-md uses all pairs
    alloc_box = jnp.diag(jnp.asarray([side, side], dtype=position.dtype))
    nbrs = neighbor_fns.allocate(position, box=alloc_box)
    if spec is None:
        return nbrs
    return dataclasses.replace(
        nbrs,
        idx=jnp.full((2, spec.slots), position.shape[0], dtype=nbrs.idx.dtype),
        max_occupancy=spec.capacity,
        cell_list_capacity=spec.cell_list_capacity if spec.cell_size > 0 else None,
    )


def spec_of(nbrs) -> NeighborSpec:
    """The :class:`NeighborSpec` of one (unbatched, or any slice of a stacked) list."""
    slots = int(nbrs.idx.shape[-1])
    if nbrs.cell_list_fn is None:
        return NeighborSpec(int(nbrs.max_occupancy), -1, -1.0, slots)
    return NeighborSpec(int(nbrs.max_occupancy), int(nbrs.cell_list_capacity),
                        float(np.asarray(nbrs.cell_size)), slots)


def allocate_batch(neighbor_fns, positions, boxes, list_radius: float, growth: float = 1.0,
                   margin: float = 0.1, spec: NeighborSpec | None = None, radius=None,
                   skin: float | None = None):
    """Allocate a stacked neighbor list for a batch, on the host.

    Each assembly is allocated by jax-md; the batch takes the largest capacities (times
    ``growth``), then every list is rebuilt at that shared capacity (one static shape).

    Args:
      neighbor_fns: from :func:`make_neighbor_fns`.
      positions: (B, N, 2) fractional; boxes: (B, 2) side lengths.
      list_radius: cutoff + skin, length units.
      growth: factor on the capacities (the host raises it after an overflow).
      margin: the cells are sized for a cell side smaller by this fraction, so that
        CELL_SIZE_TOO_SMALL comes later as the cell shrinks (larger cells are valid, slower).
      spec: if given, use exactly this static shape (resume from a checkpoint).
      radius: (B, N) radii and ``skin``: keep only the pairs of :func:`pair_filter` (the
        pair slots sized for them, with jax-md's 1.25 margin times ``growth``); None keeps
        every pair within ``list_radius``.

    Returns:
      (stacked NeighborList, NeighborSpec).
    """
    positions = jnp.asarray(positions)
    boxes = jnp.asarray(boxes)
    b, n = positions.shape[:2]
    filtered = radius is not None
    if filtered:
        radius = jnp.asarray(radius, positions.dtype)
    side = float(np.min(np.asarray(boxes))) * (1.0 - margin)
    if spec is None:
        caps, cell_caps, cell_sizes, kept = [], [], [], []
        for k in range(b):
            nb = _template(neighbor_fns, positions[k], side, list_radius, None)
            s = spec_of(nb)
            caps.append(s.capacity)
            cell_caps.append(s.cell_list_capacity)
            cell_sizes.append(s.cell_size)
            if filtered:
                full = neighbor_fns.update(positions[k], nb, box=box_matrix(boxes[k]))
                kept.append(int(jnp.sum(pair_filter(full.idx, positions[k], boxes[k],
                                                    radius[k], skin))))
        limit = n * (n - 1) // 2
        capacity = int(min(limit, max(8, int(np.ceil(max(caps) * growth)))))
        if min(cell_sizes) > 0:
            cell_size = max(cell_sizes)
            cell_cap = int(np.ceil(max(cell_caps) * growth))
        else:
            cell_size, cell_cap = -1.0, -1
        slots = -1
        if filtered:
            slots = int(min(capacity, max(8, int(np.ceil(max(kept) * 1.25 * growth)))))
        spec = NeighborSpec(capacity, cell_cap, float(cell_size), slots)
    template = _template(neighbor_fns, positions[0], side, list_radius, spec)
    stacked = _stack(template, b)
    if filtered:
        rebuilt = jax.jit(jax.vmap(
            lambda nb, s, L, r: rebuild(neighbor_fns, nb, s, L, n, radius=r, skin=skin)))(
            stacked, positions, boxes, radius)
    else:
        rebuilt = jax.jit(jax.vmap(lambda nb, s, L: rebuild(neighbor_fns, nb, s, L, n)))(
            stacked, positions, boxes)
    return rebuilt, spec


def _stack(template, b: int):
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (b,) + x.shape), template)


def overflow_code(nbrs) -> np.ndarray:
    """(B,) host array of the overflow bits of a stacked list."""
    return np.asarray(nbrs.error.code).astype(np.int64) & OVERFLOW_BITS


def restore(neighbor_fns, positions, list_radius: float, spec: NeighborSpec, idx,
            reference_position):
    """A stacked list with the static shape ``spec`` and the stored arrays (checkpoint)."""
    positions = jnp.asarray(positions)
    template = _template(neighbor_fns, positions[0], 1.0, list_radius, spec)
    b = positions.shape[0]
    stacked = _stack(template, b)
    err = dataclasses.replace(stacked.error, code=jnp.zeros((b,), stacked.error.code.dtype))
    return dataclasses.replace(
        stacked,
        idx=jnp.asarray(idx, dtype=template.idx.dtype),
        reference_position=jnp.asarray(reference_position, dtype=positions.dtype),
        error=err,
    )
