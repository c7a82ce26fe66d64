"""The rattler-census options of granjax.topology.load_bearing_graph on a hand-built scene
whose every variant has a known count (16 disks of radius 0.5, no wrapping)."""

from __future__ import annotations

import numpy as np
import pytest

from granjax import topology

S = 0.999  # centre spacing of touching disks: overlap 1e-3


def _scene() -> dict:
    gap_d = 1.0 + 5e-4  # disk 11's distance from disks 0 and 1: a surface gap of 5e-4
    pos = [
        (0, 0), (S, 0), (2 * S, 0), (0, S), (S, S), (2 * S, S),      # 0-5: the network
        (6, 6), (6 + S, 6), (6 + S / 2, 6 + S * np.sqrt(3) / 2),     # 6-8: a triangle
        (3 * S, 0), (4 * S, 0),                                      # 9-10: a chain off 2
        (S / 2, -np.sqrt(gap_d ** 2 - (S / 2) ** 2)),                # 11: near 0 and 1
        (12, 2), (12 + S, 2), (12, 2 + S), (12 + S, 2 + S),          # 12-15: a square
    ]
    pos = np.asarray(pos, float) + 3.0
    n = len(pos)
    i, j = np.triu_indices(n, 1)
    touch = np.linalg.norm(pos[j] - pos[i], axis=1) < 1.0
    contacts = np.stack([i[touch], j[touch]], 1)
    fn = np.ones(len(contacts))
    fn[(contacts[:, 0] == 6) & (contacts[:, 1] == 7)] = 0.0  # touching, no force
    return {"box": np.diag([20.0, 20.0]), "positions": pos, "radii": np.full(n, 0.5),
            "contacts": contacts, "shifts": np.zeros_like(contacts), "normal_force": fn}


@pytest.fixture(scope="module")
def snap():
    return topology.read_snapshot(_scene())


def test_census_variants_count_what_they_say(snap):
    g = topology.load_bearing_graph(snap)
    # f_n > 0: the triangle loses a contact and is removed whole (iterated), with the chain
    # (10, then 9) and the lone disk 11; the square is an island
    assert g.rattlers.sum() == 6 and g.islands.sum() == 4 and g.rattler_fraction == 10 / 16
    assert topology.load_bearing_graph(snap, largest_component=False).rattler_fraction == 6 / 16
    # one pass: only the disks that start with < 2 contacts (10, 11, 6, 7)
    single = topology.load_bearing_graph(snap, iterate=False, largest_component=False)
    assert np.flatnonzero(single.rattlers).tolist() == [6, 7, 10, 11]
    # geometric overlap keeps the triangle's unloaded contact: the triangle is an island
    ov = topology.load_bearing_graph(snap, contacts="overlap")
    assert ov.rattlers.sum() == 3 and ov.islands.sum() == 7 and ov.rattler_fraction == 10 / 16


def test_near_pairs_and_gap_tolerance(snap):
    assert topology.with_near_pairs(snap, 1e-4) is snap  # no pair within 1e-4 of touching
    near = topology.with_near_pairs(snap, 1e-3)
    assert near.num_contacts == snap.num_contacts + 2
    np.testing.assert_array_equal(near.contacts[: snap.num_contacts], snap.contacts)
    assert sorted(map(tuple, near.contacts[snap.num_contacts:].tolist())) == [(0, 11), (1, 11)]
    g = topology.load_bearing_graph(near, contacts="overlap", gap=1e-3)
    assert g.load_bearing[11] and g.rattler_fraction == 9 / 16  # 11 joins the network
    g4 = topology.load_bearing_graph(near, contacts="overlap", gap=1e-4)
    assert not g4.load_bearing[11] and g4.rattler_fraction == 10 / 16
    # every particle a node: the neighbour sets of the deficit variants
    everything = topology.load_bearing_graph(snap, contacts="overlap", min_contacts=0,
                                             largest_component=False)
    assert everything.num_nodes == 16 and everything.num_edges == snap.num_contacts


@pytest.mark.parametrize("kw, word", [({"contacts": "touch"}, "contacts"), ({"gap": -1.0}, "gap"),
                                      ({"min_contacts": -1}, "min_contacts")])
def test_census_options_are_checked(snap, kw, word):
    with pytest.raises(ValueError, match=word):
        topology.load_bearing_graph(snap, **kw)
    with pytest.raises(ValueError, match="gap"):
        topology.with_near_pairs(snap, float("nan"))
