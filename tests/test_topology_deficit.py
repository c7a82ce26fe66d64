"""Deficit angles 2π − Σθ of measured neighbour sets (issue 6), against hand-made answers."""

from __future__ import annotations

import numpy as np
import pytest
from test_topology_support import lattice, snapshot_dict

from granjax import topology


@pytest.mark.parametrize("kind", ["triangular", "rhombic"])
def test_hexagonal_arrangement_has_zero_deficit(kind):
    # six equal disks around each one touch each other: Σθ = 6 · 60° = 2π exactly
    snap = topology.read_snapshot(lattice(kind, 6, 6, jitter=0.0))
    d = topology.deficit_angles(snap, topology.load_bearing_graph(snap))
    assert d.deficit.shape == (36,)
    assert np.all(d.coordination == 6)
    np.testing.assert_allclose(d.deficit, 0.0, atol=1e-12)  # arccos of exact 1/2, rounding only


def test_square_lattice_deficit_is_two_pi_minus_four_sixty_degrees():
    # four equal neighbours: each adjacent pair would subtend 60° if touching -> 2π − 4π/3,
    # whatever the jitter (θ depends on the radii only, not on the measured angles)
    snap = topology.read_snapshot(lattice("square", 6, 6, jitter=0.05, seed=3))
    d = topology.deficit_angles(snap, topology.load_bearing_graph(snap))
    np.testing.assert_allclose(d.deficit, 2 * np.pi / 3, atol=1e-12)
    sizes, means, counts = d.mean_by_size()
    np.testing.assert_allclose(sizes, [0.5])
    np.testing.assert_allclose(means, [2 * np.pi / 3], atol=1e-12)
    assert counts.tolist() == [36]


def test_mixed_neighbours_law_of_cosines():
    # a large disk (r = 0.75) with three neighbours placed counter-clockwise at 0°, 120°, 240°:
    # small (0.5), small, large (0.75); the neighbours are joined in a ring so that the graph is
    # built by hand (a star would lose its leaves as rattlers)
    r0, rs, rl = 0.75, 0.5, 0.75
    box = np.diag([20.0, 20.0])
    c = np.array([10.0, 10.0])
    ang = np.radians([0.0, 120.0, 240.0])
    rad = np.array([rs, rs, rl])
    pos = np.vstack([c, c + (r0 + rad)[:, None] * np.c_[np.cos(ang), np.sin(ang)]])
    radii = np.r_[r0, rad]
    edges = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [2, 3], [3, 1]])
    snap = topology.read_snapshot(
        snapshot_dict(box, pos, radii, edges, np.zeros((6, 2), int)))
    graph = topology.ContactGraph(
        box=box, positions=pos, node_particles=np.arange(4), edges=edges,
        shifts=np.zeros((6, 2), np.int64), contact_index=np.arange(6), num_particles=4,
        rattlers=np.zeros(4, bool), islands=np.zeros(4, bool), coordination=np.full(4, 3))
    d = topology.deficit_angles(snap, graph)
    # by hand: small-small cos θ = 0.68 (47.16°), small-large cos θ = 0.6 (53.13°), twice
    expected = 2 * np.pi - (np.arccos(0.68) + 2 * np.arccos(0.6))
    assert d.coordination[0] == 3
    np.testing.assert_allclose(d.deficit[0], expected, rtol=1e-12)
    assert np.degrees(d.deficit[0]) == pytest.approx(206.58, abs=0.01)
    sizes, means, counts = d.mean_by_size()
    np.testing.assert_allclose(sizes, [0.5, 0.75])
    assert counts.tolist() == [2, 2]
