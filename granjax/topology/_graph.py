"""The load-bearing contact graph: force threshold, iterated rattler removal, largest component."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granjax.topology._snapshot import Snapshot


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
        i, j = self.edges.T
        return self.positions[j] + self.shifts @ self.box.T - self.positions[i]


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


def load_bearing_graph(snapshot: Snapshot, force_tol: float = 0.0) -> ContactGraph:
    """Extracts the load-bearing graph (DESIGN.md "Topology").

    1. contacts with ``normal_force > force_tol`` (default 0: every contact that carries force);
    2. particles with fewer than two of those contacts are removed, repeatedly (rattlers: zero
       or one contact; removing one can make a neighbour a rattler);
    3. only the largest connected component is kept (the spanning network, by number of
       particles; ties broken deterministically by component label). Particles of the
       other components are islands and count with the rattlers in ``rattler_fraction``.

    Args:
      snapshot: a validated :class:`~granjax.topology.Snapshot`.
      force_tol: normal-force threshold in the snapshot's force units, >= 0.

    Returns:
      The :class:`ContactGraph`.

    Raises:
      ValueError: if ``force_tol`` is negative or not finite.
    """
    if not np.isfinite(force_tol) or force_tol < 0:
        raise ValueError(f"force_tol: {force_tol!r}, expected a finite value >= 0")
    n = snapshot.num_particles
    keep = snapshot.normal_force > force_tol
    alive = np.ones(n, dtype=bool)
    contacts = snapshot.contacts
    while True:
        keep &= alive[contacts[:, 0]] & alive[contacts[:, 1]]
        degree = np.bincount(contacts[keep].ravel(), minlength=n)
        drop = alive & (degree < 2)
        if not drop.any():
            break
        alive &= ~drop
    rattlers = ~alive
    label = _components(n, contacts[keep])
    islands = np.zeros(n, dtype=bool)
    if alive.any():
        sizes = np.bincount(label[alive], minlength=n)
        biggest = int(np.argmax(sizes))
        islands = alive & (label != biggest)
        alive &= label == biggest
        keep &= alive[contacts[:, 0]]
    node_particles = np.flatnonzero(alive)
    compact = np.full(n, -1, dtype=np.int64)
    compact[node_particles] = np.arange(node_particles.size)
    contact_index = np.flatnonzero(keep)
    edges = compact[contacts[contact_index]].reshape(-1, 2)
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
