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
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from granjax._jaxmd import partition, space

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


def cell_metric(ra, rb, box=None, **unused):
    """|l| between fractional points of a cell ``box`` (2, 2) (identity if None), upper
    triangular H = [[Lx, t], [0, Ly]] (t = 0: the diagonal cell): the fractional minimum
    image component by component, then l = H d.

    The metric jax-md's cell list is given: from a displacement it would form the distances
    of its candidates (N x 9 cells x capacity, about 10^5 per rebuild at 676 disks) as a
    matrix product and a reduction over a trailing axis of 2, which XLA's CPU backend hands
    to a library kernel, slower than this elementwise form (BENCHMARKS.md).
    With a tilt the component-wise image is the nearest one
    for every pair within the list radius while ``|t| <= Lx / 2`` and
    ``Lx / (1 + |t| / Ly) > 2 (cutoff + skin)`` (the cell-too-small check), which the
    simple-shear cell keeps by flipping to the equivalent lattice (jax-md #200 is the
    general case)."""
    if ra.shape[-1] != 2:
        raise ValueError("cell_metric is two-dimensional")  # jax-md probes other dimensions
    d = space.periodic_displacement(1.0, ra - rb)
    if box is None:
        dx, dy = d[..., 0], d[..., 1]
    else:
        dx = d[..., 0] * box[0, 0] + d[..., 1] * box[0, 1]
        dy = d[..., 1] * box[1, 1]
    return jnp.sqrt(dx * dx + dy * dy)


def make_neighbor_fns(list_radius: float, capacity_multiplier: float = 1.25):
    """One jax-md ``neighbor_list`` object (OrderedSparse, always-rebuild update), searching
    with :func:`cell_metric` (the cell is diagonal, as everywhere in granjax)."""
    return partition.neighbor_list(
        cell_metric,
        jnp.eye(2),
        list_radius,
        dr_threshold=0.0,
        capacity_multiplier=capacity_multiplier,
        fractional_coordinates=True,
        format=partition.NeighborListFormat.OrderedSparse,
    )


def box_matrix(box: jnp.ndarray, tilt=None) -> jnp.ndarray:
    """(2,) side lengths (and the tilt t, length) -> (2, 2) cell matrix H = [[Lx, t], [0, Ly]]
    (diag(Lx, Ly) without a tilt); its columns are the cell vectors."""
    h = jnp.diag(box)
    return h if tilt is None else h.at[0, 1].set(tilt)


def cartesian(d, box, tilt=None):
    """(..., 2) fractional differences -> Cartesian (components (dx, dy)): H d."""
    if tilt is None:
        return d[..., 0] * box[..., 0], d[..., 1] * box[..., 1]
    return d[..., 0] * box[..., 0] + d[..., 1] * tilt, d[..., 1] * box[..., 1]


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


def host_branches(position: np.ndarray, box: np.ndarray, idx: np.ndarray, tilt: float = 0.0):
    """Branch vectors (C, 2) and image shifts (C, 2) int of one assembly's (2, C) pairs, on
    the host (numpy): the minimum image of
    :func:`granjax.dem.integrator.pair_geometry` (l = H (s_j - s_i + k), H = [[Lx, t],
    [0, Ly]]), padding pairs clipped to particle N - 1."""
    n = position.shape[0]
    i, j = np.minimum(idx[0], n - 1), np.minimum(idx[1], n - 1)
    raw = position[j] - position[i]
    wrapped = np.mod(raw + 0.5, 1.0) - 0.5
    shift = np.round(wrapped - raw).astype(np.int32)
    if not tilt:
        return wrapped * box, shift
    h = np.array([[box[0], tilt], [0.0, box[1]]])
    return wrapped @ h.T, shift


def needs_rebuild(position, box, reference_position, reference_box, cutoff, skin,
                  tilt=None, reference_tilt=None):
    """Per-assembly rebuild test including the cell strain since the last build.

    Args:
      position, reference_position: (N, 2) fractional, now and at the last build.
      box, reference_box: (2,) side lengths now and at the last build.
      cutoff: largest contact distance; skin: list radius minus cutoff.
      tilt, reference_tilt: the cell's tilt now and at the last build (None: diagonal).
        The strain term is then a bound on the norm of H H_ref^-1 - I, the largest
        relative side change plus |t - t_ref Lx / Lx_ref| / Ly_ref.

    Returns:
      bool scalar.
    """
    ds = position - reference_position
    ds = ds - jnp.round(ds)
    # component by component: a sum over the trailing axis of 2 becomes a slow library
    # reduction on XLA's CPU (16 us of a grouped step, measured); the same arithmetic
    if tilt is None:
        dx, dy = ds[..., 0] * box[..., 0:1], ds[..., 1] * box[..., 1:2]
    else:
        dx, dy = ds[..., 0] * box[..., 0:1] + ds[..., 1] * tilt, ds[..., 1] * box[..., 1:2]
    disp = jnp.sqrt(jnp.max(dx * dx + dy * dy, axis=-1))
    strain = jnp.max(jnp.abs(box / reference_box - 1))
    if tilt is not None:
        strain = strain + jnp.abs(tilt - reference_tilt * box[0] / reference_box[0]) / (
            reference_box[1])
    return 2 * disp + strain * (cutoff + skin) > skin


def pair_filter(idx, position, box, radius, skin, tilt=None):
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
    d = space.periodic_displacement(1.0, take(position, j) - take(position, i))
    dx, dy = cartesian(d, box, tilt)
    reach = take(radius, i) + take(radius, j) + skin
    # component by component (a reduction over the trailing axis of 2 is a slow library
    # kernel on XLA's CPU, see cell_metric)
    return (i < n) & (j < n) & (dx * dx + dy * dy < reach * reach)


def rebuild(neighbor_fns, nbrs, position, box, n: int, radius=None, skin=None, tilt=None):
    """Rebuild one assembly's list in canonical (i, j) order.

    Args:
      neighbor_fns, nbrs: the jax-md object and the list to rebuild (its static capacities).
      position: (N, 2) fractional; box: (2,) side lengths; n: N.
      radius: (N,) radii and ``skin``: with both, keep only the pairs of
        :func:`pair_filter`, in the list's own number of slots (``nbrs.idx.shape[1]``, fewer
        than jax-md's); more pairs than slots set jax-md's overflow bit. Without them, every
        pair of jax-md's build is kept.
      tilt: the cell's tilt (None: the diagonal cell).
    """
    new = neighbor_fns.update(position, nbrs, box=box_matrix(box, tilt))
    if radius is None:
        return dataclasses.replace(new, idx=canonical_order(new.idx, n))
    keep = pair_filter(new.idx, position, box, radius, skin, tilt)
    slots = nbrs.idx.shape[-1]
    idx = canonical_order(jnp.where(keep[None], new.idx, n), n)
    if idx.shape[-1] < slots:  # more slots than jax-md's buffer (a tight spec in tests)
        idx = jnp.pad(idx, ((0, 0), (0, slots - idx.shape[-1])), constant_values=n)
    idx = idx[:, :slots]
    err = new.error.update(partition.PartitionErrorCode.NEIGHBOR_LIST_OVERFLOW,
                           jnp.sum(keep) > slots)
    return dataclasses.replace(new, idx=idx, error=err)


#: Headroom of the per-step pair slots over the pairs a stage holds when they are sized (the
#: ladder adds up to 6.25 % more); a stage that outgrows them regrows once (one compilation).
SLOT_MARGIN = 1.1


def rung(x: float) -> int:
    """The smallest size >= ``x`` on the fixed ladder of capacities: m 2^e with m in 16..31
    (steps of at most 6.25 %; at least 16). Capacities that grow only on this ladder give a
    bounded number of array shapes, hence of compilations, over a run and across runs."""
    x = max(16, int(np.ceil(x)))
    e = max(0, x.bit_length() - 5)
    m = -(-x // (1 << e))  # ceil
    if m == 32:
        m, e = 16, e + 1
    return int(m << e)


@functools.lru_cache(maxsize=8)
def fns_for(list_radius: float):
    """``(displacement_fn, neighbor_fns)`` shared by every engine of one list radius (a list's
    static update function then matches whichever engine steps it)."""
    displacement_fn, _ = make_space()
    return displacement_fn, make_neighbor_fns(float(list_radius))


def _pair_counts(position: np.ndarray, box: np.ndarray, radius: np.ndarray, list_radius: float,
                 skin: float | None, block: int = 512, tilt: float = 0.0) -> tuple[int, int]:
    """(pairs within ``list_radius``, pairs within r_i + r_j + skin) of one assembly, on the
    host (minimum image, blocks of rows)."""
    n = position.shape[0]
    x = np.asarray(position, np.float64)
    box = np.asarray(box, np.float64)
    h = np.array([[box[0], float(tilt)], [0.0, box[1]]])
    r = np.asarray(radius, np.float64)
    within = kept = 0
    for a in range(0, n, block):
        d = x[None, :, :] - x[a:a + block, None, :]
        d -= np.round(d)
        d = d * box if not tilt else d @ h.T
        d2 = np.einsum("ijk,ijk->ij", d, d)
        upper = np.arange(n)[None, :] > np.arange(a, min(n, a + block))[:, None]
        within += int(np.count_nonzero(upper & (d2 < list_radius**2)))
        if skin is not None:
            reach = r[a:a + block, None] + r[None, :] + skin
            kept += int(np.count_nonzero(upper & (d2 < reach * reach)))
    return within, kept


def stage_spec(positions, boxes, list_radius: float, *, radius=None, skin: float | None = None,
               min_side: float | None = None, density: float = 1.0, growth: float = 1.0,
               margin: float = 0.1, least: NeighborSpec | None = None,
               pairs_per_disk: float = 0.0, tilts=None, tilt_ratio: float = 0.0
               ) -> NeighborSpec:
    """The static list shape for a whole stage, sized on the host from the stage's extreme.

    What costs only at a rebuild is sized generously once: the cells for the smallest cell
    side the stage reaches (``min_side``), jax-md's pair buffer for ``density`` times the
    present number density. The per-step pair slots (``radius`` and ``skin`` given) stay
    tight: :data:`SLOT_MARGIN` x ``growth`` times the pairs of :func:`pair_filter` now, times
    ``density``, rounded up the ladder.
    Every capacity is a :func:`rung` of the fixed ladder, and at least that of ``least``.

    Args:
      positions: (B, N, 2) fractional; boxes: (B, 2) side lengths.
      list_radius: cutoff + skin (length).
      radius: (B, N) radii; skin: the list skin (both or neither).
      min_side: the smallest cell side of the stage (default: the present smallest side
        x (1 - ``margin``)).
      density: the stage's largest number density over the present one (>= 1).
      growth: factor on every capacity (after an overflow).
      least: a spec whose capacities are kept as lower bounds (a regrown list).
      pairs_per_disk: a floor on the filtered pairs per disk the slots are sized for (a
        stage that ends denser than it starts: compaction).
      tilts: (B,) the cells' tilts now (None: diagonal cells).
      tilt_ratio: the largest |t| / Ly the stage reaches: in a tilted cell two points a
        distance R apart are up to R (1 + |t| / Ly) / Lx apart in the fractional x, so the
        cells are sized for the list radius times (1 + ``tilt_ratio``).
    """
    pos = np.asarray(positions, np.float64)
    bx = np.asarray(boxes, np.float64)
    b, n = pos.shape[:2]
    side = float(np.min(bx)) * (1.0 - margin) if min_side is None else float(min_side)
    cells = int(np.floor(side / (list_radius * (1.0 + float(tilt_ratio)))))
    within, kept, fill = [], [], []
    rad = None if radius is None else np.broadcast_to(np.asarray(radius, np.float64), (b, n))
    for k in range(b):
        w, c = _pair_counts(pos[k], bx[k], np.zeros(n) if rad is None else rad[k], list_radius,
                            None if rad is None else skin,
                            tilt=0.0 if tilts is None else float(np.asarray(tilts)[k]))
        within.append(w)
        kept.append(c)
        if cells >= 3:
            cid = np.floor(np.mod(pos[k], 1.0) * cells).astype(np.int64) % cells
            fill.append(int(np.bincount(cid[:, 0] * cells + cid[:, 1]).max()))
    limit = n * (n - 1) // 2
    scale = max(1.0, float(density)) * growth
    capacity = min(limit, rung(max(within) * 1.25 * scale))
    if cells >= 3:
        cell_size, cell_cap = 1.0 / cells, rung(max(fill) * 1.25 * growth)
    else:
        cell_size, cell_cap = -1.0, -1
    dense = max(max(kept) * max(1.0, float(density)), pairs_per_disk * n)
    slots = -1 if rad is None else min(capacity, rung(dense * SLOT_MARGIN * growth))
    if least is not None:
        capacity = max(capacity, least.capacity)
        if least.pair_capacity > 0 and slots > 0:
            slots = max(slots, least.pair_capacity)
        if cell_cap > 0 and least.cell_list_capacity > 0 and cell_size == least.cell_size:
            cell_cap = max(cell_cap, least.cell_list_capacity)
    return NeighborSpec(int(capacity), int(cell_cap), float(cell_size), int(slots))


def _cell_size(cells: int) -> float:
    """The fractional cell size jax-md reads back as exactly ``cells`` cells per side (the
    largest double c with floor(1 / c) = cells: 1 / (1 / k) falls below k for some k)."""
    c = 1.0 / cells
    while np.floor(1.0 / c) < cells:
        c = float(np.nextafter(c, 0.0))
    return c


@functools.lru_cache(maxsize=64)
def template(list_radius: float, spec: NeighborSpec, n: int, dtype: str):
    """One unbatched list of static shape ``spec`` for ``n`` particles (pairs all padding),
    made once per (list radius, spec, n, dtype) from jax-md's own pieces (its cell-list
    functions, and the update function of the list object of ``list_radius``, which a
    rebuild hands on to the list it returns): every list of that shape shares these static
    fields, so compiled functions taking such lists are reused rather than compiled again.
    No array is computed (nothing compiles)."""
    if spec.cell_size > 0:
        cell_size = _cell_size(int(round(1.0 / spec.cell_size)))
        cell_fn = partition.cell_list(1.0, cell_size, 1.25)
        cell_cap = int(spec.cell_list_capacity)
    else:
        cell_size, cell_fn, cell_cap = None, None, None
    return partition.NeighborList(
        np.full((2, spec.slots), n, dtype=np.int32),
        np.zeros((n, 2), dtype),
        partition.PartitionError(np.zeros((), np.uint8)),
        cell_cap, int(spec.capacity), partition.NeighborListFormat.OrderedSparse, cell_size,
        cell_fn, fns_for(float(list_radius))[1].update)


def spec_of(nbrs) -> NeighborSpec:
    """The :class:`NeighborSpec` of one (unbatched, or any slice of a stacked) list."""
    slots = int(nbrs.idx.shape[-1])
    if nbrs.cell_list_fn is None:
        return NeighborSpec(int(nbrs.max_occupancy), -1, -1.0, slots)
    cells = int(np.floor(1.0 / float(np.asarray(nbrs.cell_size))))
    return NeighborSpec(int(nbrs.max_occupancy), int(nbrs.cell_list_capacity), 1.0 / cells,
                        slots)


@functools.partial(jax.jit, static_argnames=("neighbor_fns", "skin"))
def _rebuild_batch(neighbor_fns, stacked, positions, boxes, radius, skin, tilts=None):
    n = positions.shape[1]
    if radius is None:
        return jax.vmap(lambda nb, s, L: rebuild(neighbor_fns, nb, s, L, n))(
            stacked, positions, boxes)
    if tilts is None:
        return jax.vmap(lambda nb, s, L, r: rebuild(neighbor_fns, nb, s, L, n, radius=r,
                                                    skin=skin))(stacked, positions, boxes,
                                                                radius)
    return jax.vmap(lambda nb, s, L, r, t: rebuild(neighbor_fns, nb, s, L, n, radius=r,
                                                   skin=skin, tilt=t))(
        stacked, positions, boxes, radius, tilts)


def allocate_batch(neighbor_fns, positions, boxes, list_radius: float, growth: float = 1.0,
                   margin: float = 0.1, spec: NeighborSpec | None = None, radius=None,
                   skin: float | None = None, min_side: float | None = None,
                   density: float = 1.0, pairs_per_disk: float = 0.0, tilts=None,
                   tilt_ratio: float = 0.0):
    """A stacked neighbor list for a batch, built at one static shape shared by the batch.

    Args:
      neighbor_fns: from :func:`fns_for` (the one object of this list radius).
      positions: (B, N, 2) fractional; boxes: (B, 2) side lengths.
      list_radius: cutoff + skin, length units.
      growth, margin, min_side, density, pairs_per_disk: sizing, see :func:`stage_spec`
        (unused with ``spec``).
      spec: if given, use exactly this static shape (a checkpoint, a stage's spec).
      radius: (B, N) radii and ``skin``: keep only the pairs of :func:`pair_filter` in the
        spec's pair slots; None keeps every pair within ``list_radius``.
      tilts: (B,) the cells' tilts (None: diagonal cells; needs ``radius``); tilt_ratio:
        see :func:`stage_spec`.

    Returns:
      (stacked NeighborList, NeighborSpec).
    """
    positions = jnp.asarray(positions)
    boxes = jnp.asarray(boxes, positions.dtype)
    b, n = positions.shape[:2]
    if spec is None:
        spec = stage_spec(np.asarray(positions), np.asarray(boxes), list_radius,
                          radius=None if radius is None else np.asarray(radius), skin=skin,
                          min_side=min_side, density=density, growth=growth, margin=margin,
                          pairs_per_disk=pairs_per_disk, tilts=tilts, tilt_ratio=tilt_ratio)
    stacked = _stack(template(float(list_radius), spec, n, np.dtype(positions.dtype).name), b)
    if radius is not None:
        radius = jnp.broadcast_to(jnp.asarray(radius, positions.dtype), (b, n))
    if tilts is not None:
        tilts = jnp.asarray(tilts, positions.dtype)
    rebuilt = _rebuild_batch(neighbor_fns, stacked, positions, boxes, radius,
                             None if radius is None else float(skin), tilts)
    return rebuilt, spec


def _stack(template, b: int):
    return jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (b,) + x.shape),
                                  template)


def overflow_code(nbrs) -> np.ndarray:
    """(B,) host array of the overflow bits of a stacked list."""
    return np.asarray(nbrs.error.code).astype(np.int64) & OVERFLOW_BITS


def restore(neighbor_fns, positions, list_radius: float, spec: NeighborSpec, idx,
            reference_position):
    """A stacked list with the static shape ``spec`` and the stored arrays (checkpoint)."""
    positions = np.asarray(positions)
    b, n = positions.shape[:2]
    stacked = _stack(template(float(list_radius), spec, n, positions.dtype.name), b)
    return dataclasses.replace(
        stacked,
        idx=jnp.asarray(idx, dtype=stacked.idx.dtype),
        reference_position=jnp.asarray(reference_position, dtype=positions.dtype),
        error=dataclasses.replace(stacked.error,
                                  code=jnp.zeros((b,), stacked.error.code.dtype)),
    )
