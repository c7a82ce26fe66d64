"""The torus journal: Fig. 2a's worked example, Eqs. MDeltaN and avgMi, the decoder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import test_topology_support as sup
from hypothesis import assume, given
from hypothesis import strategies as st
from test_topology_journal import planar_map

from granjax import lammps, topology

LAMMPS = Path(__file__).parent / "data" / "lammps"

# A seven-face planar graph read from the text of Fig. 2a (the figure itself is not in our copy
# of the paper): with the run-end terminus its journal is 1 seed, 2, 3, pseudo-face 4, 5,
# pseudo 6, 7, pseudo 8, 9, 10 - seven faces and three pseudo-faces - and face 9, refused as
# the fourth entry for the edge 3-8 behind node 3, is added later from node 8.
FIG2A_POINTS = {
    "v0": (0.421, -0.344),
    "v1": (0.941, 0.977),
    "v2": (0.298, -0.747),
    "v3": (-0.497, -0.82),
    "v4": (0.984, -0.624),
    "v5": (0.649, 0.819),
    "v6": (-0.604, 0.936),
    "v7": (-0.731, -0.932),
    "v8": (0.345, 0.086),
    "v9": (0.269, -0.722),
    "v10": (-0.46, 0.66),
}
FIG2A_EDGES = [
    (1, 6), (4, 7), (0, 4), (3, 7), (5, 10), (2, 9), (6, 7), (5, 6), (0, 9),
    (0, 8), (6, 10), (8, 10), (4, 5), (1, 4), (2, 4), (3, 9), (3, 10),
]  # fmt: skip


def _fig2a() -> tuple[topology.Faces, tuple[int, int]]:
    m = planar_map(FIG2A_POINTS, [(f"v{a}", f"v{b}") for a, b in FIG2A_EDGES])
    seed_face = next(
        f for f in range(m.num_faces) if sorted(m.origin[m.face_walk(f)]) == [0, 3, 8, 9, 10]
    )
    return m, (seed_face, 0)


def _edge(m: topology.Faces, f: int, u: int, v: int) -> bool:
    return any({int(m.origin[h]), int(m.origin[m.twin[h]])} == {u, v} for h in m.face_walk(f))


def test_fig2a_worked_example():
    m, seed = _fig2a()
    j = topology.torus_journal(m, seed=seed, num_faces=7)  # run-end, the default terminus
    assert j.pseudo.tolist() == [False, False, False, True, False, True, False, True, False, False]
    assert j.num_real == 7 and not j.forced.any()
    node = {i + 1: int(j.termini[i]) for i in range(9)}  # node "i": the terminus after entry i
    face = {i + 1: int(j.faces[i]) for i in range(10)}
    # "face 3, rather than the later face 7, is added from terminus 2, both sharing this node"
    assert node[2] in m.origin[m.face_walk(face[3])] and node[2] in m.origin[m.face_walk(face[7])]
    # "face 9 could not be added as the fourth face, since it would include an edge (3-8)
    # that lies behind node 3": entry 4 is a pseudo-face for condition 1, its candidate is
    # face 9, and that face holds the edge between nodes 3 and 8
    assert j.reason[3] == topology.BEHIND
    assert m.face[m.twin[j.starts[8]]] != face[9] and m.face[j.starts[8]] == face[9]
    assert _edge(m, face[9], node[3], node[8])
    patch = set(j.faces[:3].tolist())
    behind = [
        h
        for h in range(m.origin.size)
        if m.face[h] in patch and m.face[m.twin[h]] not in patch and m.origin[m.twin[h]] == node[3]
    ]
    assert len(behind) == 1 and m.origin[behind[0]] == node[8]  # 8 -> 3 on the perimeter
    assert m.face[m.twin[behind[0]]] == face[9]
    # "the pseudo-face 4 skips to the next node, labeled 4, from which face 5 emanates"
    assert m.origin[m.twin[j.starts[4]]] == node[4]
    # face 9 is added from node 8, across the edge 8 -> 3 now in front of it
    assert m.origin[m.twin[j.starts[8]]] == node[8] and m.origin[j.starts[8]] == node[3]
    # the same graph read with the last-new terminus adds a real face as the fourth entry
    other = topology.torus_journal(m, seed=seed, num_faces=7, terminus="last-new")
    assert not other.pseudo[3]


def _maps():
    out = [(f"{kind}", sup.analysed(sup.lattice(kind, nx, ny))[1:]) for kind, nx, ny in [
        ("triangular", 8, 8), ("rhombic", 6, 6), ("square", 8, 8), ("sheared-square", 7, 6),
        ("honeycomb", 9, 9)]]  # fmt: skip
    for n, seed in [(40, 0), (60, 1), (80, 2)]:
        out.append((f"random {n}/{seed}", sup.analysed(sup.random_packing(n, seed))[1:]))
    for k, s in enumerate(lammps.from_lammps(LAMMPS / "atoms.dump", LAMMPS / "pairs.dump")):
        out.append((f"lammps {k}", sup.analysed(s)[1:]))
    return out


MAPS = _maps()


def _check_identities(graph: topology.ContactGraph, faces: topology.Faces, j: topology.Journal):
    n, m, L = graph.num_nodes, graph.num_edges, faces.num_faces
    real = ~j.pseudo
    # every face of the torus entered once
    assert sorted(j.faces[real].tolist()) == list(range(L))
    dm = j.entries[real, 1]
    # Eq. MDeltaN: integers, exact; the 1 of N = 1 + Σ(ΔM - 1) is the plane's Euler term
    assert dm.sum() == m and j.num_edges == m
    assert 1 + (dm - 1).sum() == n + 1 == j.num_nodes
    # Eq. avgMi over all L entries: M / L = n̄/(n̄ - 2) by Euler on the torus (N - M + L = 0);
    # only floating-point rounding separates the two ratios
    nbar = graph.mean_coordination
    assert dm.mean() == pytest.approx(nbar / (nbar - 2), rel=1e-12)
    # journal_statistics leaves out the seed and entries with ΔM outside 1 .. l - 1 (a face
    # closing a hole, ΔM = 0): x such entries move the mean by at most x * l_max / (L - x)
    stats = topology.journal_statistics(j)
    excluded = L - stats.total
    bound = excluded * int(faces.valence.max()) / (L - excluded)
    assert abs(stats.mean_delta_m - nbar / (nbar - 2)) <= bound + 1e-12
    # the spiral's entries (not the seed, not forced) add 1 .. l - 1 edges
    spiral = real & ~j.forced
    spiral[0] = False
    assert np.all((j.entries[spiral, 1] >= 1) & (j.entries[spiral, 1] <= j.entries[spiral, 0] - 1))
    assert j.entries[0, 0] == j.entries[0, 1] == faces.valence[j.seed_face]
    assert set(map(tuple, j.entries[j.pseudo].tolist())) <= {(2, 1)}
    assert j.forced.sum() == len(j.forced_walks) and j.forced.sum() >= 1  # the last face at least
    assert j.perimeter == 0


@pytest.mark.parametrize("terminus", topology.TERMINI)
@pytest.mark.parametrize("name,case", MAPS, ids=[m[0] for m in MAPS])
def test_identities(name, case, terminus):
    graph, faces = case
    j = topology.journal(faces, terminus=terminus)
    assert j.reading == "torus" and j.terminus == terminus
    _check_identities(graph, faces, j)
    for s in topology.random_seeds(faces, 2, rng_seed=3):
        _check_identities(graph, faces, topology.journal(faces, seed=s, terminus=terminus))


def test_dual_identities():
    # the void graph: faces are particles (valence n), nodes are voids; Σ ΔM = M again and
    # <ΔM> over the N entries = M / N = n̄ / 2 exactly (Table 1), parallel edges included
    for name, (graph, faces) in MAPS:
        jd = topology.dual_journal(faces)
        real = ~jd.pseudo
        assert sorted(jd.faces[real].tolist()) == list(range(graph.num_nodes)), name
        assert jd.entries[real, 1].sum() == graph.num_edges
        assert jd.entries[real, 1].mean() == pytest.approx(graph.mean_coordination / 2, rel=1e-12)
        assert jd.num_nodes == faces.num_faces + 1


def _round_trip(faces: topology.Faces, j: topology.Journal):
    m = topology.decode_torus_journal(j.entries, j.pseudo, j.forced, j.forced_walks, j.terminus)
    assert m.closed and (m.num_nodes, m.num_edges, m.num_faces) == (
        faces.num_nodes,
        faces.num_edges,
        faces.num_faces,
    )
    # the decoded map is the original one: the decoder's numbering is an isomorphism
    hid = topology.decoder_numbering(j, faces)
    assert sorted(hid.tolist()) == list(range(hid.size))
    np.testing.assert_array_equal(m.next[hid], hid[faces.next])
    nodes = np.full(faces.num_nodes, -1)
    nodes[faces.origin] = m.tail[hid]
    np.testing.assert_array_equal(nodes[faces.origin], m.tail[hid])  # one decoded node each
    assert np.unique(nodes).size == faces.num_nodes
    # and it re-encodes to the same journal
    again = topology.torus_journal(topology.torus_map_faces(m), seed=(0, 0), terminus=j.terminus)
    for key in ("entries", "pseudo", "forced", "reason"):
        np.testing.assert_array_equal(getattr(again, key), getattr(j, key))
    assert len(again.forced_walks) == len(j.forced_walks)
    for a, b in zip(again.forced_walks, j.forced_walks, strict=True):
        np.testing.assert_array_equal(a, b)


@sup.slow_examples(40)
# iterations=150: less relaxed packings, some with cut vertices (faces visiting a node
# twice), which the closing rule adds with their records
@given(case=sup.packing_maps(60, iterations=(150, 400)),
       terminus=st.sampled_from(topology.TERMINI))
def test_round_trip_random_periodic_graphs(case, terminus):
    faces, seeds = case
    assume(faces is not None)  # a graph that is not cellular is no example, not a pass
    for s in seeds:
        _round_trip(faces, topology.journal(faces, seed=s, terminus=terminus))
    _round_trip(topology.dual_faces(faces), topology.dual_journal(faces, terminus=terminus))


@pytest.mark.parametrize("name,case", MAPS[:6], ids=[m[0] for m in MAPS[:6]])
def test_round_trip_lattices_and_packings(name, case):
    graph, faces = case
    _round_trip(faces, topology.journal(faces))


def test_entries_alone_determine_the_spiral():
    # Up to the first forced entry (l, ΔM) and the pseudo flags rebuild the patch exactly:
    # the decoder is given no forced record, and its faces match the map's faces in order.
    graph, faces = MAPS[6][1]
    j = topology.journal(faces)
    first = int(np.flatnonzero(j.forced)[0])
    assert first > faces.num_faces // 2  # the spiral reaches most of the torus first
    m = topology.decode_torus_journal(
        j.entries[:first], j.pseudo[:first], j.forced[:first], (), j.terminus
    )
    assert not m.closed and m.num_faces == int((~j.pseudo[:first]).sum())
    hid = topology.decoder_numbering(j, faces)
    for fid, k in enumerate(np.flatnonzero(~j.pseudo[:first]).tolist()):
        walk = faces.face_walk(j.faces[k]).tolist()
        i = walk.index(int(j.starts[k]))
        expected = hid[walk[i:] + walk[:i]]
        np.testing.assert_array_equal(m.face_halfedges[m.face_ptr[fid] : m.face_ptr[fid + 1]],
                                      expected)  # fmt: skip
    # a forced entry's (l, ΔM) alone do not place it: a wrong record is refused
    walks = list(j.forced_walks)
    bad = walks[0].copy()
    bad[0, 1] ^= 2  # another half-edge across the terminus
    with pytest.raises(ValueError, match="forced record"):
        topology.decode_torus_journal(j.entries, j.pseudo, j.forced, [bad, *walks[1:]])


def test_stall_and_bands():
    # The literal rules stall once the patch meets itself across the cell: the first forced
    # entry follows a full lap of pseudo-faces (as many in a row as the perimeter cycle had
    # edges), and most faces are in the patch by then.
    graph, faces = MAPS[7][1]
    j = topology.journal(faces)
    k = int(np.flatnonzero(j.forced)[0])
    streak = k - 1 - int(np.flatnonzero(~j.pseudo[:k])[-1])
    assert streak >= 3 and j.pseudo[k - streak : k].all()
    assert (~j.pseudo[:k]).sum() > 0.6 * faces.num_faces


def test_rejects_non_cellular_maps_and_bad_arguments():
    snap, graph, faces = sup.analysed(sup.random_packing(40, 0))
    with pytest.raises(ValueError, match="reading"):
        topology.journal(faces, reading="plane")
    with pytest.raises(ValueError, match="terminus"):
        topology.journal(faces, terminus="middle")
    with pytest.raises(ValueError, match="num_faces"):
        topology.torus_journal(faces, num_faces=faces.num_faces + 1)
    ring = sup.snapshot_dict(
        np.diag([8.0, 5.0]),
        np.stack([np.arange(8) + 0.5, np.full(8, 2.5)], 1),
        np.full(8, 0.5),
        *sup.pair_contacts(np.diag([8.0, 5.0]), np.stack([np.arange(8) + 0.5, np.full(8, 2.5)], 1),
                           1.1),
    )  # fmt: skip
    ring_faces = sup.analysed(ring)[2]  # one chain around the cell: two wrapping faces
    with pytest.raises(ValueError, match="not disks"):
        topology.journal(ring_faces)
    assert topology.journal(faces, reading="lifted").reading == "lifted"


def test_seed_study_both_readings():
    snap, graph, faces = sup.analysed(sup.random_packing(50, 4))
    for reading in topology.READINGS:
        s = topology.seed_study(faces, 4, rng_seed=1, reading=reading)
        assert not s.failed.any() and s.entropy.shape == (5,)
        f, v = s.seeds[2]
        h = topology.journal_statistics(topology.journal(faces, seed=(f, v), reading=reading))
        assert s.entropy[2] == h.entropy


def _plain_torus_journal(faces: topology.Faces, seed, terminus):
    """The spiral of :func:`topology.torus_journal` written plainly, as its docstring reads:
    every candidate checked afresh (no cached rejections), perimeter successors and the
    oldest perimeter edge found by search. Returns (reason, entries, faces) per entry."""
    twin, nxt = faces.twin.tolist(), faces.next.tolist()
    fc, org = faces.face.tolist(), faces.origin.tolist()
    order, ptr = faces.face_halfedges.tolist(), faces.face_ptr.tolist()
    inp, pc = [False] * faces.num_faces, [0] * faces.num_nodes
    born, made = [-1] * len(twin), 0

    def walk_from(h):
        w = order[ptr[fc[h]] : ptr[fc[h] + 1]]
        return w[w.index(h) :] + w[: w.index(h)]

    def succ(q):
        x = nxt[q]
        while inp[fc[twin[x]]]:
            x = nxt[twin[x]]
        return x

    front = next(h for h in faces.face_walk(seed[0]).tolist() if org[h] == seed[1])
    e = walk_from(front)
    for x in e:
        pc[org[x]] += fc[twin[x]] != seed[0]
        if born[twin[x]] < 0:
            born[x], made = made, made + 1
    inp[seed[0]] = True
    rows = [(topology.REAL, len(e), len(e), seed[0])]
    lap_start, force = -1, False
    while sum(inp) < faces.num_faces:
        f = fc[twin[front]]
        e = walk_from(twin[front])
        run, q = 0, front
        while fc[twin[q]] == f:
            run, q = run + 1, succ(q)
            if q == front:
                break
        reason = topology.REAL
        cw = [org[e[1]], org[e[0]]] + [org[x] for x in e[:1:-1]]
        old = [v for v in cw if pc[v]]
        if force:
            pass
        elif sum(inp[fc[twin[x]]] for x in e) != run:
            reason = topology.BEHIND
        elif cw[: len(old)] != old:
            reason = topology.FACE_ORDER
        elif len(set(cw)) != len(cw):
            reason = topology.PARALLEL
        else:
            prefix, r = 0, front
            while org[r] in old:
                prefix, r = prefix + 1, succ(r)
                if r == front:
                    break
            if prefix != sum(pc[v] for v in old):
                reason = topology.PERIMETER_ORDER
            elif len(old) != run + 1:
                reason = topology.PARALLEL
        if reason != topology.REAL:
            rows.append((reason, 2, 1, -1))
            lap_start = front if lap_start < 0 else lap_start
            front = succ(front)
            force = front == lap_start
            continue
        new = 0
        for x in e:
            g = fc[twin[x]]
            if g == f and born[twin[x]] < 0 or g != f and not inp[g]:
                born[x], made, new = made, made + 1, new + 1
            if g != f and inp[g]:
                pc[org[twin[x]]] -= 1
            elif g != f:
                pc[org[x]] += 1
        inp[f] = True
        rows.append((topology.FORCED if force else topology.REAL, len(e), new, f))
        lap_start, force = -1, False
        last = e[(len(e) - run) % len(e)]
        if terminus == topology.LAST_NEW and not inp[fc[twin[last]]]:
            front = last
        elif fc[twin[q]] != f and not inp[fc[twin[q]]]:
            front = q
        elif sum(inp) < faces.num_faces:
            left = [h for h in range(len(twin)) if inp[fc[h]] and not inp[fc[twin[h]]]]
            front = min(left, key=born.__getitem__)
    table = np.asarray(rows, dtype=np.int64)
    return table[:, 0], table[:, 1:3], table[:, 3]


@pytest.mark.parametrize("terminus", topology.TERMINI)
@pytest.mark.parametrize("name,case", MAPS, ids=[m[0] for m in MAPS])
def test_torus_journal_against_plain_construction(name, case, terminus):
    """Entry for entry, forced entries included: the cached rejections of the journal change
    nothing, and its full lap of pseudo-faces is counted from the first pseudo-face after the
    last entry added, as in the plain construction (a lap counted from the first candidate
    checked afresh instead starts later when it begins with rejections still valid, and parts
    from it on "random 80/2" with the last-new terminus)."""
    _, faces = case
    for seed in [topology.default_seed(faces), *topology.random_seeds(faces, 2, rng_seed=5)]:
        j = topology.torus_journal(faces, seed=seed, terminus=terminus)
        reason, entries, added = _plain_torus_journal(faces, seed, terminus)
        np.testing.assert_array_equal(j.reason, reason)
        np.testing.assert_array_equal(j.entries, entries)
        np.testing.assert_array_equal(j.faces, added)
