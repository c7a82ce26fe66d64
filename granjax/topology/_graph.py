"""The load-bearing contact graph: force threshold, iterated rattler removal, largest component."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granjax.topology._snapshot import Snapshot, branch_vectors


@dataclass(frozen=True)
class ContactGraph:
    """The load-bearing particle graph of one snapshot on the torus.

    Nodes are the load-bearing particles, numbered compactly ``0 .. num_nodes - 1``
    (``node_particles`` maps them back to snapshot indices); edges are load-bearing contacts.

    Attributes:
      box: (2, 2) float, cell matrix H (columns are cell vectors), length units.
      positions: (num_nodes, 2) float, centres of the load-bearing particles.
      node_particles: (num_nodes,) int, snapshot index of each node.
      edges: (M, 2) int, node indices (i, j) of each load-bearing contact.
      shifts: (M, 2) int, image offsets: branch i->j = positions[j] + H @ shift - positions[i].
      contact_index: (M,) int, row of each edge in the snapshot's ``contacts``.
      num_particles: all particles of the snapshot (load-bearing or not).
      rattlers: (num_particles,) bool, removed by the iterated fewer-than-two-contacts rule.
      islands: (num_particles,) bool, kept by that rule but outside the largest component.
      coordination: (num_nodes,) int, load-bearing contacts n of each node (>= 2).
    """

    box: np.ndarray
    positions: np.ndarray
    node_particles: np.ndarray
    edges: np.ndarray
    shifts: np.ndarray
    contact_index: np.ndarray
    num_particles: int
    rattlers: np.ndarray
    islands: np.ndarray
    coordination: np.ndarray

    @property
    def num_nodes(self) -> int:
        """N, load-bearing particles."""
        return int(self.node_particles.shape[0])

    @property
    def num_edges(self) -> int:
        """M, load-bearing contacts."""
        return int(self.edges.shape[0])

    @property
    def load_bearing(self) -> np.ndarray:
        """(num_particles,) bool, particles that are nodes of the graph."""
        mask = np.zeros(self.num_particles, dtype=bool)
        mask[self.node_particles] = True
        return mask

    @property
    def rattler_fraction(self) -> float:
        """Fraction of particles that are not load-bearing (rattlers and islands together)."""
        if self.num_particles == 0:
            return 0.0
        return 1.0 - self.num_nodes / self.num_particles

    @property
    def mean_coordination(self) -> float:
        """n̄ = 2M / N (paper Eq. CoordValence), NaN for an empty graph."""
        return 2.0 * self.num_edges / self.num_nodes if self.num_nodes else float("nan")

    @property
    def branch(self) -> np.ndarray:
        """(M, 2) float, branch vectors i->j, length units."""
        return branch_vectors(self.box, self.positions, self.edges, self.shifts)


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    """Connected-component labels (the smallest node index of each node's component),
    vectorised.

    Each sweep hooks the label of each edge's larger-labelled end onto the smaller label, then
    follows labels of labels until every label is its own (pointer jumping); labels only
    decrease and stay node indices of the component, so when a sweep changes nothing every
    edge joins equal labels and each is the component's smallest node. O(log N) sweeps.
    """
    label = np.arange(n)
    if edges.shape[0] == 0:
        return label
    i, j = edges.T
    while True:
        li, lj = label[i], label[j]
        new = label.copy()
        np.minimum.at(new, li, lj)
        np.minimum.at(new, lj, li)
        while True:
            jumped = new[new]
            if np.array_equal(jumped, new):
                break
            new = jumped
        if np.array_equal(new, label):
            return label
        label = new


#: The contact rules of :func:`load_bearing_graph`.
CONTACT_RULES = ("force", "overlap")


def load_bearing_graph(snapshot: Snapshot, force_tol: float = 0.0, *, contacts: str = "force",
                       gap: float = 0.0, min_contacts: int = 2, iterate: bool = True,
                       largest_component: bool = True) -> ContactGraph:
    """Extracts the load-bearing graph (the docs' design page, "Topology").

    The default census:

    1. contacts with ``normal_force > force_tol`` (default 0: every contact that carries force);
    2. particles with fewer than two of those contacts are removed, repeatedly (rattlers: zero
       or one contact; removing one can make a neighbour a rattler);
    3. only the largest connected component is kept (the spanning network, by number of
       particles; ties broken deterministically by component label). Particles of the
       other components are islands and count with the rattlers in ``rattler_fraction``.

    The keyword options give the census variants: ``contacts="overlap"`` counts a snapshot
    contact when the disks overlap geometrically, or lie within ``gap`` of touching
    (r_i + r_j − |branch| > −gap; near pairs missing from the snapshot's contact list are
    added by :func:`with_near_pairs`); ``iterate=False`` applies rule 2 once;
    ``min_contacts`` is rule 2's threshold (0 keeps every particle); ``largest_component=False``
    drops rule 3 (no islands).

    Args:
      snapshot: a validated :class:`~granjax.topology.Snapshot`.
      force_tol: normal-force threshold in the snapshot's force units, >= 0 (rule "force").
      contacts: "force" or "overlap".
      gap: surface gap, length units, >= 0, within which rule "overlap" counts a contact.
      min_contacts: rule 2's threshold, an integer >= 0.
      iterate: repeat rule 2 until no particle is removed.
      largest_component: apply rule 3.

    Returns:
      The :class:`ContactGraph`.

    Raises:
      ValueError: if ``force_tol`` or ``gap`` is negative or not finite, ``contacts`` is not a
        rule of :data:`CONTACT_RULES`, or ``min_contacts`` is negative.
    """
    if not np.isfinite(force_tol) or force_tol < 0:
        raise ValueError(f"force_tol: {force_tol!r}, expected a finite value >= 0")
    if contacts not in CONTACT_RULES:
        raise ValueError(f"contacts: {contacts!r}, expected one of {CONTACT_RULES}")
    if not np.isfinite(gap) or gap < 0:
        raise ValueError(f"gap: {gap!r}, expected a finite value >= 0 (length units)")
    if int(min_contacts) != min_contacts or min_contacts < 0:
        raise ValueError(f"min_contacts: {min_contacts!r}, expected an integer >= 0")
    n = snapshot.num_particles
    pairs = snapshot.contacts
    if contacts == "force":
        keep = snapshot.normal_force > force_tol
    else:
        r = np.asarray(snapshot.radii, float)
        dist = np.linalg.norm(snapshot.branch, axis=1) if pairs.shape[0] else np.zeros(0)
        keep = r[pairs[:, 0]] + r[pairs[:, 1]] - dist > -gap
    alive = np.ones(n, dtype=bool)
    while True:
        keep &= alive[pairs[:, 0]] & alive[pairs[:, 1]]
        degree = np.bincount(pairs[keep].ravel(), minlength=n)
        drop = alive & (degree < min_contacts)
        if not drop.any():
            break
        alive &= ~drop
        if not iterate:
            keep &= alive[pairs[:, 0]] & alive[pairs[:, 1]]
            break
    rattlers = ~alive
    islands = np.zeros(n, dtype=bool)
    if largest_component and alive.any():
        label = _components(n, pairs[keep])
        sizes = np.bincount(label[alive], minlength=n)
        biggest = int(np.argmax(sizes))
        islands = alive & (label != biggest)
        alive &= label == biggest
        keep &= alive[pairs[:, 0]]
    node_particles = np.flatnonzero(alive)
    compact = np.full(n, -1, dtype=np.int64)
    compact[node_particles] = np.arange(node_particles.size)
    contact_index = np.flatnonzero(keep)
    edges = compact[pairs[contact_index]].reshape(-1, 2)
    coordination = np.bincount(edges.ravel(), minlength=node_particles.size)
    return ContactGraph(
        box=snapshot.box,
        positions=snapshot.positions[node_particles],
        node_particles=node_particles,
        edges=edges,
        shifts=snapshot.shifts[contact_index].reshape(-1, 2),
        contact_index=contact_index,
        num_particles=n,
        rattlers=rattlers,
        islands=islands,
        coordination=coordination,
    )


def with_near_pairs(snapshot: Snapshot, gap: float) -> Snapshot:
    """The snapshot with every pair of disks within ``gap`` of touching added as a contact
    (normal and tangential force 0), for :func:`load_bearing_graph`'s ``contacts="overlap"``.

    Pairs are found by brute force over the nearest images (fractional offsets rounded, then
    ±1 in each cell direction), O(N²): for snapshots of up to a few thousand disks.

    Args:
      snapshot: a validated :class:`~granjax.topology.Snapshot`.
      gap: surface gap, length units, >= 0: pairs with r_i + r_j − |branch| > −gap are added.

    Returns:
      A :class:`~granjax.topology.Snapshot` whose first ``snapshot.num_contacts`` contacts
      are the original ones, in order.

    Raises:
      ValueError: ``gap`` negative or not finite.
    """
    import dataclasses

    if not np.isfinite(gap) or gap < 0:
        raise ValueError(f"gap: {gap!r}, expected a finite value >= 0 (length units)")
    h = np.asarray(snapshot.box, float)
    x = np.asarray(snapshot.positions, float)
    r = np.asarray(snapshot.radii, float)
    n = x.shape[0]
    frac = x @ np.linalg.inv(h).T
    i, j = np.triu_indices(n, k=1)
    base = -np.round(frac[j] - frac[i])
    have = {(int(a), int(b), int(c), int(d)) for (a, b), (c, d) in
            zip(snapshot.contacts, snapshot.shifts, strict=True)}
    add_pairs, add_shifts = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            sh = base + np.array([dx, dy])
            br = x[j] + sh @ h.T - x[i]
            near = r[i] + r[j] - np.linalg.norm(br, axis=1) > -gap
            for a, b, (c, d) in zip(i[near], j[near], sh[near].astype(np.int64), strict=True):
                key = (int(a), int(b), int(c), int(d))
                if key not in have:
                    have.add(key)
                    add_pairs.append((a, b))
                    add_shifts.append((c, d))
    if not add_pairs:
        return snapshot
    k = len(add_pairs)
    return dataclasses.replace(
        snapshot,
        contacts=np.concatenate([snapshot.contacts, np.asarray(add_pairs, np.int64)]),
        shifts=np.concatenate([snapshot.shifts, np.asarray(add_shifts, np.int64)]),
        normal_force=np.concatenate([snapshot.normal_force, np.zeros(k)]),
        tangential_force=np.concatenate([snapshot.tangential_force, np.zeros(k)]))
