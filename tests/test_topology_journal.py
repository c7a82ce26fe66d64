"""The lifted journal: hand-worked spiral, Fig. 2b / 2c, round trips, statistics."""

from __future__ import annotations

import numpy as np
import pytest
import test_topology_support as sup
from hypothesis import assume, given
from hypothesis import strategies as st

from granjax import topology
from granjax.topology._faces import _assemble, _rotation


def planar_map(points: dict, edges: list[tuple]) -> topology.Faces:
    """A finite planar map from a straight-line drawing (every face real, the outer one too).

    Built from the same rotation system as :func:`topology.faces` but without the torus: no
    shifts and no Euler check (a planar map has N - M + L = 2).
    """
    names = list(points)
    pos = np.array([points[k] for k in names], float)
    idx = {k: i for i, k in enumerate(names)}
    e = np.array([(idx[a], idx[b]) for a, b in edges])
    origin = e.reshape(-1)
    vec = pos[e[:, 1]] - pos[e[:, 0]]
    vec = np.stack([vec, -vec], 1).reshape(-1, 2)
    rotation = _rotation(origin, np.arctan2(vec[:, 1], vec[:, 0]), len(names))
    inverse = np.empty_like(rotation)
    inverse[rotation] = np.arange(rotation.size)
    twin = np.arange(rotation.size) ^ 1
    shift = np.zeros((rotation.size, 2), np.int64)
    m = _assemble(np.eye(2) * 1e3, pos, origin, twin, inverse[twin], rotation, shift)
    assert len(names) - len(edges) + m.num_faces == 2
    return m


def face_with(m: topology.Faces, nodes: set) -> int:
    return next(f for f in range(m.num_faces) if set(m.origin[m.face_walk(f)].tolist()) == nodes)


def round_trip(j: topology.Journal) -> topology.Journal:
    return topology.encode_patch(topology.decode_journal(j.entries, j.pseudo))


def assert_same(a: topology.Journal, b: topology.Journal):
    np.testing.assert_array_equal(a.entries, b.entries)
    np.testing.assert_array_equal(a.pseudo, b.pseudo)


def test_square_lattice_worked_by_hand():
    # Square lattice (7 x 7, no jitter). The seed is the square whose centroid is nearest the
    # cell centre; its vertex first counter-clockwise from +x is the top-right corner TR (45°).
    # Perimeter TR -> TL -> BL -> BR. Worked by hand (compass directions from the seed):
    #  1 seed (4, 4)
    #  2 N  square across TR->TL: shares 1 edge         (4, 3); terminus: new node above TL
    #  3 NW square across that node -> TL: shares 1      (4, 3); terminus: node left of TL
    #  4 W  square: shares (left of TL)->TL and TL->BL   (4, 2); terminus: node left of BL
    #  5 SW: 1 shared (4, 3); 6 S: 2 shared (4, 2); 7 SE: (4, 3); 8 E: (4, 2); 9 NE: (4, 2)
    #    (NE shares the edge from the node right of TR and the first new edge TR -> above TR.)
    # The ring is closed without a pseudo-face; the nine faces are the 3 x 3 block.
    snap, graph, faces = sup.analysed(sup.lattice("square", 7, 7, jitter=0.0))
    j = topology.lifted_journal(faces)
    expected = [(4, 4), (4, 3), (4, 3), (4, 2), (4, 3), (4, 2), (4, 3), (4, 2), (4, 2)]
    assert [tuple(e) for e in j.entries[:9].tolist()] == expected
    assert not j.pseudo[:9].any()
    centroids = faces.centroid[j.faces[:9]] + j.cells[:9] @ faces.box.T
    offsets = np.round(centroids - centroids[0]).astype(int)
    compass = [(0, 0), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)]
    assert [tuple(o) for o in offsets.tolist()] == compass
    # seed: TR corner of the seed square
    walk = faces.face_walk(j.seed_face)
    corner = faces.node_positions[j.seed_vertex] - faces.centroid[j.seed_face]
    corner -= np.round(corner / 7.0) * 7.0
    assert corner[0] > 0 and corner[1] > 0 and j.seed_vertex in faces.origin[walk]


def _paths(*paths: str) -> list[tuple[str, str]]:
    """The edges of node paths written as "A B C" (A-B, B-C), in order."""
    edges = []
    for path in paths:
        nodes = path.split()
        edges += list(zip(nodes[:-1], nodes[1:], strict=True))
    return edges


# Fig. 2b, condition 2. Seed square P0 P1 P2 P3; the face F below P0->P1 runs P0, P1, n1, P2,
# n2, n3 clockwise from P0: existing, existing, new, existing, new, new (T-T-F-T-...), which
# would strand the triangle T = P1 n1 P2. Expected: pseudo-face (condition 2), then the
# triangle from P1, then F is behind the new terminus n1 (condition 1), then the face G over
# the top.
FIG2B = (
    {"P0": (0, 0), "P1": (1, 0), "P2": (1, 1), "P3": (0, 1), "n1": (2, 0.5), "n2": (1, 3),
     "n3": (-1, -0.5)},
    _paths("P0 P1 P2 P3 P0", "P1 n1 P2 n2 n3 P0"),
    ({0, 1, 2, 3}, "P0"),
    [(4, 4), (2, 1), (3, 2), (2, 1), (5, 3)],
    [topology.REAL, topology.FACE_ORDER, topology.REAL, topology.BEHIND, topology.REAL],
    {1, 2, 4},
)
# Fig. 2c, condition 3. Seed hexagon Q0..Q5; the face F below Q0->Q1 takes the chord Q1-Q4
# around Q2, Q3, so the perimeter from Q0 reads in-F, in-F, not, not, in-F, not
# (T-T-F-F-T-...): condition 3. The pseudo-face moves to Q1, from which the quadrilateral
# Q1 Q2 Q3 Q4 is added (ΔM = 1, the terminus stays at Q1); F then lies behind Q1 (condition
# 1); G = Q4 Q5 Q0 m1 follows. (The hexagon has a notch Q2 Q3 on its right, so that the chord
# Q1-Q4 is straight.)
FIG2C = (
    {"Q0": (0, 0), "Q1": (2, 0), "Q2": (1, 1), "Q3": (1, 2), "Q4": (2, 3), "Q5": (0, 3),
     "m1": (-1, 4)},
    _paths("Q0 Q1 Q2 Q3 Q4 Q5 Q0", "Q1 Q4 m1 Q0"),
    (set(range(6)), "Q0"),
    [(6, 6), (2, 1), (4, 1), (2, 1), (4, 2)],
    [topology.REAL, topology.PERIMETER_ORDER, topology.REAL, topology.BEHIND, topology.REAL],
    {1, 2, 3, 4},
)


@pytest.mark.parametrize(
    "pts, edges, seed, entries, reasons, third", [FIG2B, FIG2C],
    ids=["fig2b_condition_2_strands_a_triangle", "fig2c_condition_3_strands_a_quadrilateral"])
def test_fig2_conditions(pts, edges, seed, entries, reasons, third):
    m = planar_map(pts, edges)
    seed_nodes, seed_vertex = seed
    j = topology.lifted_journal(m, seed=(face_with(m, seed_nodes), list(pts).index(seed_vertex)),
                                num_faces=3)
    assert [tuple(e) for e in j.entries.tolist()] == entries
    assert j.reason.tolist() == reasons
    assert j.faces[2] == face_with(m, third)
    assert_same(round_trip(j), j)


def test_full_lap_of_pseudo_faces_is_an_error():
    # decoder: a seed square then four pseudo-faces is a full lap without progress
    with pytest.raises(ValueError, match="full lap"):
        topology.decode_journal([(4, 4)] + [(2, 1)] * 4, [False] + [True] * 4)
    topology.decode_journal([(4, 4)] + [(2, 1)] * 3, [False] + [True] * 3)  # three are fine
    # encoder: a patch of one face has only its outer face outside, which is never real
    lone = topology.patch_faces(topology.decode_journal([(5, 5)], [False]))
    with pytest.raises(topology.JournalError, match="full lap of 5 pseudo-faces"):
        topology.lifted_journal(lone, seed=(0, 0), num_faces=2)


@pytest.mark.parametrize(
    "entries,pseudo,message",
    [
        ([(2, 1)], [True], "entry 0"),
        ([(4, 3)], [False], "entry 0"),
        ([(4, 4), (4, 4)], [False, False], "entry 1"),
        ([(3, 3), (6, 2)], [False, False], "entry 1"),
        ([(3, 3)], [False, True], "one length"),
    ],
)
def test_decoder_rejects_malformed_journals(entries, pseudo, message):
    with pytest.raises(ValueError, match=message):
        topology.decode_journal(entries, pseudo)


def _lifted_patch_size(faces: topology.Faces, j: topology.Journal) -> tuple[int, int]:
    """Distinct lifted nodes and edges of the faces the encoder added (independent count)."""
    nodes, edges = set(), set()
    for f, cell in zip(j.faces[~j.pseudo].tolist(), j.cells[~j.pseudo].tolist(), strict=True):
        for h in faces.face_walk(f).tolist():
            c = (cell[0] + int(faces.offset[h, 0]), cell[1] + int(faces.offset[h, 1]))
            nodes.add((int(faces.origin[h]), c))
            t = int(faces.twin[h])
            ct = (c[0] + int(faces.shift[h, 0]), c[1] + int(faces.shift[h, 1]))
            edges.add(min((h, c), (t, ct)))
    return len(nodes), len(edges)


@sup.slow_examples(60)
# iterations=150: less relaxed packings, so that some graphs have cut vertices and bridges
@given(case=sup.packing_maps(48, iterations=(150,)), laps=st.sampled_from([1, 2]))
def test_round_trip_random_packings(case, laps):
    faces, seeds = case
    assume(faces is not None)  # a graph that is not cellular is no example, not a pass
    simple = all(
        len(set(faces.origin[faces.face_walk(f)].tolist())) == faces.valence[f]
        for f in range(faces.num_faces)
    )
    for s in seeds:
        try:
            j = topology.lifted_journal(faces, seed=s, num_faces=laps * faces.num_faces)
        except topology.JournalError:
            # only where a face visits a node twice: a pendant block (behind a cut vertex or
            # a bridge) can leave a face that no terminus may add (see journal's docstring)
            assert not simple
            continue
        assert_same(round_trip(j), j)
        patch = topology.decode_journal(j.entries, j.pseudo)
        # Eq. (MDeltaN): M = Σ ΔM, N = 1 + Σ (ΔM - 1); the decoded patch and the lifted faces
        # the encoder added agree on both, and the patch is a disk (Euler: N - M + F = 1)
        assert (patch.num_nodes, patch.num_edges) == (j.num_nodes, j.num_edges)
        assert patch.num_nodes - patch.num_edges + patch.num_faces == 1
        lifted = _lifted_patch_size(faces, j)
        if simple:
            assert lifted == (j.num_nodes, j.num_edges)
        else:  # cut vertices / bridges: the decoded patch is the lifted one cut open there
            assert lifted[0] <= j.num_nodes and lifted[1] <= j.num_edges
        assert j.num_real == laps * faces.num_faces
        if simple:  # the lifted particle graph has no parallel edges
            assert not np.any(j.reason == topology.PARALLEL)
    if simple:  # the dual's lifted journal: only where no face visits a node twice
        dual = topology.dual_faces(faces)
        jd = topology.dual_journal(faces, num_faces=laps * faces.num_nodes, reading="lifted")
        assert_same(round_trip(jd), jd)
        assert _lifted_patch_size(dual, jd) == (jd.num_nodes, jd.num_edges)


@pytest.mark.parametrize(
    "kind,nx,ny", [("triangular", 8, 8), ("square", 8, 8), ("honeycomb", 9, 9)]
)
def test_lattice_journals_have_no_pseudo_faces(kind, nx, ny):
    snap, graph, faces = sup.analysed(sup.lattice(kind, nx, ny))
    j = topology.lifted_journal(faces)
    assert not j.pseudo.any() and j.num_real == faces.num_faces
    l = int(faces.valence[0])
    assert np.all(j.entries[:, 0] == l)
    jd = topology.dual_journal(faces, reading="lifted")
    assert not jd.pseudo.any() and np.all(jd.entries[:, 0] == graph.coordination[0])
    assert_same(round_trip(j), j)


def _delta_m_check(faces, graph, laps):
    j = topology.lifted_journal(faces, num_faces=laps * faces.num_faces)
    real = j.entries[~j.pseudo]
    # exact bookkeeping: each interior edge is counted by two faces, each perimeter edge by one
    assert 2 * real[:, 1].sum() == real[:, 0].sum() + j.perimeter
    stats = topology.journal_statistics(j)
    nbar = graph.mean_coordination
    return stats.mean_delta_m, nbar / (nbar - 2), j.perimeter / (2 * (len(real) - 1)), j


def test_mean_delta_m_long_journal_lattice():
    # Triangular lattice: every l = 3, so <ΔM> = 3/2 + P/(2L) exactly, and on a regular lattice
    # the spiral stays round (P ~ sqrt(L)), so the perimeter term vanishes for a long journal.
    snap, graph, faces = sup.analysed(sup.lattice("triangular", 8, 8))
    mean_dm, target, edge_term, j = _delta_m_check(faces, graph, laps=30)
    assert target == 1.5
    assert mean_dm == pytest.approx(target + edge_term, abs=2e-3)  # seed left out: O(1/L)
    # a compact (hexagonal) patch of L triangles has P ~ sqrt(6 L) edges: P/(2L) ~ 1.22/sqrt(L)
    assert edge_term < 1.5 / np.sqrt(j.num_real) and not j.pseudo.any()


@pytest.mark.parametrize("seed", [0, 1])
def test_mean_delta_m_long_journal_random_packing(seed):
    # Eq. (avgMi): <ΔM> = n̄/(n̄ - 2) up to the perimeter term P/(2L) (exact bookkeeping above)
    # and the difference between the mean valence of the faces in the patch and of the torus,
    # which shrinks like the fraction of the patch near its rim. On random graphs the
    # paper's pseudo-faces leave notches, so the rim is rough (P grows faster than sqrt(L)):
    # after 20 laps of a 50-disk cell P/(2L) is about 0.1 and the valence term below 0.05.
    snap, graph, faces = sup.analysed(sup.random_packing(50, seed))
    mean_dm, target, edge_term, j = _delta_m_check(faces, graph, laps=20)
    assert abs(mean_dm - edge_term - target) < 0.05
    assert abs(mean_dm - target) < edge_term + 0.05
    pl = j.entries[~j.pseudo][1:, 0].mean()
    assert pl == pytest.approx(2 * target, abs=0.1)  # Eq. (avgli), same valence term x2


def test_journal_statistics_and_entropy():
    snap, graph, faces = sup.analysed(sup.random_packing(50, 3))
    j = topology.lifted_journal(faces)
    stats = topology.journal_statistics(j)
    real = j.entries[1:][~j.pseudo[1:]]
    assert stats.total == len(real)  # every real face but the seed, all with 1 <= ΔM <= l-1
    p = stats.probabilities
    assert p.sum() == pytest.approx(1.0, rel=1e-12)
    ref = {}
    for l, dm in real.tolist():
        ref[(l, dm)] = ref.get((l, dm), 0) + 1
    h = -sum(c / len(real) * np.log(c / len(real)) for c in ref.values())
    assert stats.entropy == pytest.approx(h, rel=1e-12)
    assert set(stats.as_dict()) == {f"{l},{m}" for l, m in ref}
    pooled = topology.journal_statistics([j, j])
    np.testing.assert_array_equal(pooled.counts, 2 * stats.counts)
    # a lattice journal has one species: H = 0 would need one (l, ΔM) pair; the triangular
    # spiral has ΔM in {1, 2}, so 0 < H <= ln 2
    tri = topology.journal_statistics(
        topology.lifted_journal(sup.analysed(sup.lattice("triangular", 8, 8))[2])
    )
    assert 0 < tri.entropy <= np.log(2) + 1e-12


def test_seed_study_is_reproducible():
    snap, graph, faces = sup.analysed(sup.random_packing(50, 4))
    a = topology.seed_study(faces, 5, rng_seed=7, reading="lifted")
    b = topology.seed_study(faces, 5, rng_seed=7, reading="lifted")
    np.testing.assert_array_equal(a.seeds, b.seeds)
    np.testing.assert_array_equal(a.entropy, b.entropy)
    assert a.seeds.shape == (6, 2) and tuple(a.seeds[0]) == topology.default_seed(faces)
    for (f, v), h in zip(a.seeds.tolist(), a.entropy.tolist(), strict=True):
        assert faces.real[f] and v in faces.origin[faces.face_walk(f)]
        assert h == topology.journal_statistics(topology.lifted_journal(faces, seed=(f, v))).entropy
    assert a.entropy_std >= 0 and a.probability_std.shape == a.probabilities.shape[1:]
    assert not a.failed.any()  # a well-relaxed packing: every seed's journal completes
    np.testing.assert_allclose(a.probability_mean.sum(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(a.entropy_std, np.std(a.entropy, ddof=1), rtol=1e-12)
    c = topology.seed_study(faces, 5, rng_seed=8, reading="lifted")
    assert not np.array_equal(a.seeds[1:], c.seeds[1:])


def test_default_seed_rule():
    snap, graph, faces = sup.analysed(sup.random_packing(50, 5))
    f, v = topology.default_seed(faces)
    centre = faces.box @ [0.5, 0.5]
    d = faces.centroid - centre
    d -= np.round(d @ np.linalg.inv(faces.box).T) @ faces.box.T
    dist = np.linalg.norm(d, axis=1)
    assert dist[f] == dist[faces.real].min()
    walk = faces.face_walk(f)
    rel = faces.node_positions[faces.origin[walk]] + faces.offset[walk] @ faces.box.T
    rel -= faces.centroid[f]
    ang = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * np.pi)
    assert v == faces.origin[walk][np.argmin(ang)]


@pytest.mark.parametrize("source", ["honeycomb", "random"])
def test_dual_journal_long(source):
    # Table 1: on the void graph <n> = n̄ and <ΔM> = n̄/2, up to the same perimeter term
    # P/(2L) as for voids (2 Σ ΔM = Σ n + P exactly) and the sampling of particles in the patch.
    if source == "honeycomb":
        snap, graph, faces = sup.analysed(sup.lattice("honeycomb", 9, 9))
    else:
        snap, graph, faces = sup.analysed(sup.random_packing(50, 6))
    laps = 20
    jd = topology.dual_journal(faces, num_faces=laps * graph.num_nodes, reading="lifted")
    real = jd.entries[~jd.pseudo]
    assert 2 * real[:, 1].sum() == real[:, 0].sum() + jd.perimeter
    stats = topology.journal_statistics(jd, min_valence=2)
    nbar = graph.mean_coordination
    edge_term = jd.perimeter / (2 * (len(real) - 1))
    if source == "honeycomb":  # every particle n = 3, a compact spiral, no pseudo-face
        assert not jd.pseudo.any() and stats.mean_valence == 3.0
        assert stats.mean_delta_m == pytest.approx(nbar / 2 + edge_term, abs=2e-3)
        # a compact (hexagonal) patch of L triangles has P ~ sqrt(6 L) edges: P/(2L) ~ 1.22/sqrt(L)
        assert edge_term < 1.5 / np.sqrt(len(real))
    else:  # same tolerance reasoning as test_mean_delta_m_long_journal_random_packing
        assert abs(stats.mean_delta_m - edge_term - nbar / 2) < 0.05
        assert stats.mean_valence == pytest.approx(nbar, abs=0.1)
        # the void graph has parallel edges: the edge-aware reading of condition 2 is used,
        # and with it the lifted patch is exactly the one the journal describes (Eq. MDeltaN)
        assert np.any(jd.reason == topology.PARALLEL)
        dual = topology.dual_faces(faces)
        assert _lifted_patch_size(dual, jd) == (jd.num_nodes, jd.num_edges)
        assert_same(round_trip(jd), jd)
    # two-contact particles are real faces (2, 1), told from pseudo-faces by the flags
    assert set(map(tuple, jd.entries[jd.pseudo].tolist())) <= {(2, 1)}
    if np.any(graph.coordination == 2):
        assert np.any((real[:, 0] == 2) & (real[:, 1] == 1))
