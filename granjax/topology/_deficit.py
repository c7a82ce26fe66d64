"""Deficit angles of the measured neighbour sets (paper Section 3, Model II's geometry)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granjax.topology._graph import ContactGraph
from granjax.topology._snapshot import Snapshot


@dataclass(frozen=True)
class Deficits:
    """Deficit angle of every load-bearing particle of one graph.

    For a particle D0 of radius r0 with contacting neighbours D1 … Dn in angular order
    (counter-clockwise around D0), θ_j is the angle at D0's centre that the adjacent pair
    (Dj, Dj+1) would subtend if the two touched each other and D0 (law of cosines on the
    triangle of radius sums), and the deficit is

    .. math:: \\alpha = 2\\pi - \\sum_{j=1}^{n} \\theta_j,
              \\quad \\cos\\theta_j = \\frac{(r_0+r_j)^2 + (r_0+r_{j+1})^2 - (r_j+r_{j+1})^2}
                                         {2 (r_0+r_j)(r_0+r_{j+1})}

    (the pairs are taken cyclically, so n = 2 gives 2π − 2θ, as Model II's geometric deficit
    of a two-disk set). Not clamped: a neighbour set packed tighter than touching (overlaps)
    can give a slightly negative deficit.

    Attributes:
      node_particles: (N,) int, snapshot index of each load-bearing particle.
      radius: (N,) float, its radius (length units).
      coordination: (N,) int, its load-bearing contacts n (>= 2).
      deficit: (N,) float, radians.
    """

    node_particles: np.ndarray
    radius: np.ndarray
    coordination: np.ndarray
    deficit: np.ndarray

    def mean_by_size(self, rtol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sizes (r,), mean deficit (r,) radians, particles (r,)) per distinct radius."""
        sizes = np.unique(np.round(self.radius / rtol) * rtol) if self.radius.size else (
            np.zeros(0))
        means, counts = [], []
        for s in sizes:
            m = np.abs(self.radius - s) <= rtol * max(1.0, s)
            means.append(self.deficit[m].mean() if m.any() else np.nan)
            counts.append(int(m.sum()))
        return sizes, np.asarray(means, dtype=float), np.asarray(counts, dtype=np.int64)


def deficit_angles(snapshot: Snapshot, graph: ContactGraph) -> Deficits:
    """Deficit angles 2π − Σθ_j of the load-bearing particles (see :class:`Deficits`).

    Args:
      snapshot: the :class:`~granjax.topology.Snapshot` (for the radii).
      graph: its load-bearing graph (:func:`~granjax.topology.load_bearing_graph`); only
        load-bearing contacts count as neighbours.

    Returns:
      :class:`Deficits` aligned with the graph's nodes.

    Raises:
      ValueError: the graph's particle indices do not fit the snapshot.
    """
    radii_all = np.asarray(snapshot.radii, dtype=float)
    nodes = np.asarray(graph.node_particles, dtype=np.int64)
    if nodes.size and nodes.max() >= radii_all.size:
        raise ValueError(f"deficit_angles: graph node particle {int(nodes.max())} is outside "
                         f"the snapshot's {radii_all.size} particles")
    radius = radii_all[nodes]
    n = nodes.size
    if graph.num_edges == 0:
        return Deficits(nodes, radius, np.zeros(n, np.int64), np.full(n, np.nan))
    i, j = np.asarray(graph.edges, dtype=np.int64).T
    branch = graph.branch
    centre = np.concatenate([i, j])
    other = np.concatenate([j, i])
    vec = np.concatenate([branch, -branch])
    angle = np.arctan2(vec[:, 1], vec[:, 0])
    order = np.lexsort((angle, centre))
    centre, other = centre[order], other[order]
    counts = np.bincount(centre, minlength=n)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    # the half-edge after each one around its centre, cyclically
    pos = np.arange(centre.size) - start[centre]
    nxt = start[centre] + (pos + 1) % counts[centre]
    r0 = radius[centre]
    ra = radius[other]
    rb = radius[other[nxt]]
    a, b, c = r0 + ra, r0 + rb, ra + rb
    cos = np.clip((a * a + b * b - c * c) / (2 * a * b), -1.0, 1.0)
    theta = np.arccos(cos)
    total = np.bincount(centre, weights=theta, minlength=n)
    deficit = np.where(counts >= 2, 2 * np.pi - total, np.nan)
    return Deficits(nodes, radius, counts.astype(np.int64), deficit)
