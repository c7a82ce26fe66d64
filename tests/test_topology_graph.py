"""Snapshots, the load-bearing graph, faces on the torus and the histograms."""

from __future__ import annotations

import numpy as np
import pytest
import test_topology_support as sup

from granjax import topology
from granjax.topology import testing

# (kind, nx, ny, coordination n, valence l): regular lattices on the torus. The jitter
# (2 % of the spacing) is far below what would change a bond (cut-off 1.2 a, next-nearest
# distance >= 1.41 a) or the angular order of the bonds around a site (>= 60 degrees apart).
LATTICES = [
    ("triangular", 6, 6, 6, 3),
    ("rhombic", 5, 4, 6, 3),
    ("square", 5, 4, 4, 4),
    ("sheared-square", 5, 4, 4, 4),
    ("honeycomb", 6, 6, 3, 6),
]


def _reference_valences(graph: topology.ContactGraph) -> list[int]:
    """Brute-force face tracing with plain Python sorting (independent of the vectorised code)."""
    out: dict[int, list[tuple[float, int, int, tuple]]] = {}
    b = graph.branch
    for e, (i, j) in enumerate(graph.edges.tolist()):
        s = tuple(graph.shifts[e].tolist())
        out.setdefault(i, []).append((float(np.arctan2(b[e, 1], b[e, 0])), j, e, s))
        out.setdefault(j, []).append((float(np.arctan2(-b[e, 1], -b[e, 0])), i, e, (-s[0], -s[1])))
    for v in out:
        out[v].sort()
    seen: set[tuple[int, int]] = set()  # half-edge = (edge, direction)
    valences = []
    for e in range(graph.num_edges):
        for start in ((e, 0), (e, 1)):
            if start in seen:
                continue
            h, count = start, 0
            while h not in seen:
                seen.add(h)
                count += 1
                edge, d = h
                u, v = graph.edges[edge] if d == 0 else graph.edges[edge][::-1]
                # at v, the half-edge back to u; take the one just clockwise of it
                ring = out[int(v)]
                k = next(k for k, r in enumerate(ring) if r[2] == edge)
                nxt = ring[(k - 1) % len(ring)]
                h = (nxt[2], 0 if graph.edges[nxt[2]][0] == v else 1)
            valences.append(count)
    return sorted(valences)


@pytest.mark.parametrize("kind,nx,ny,n,l", LATTICES)
@pytest.mark.parametrize("seed", [0, 1])
def test_lattice(kind, nx, ny, n, l, seed):
    snap, graph, faces = sup.analysed(sup.lattice(kind, nx, ny, seed=seed))
    assert graph.num_nodes == snap.num_particles and graph.rattler_fraction == 0
    np.testing.assert_array_equal(graph.coordination, n)
    np.testing.assert_array_equal(faces.valence, l)
    assert faces.cellular and faces.voids == faces.num_faces
    assert graph.num_nodes - graph.num_edges + faces.num_faces == 0
    assert faces.valence.sum() == 2 * graph.num_edges
    assert faces.num_faces == graph.num_nodes * n // l
    dual = topology.dual_faces(faces)
    np.testing.assert_array_equal(np.sort(dual.valence), np.sort(graph.coordination))
    np.testing.assert_array_equal(np.bincount(dual.origin), np.repeat(l, faces.num_faces))


def _with_extra(base, extra_pos, extra_contacts, extra_shifts=None, radius=0.3):
    """A snapshot mapping with extra disks appended (contacts given by hand)."""
    d = dict(base)
    n0 = d["positions"].shape[0]
    pos = np.concatenate([d["positions"], np.asarray(extra_pos, float)])
    rad = np.concatenate([d["radii"], np.full(len(extra_pos), radius)])
    c = np.asarray(extra_contacts, np.int64).reshape(-1, 2)
    c = np.where(c < 0, n0 - c - 1, c)  # -1, -2, ...: the extra disks
    c = np.sort(c, axis=1)
    s = np.zeros_like(c) if extra_shifts is None else np.asarray(extra_shifts, np.int64)
    return sup.snapshot_dict(
        d["box"], pos, rad, np.concatenate([d["contacts"], c]), np.concatenate([d["shifts"], s])
    )


def _square():
    return sup.lattice("square", 5, 5, jitter=0.0)


def _node_near(snap, point):
    return int(np.argmin(np.linalg.norm(snap["positions"] - point, axis=1)))


def test_rattlers_dangling_chain_isolated_disk_and_island():
    base = _square()
    a = _node_near(base, [2.1, 2.1])
    pa = base["positions"][a]
    extra = [
        pa + [0.5, 0.3],
        pa + [0.5, 0.7],
        pa + [0.2, 0.6],  # dangling chain of three
        pa + [0.5, -0.5],  # an isolated disk
        pa + [-0.6, -0.6],
        pa + [-0.4, -0.6],
        pa + [-0.5, -0.45],
    ]  # island triangle
    contacts = [(a, -1), (-1, -2), (-2, -3), (-5, -6), (-6, -7), (-5, -7)]
    snap, graph, faces = sup.analysed(_with_extra(base, extra, contacts))
    n0 = base["positions"].shape[0]
    np.testing.assert_array_equal(graph.node_particles, np.arange(n0))
    assert graph.rattlers.tolist() == [False] * n0 + [True] * 4 + [False] * 3
    assert graph.islands.tolist() == [False] * (n0 + 4) + [True] * 3
    assert graph.rattler_fraction == pytest.approx(7 / (n0 + 7), rel=1e-15)
    np.testing.assert_array_equal(faces.valence, 4)  # the lattice is untouched


def test_disk_with_two_contacts_is_kept_and_splits_a_void():
    base = _square()
    a = _node_near(base, [2.1, 2.1])
    b = _node_near(base, [3.1, 3.1])  # the opposite corner of the same square void
    mid = 0.5 * (base["positions"][a] + base["positions"][b])
    snap, graph, faces = sup.analysed(_with_extra(base, [mid], [(a, -1), (b, -1)]))
    assert graph.num_nodes == snap.num_particles and graph.rattler_fraction == 0
    assert graph.coordination[-1] == 2
    # the square void (a, b', b, d') is split into (a, b', b, c) and (a, c, b, d')
    assert faces.num_faces == 26
    np.testing.assert_array_equal(faces.valence, 4)
    assert graph.num_nodes - graph.num_edges + faces.num_faces == 0


def test_force_tolerance():
    base = _square()
    fn = np.ones(base["contacts"].shape[0])
    fn[:5] = 0.0  # no force: not load-bearing at the default tolerance
    fn[5:10] = 1e-3
    snap = topology.read_snapshot({**base, "normal_force": fn})
    assert topology.load_bearing_graph(snap).num_edges + 5 <= base["contacts"].shape[0]
    g0 = topology.load_bearing_graph(snap, force_tol=0.0)
    assert set(g0.contact_index.tolist()).isdisjoint(range(5))
    g1 = topology.load_bearing_graph(snap, force_tol=1e-3)
    assert set(g1.contact_index.tolist()).isdisjoint(range(10))
    with pytest.raises(ValueError, match="force_tol"):
        topology.load_bearing_graph(snap, force_tol=-1.0)


def test_wrapping_ring_is_reported_not_asserted():
    # one row of touching disks around the torus: both faces wrap, Euler does not apply
    n = 8
    box = np.diag([float(n), 5.0])
    pos = np.stack([np.arange(n) + 0.5, np.full(n, 2.5)], 1)
    contacts, shifts = sup.pair_contacts(box, pos, 1.1)
    snap, graph, faces = sup.analysed(
        sup.snapshot_dict(box, pos, np.full(n, 0.5), contacts, shifts)
    )
    assert graph.num_nodes == n and faces.num_faces == 2
    assert faces.wrapping_faces == 2 and not faces.cellular and faces.voids == 0
    np.testing.assert_array_equal(np.abs(faces.shift_sum), [[1, 0], [1, 0]])
    stats = topology.graph_statistics(graph, faces)
    lattice = topology.graph_statistics(*sup.analysed(_square())[1:])
    pooled = topology.pool_statistics([stats, lattice])
    assert pooled.voids == lattice.voids and pooled.wrapping_faces == 2
    np.testing.assert_array_equal(pooled.valence_counts, lattice.valence_counts)
    with pytest.raises(ValueError, match="wrap"):
        topology.dual_faces(faces)


@pytest.mark.parametrize("seed", range(6))
def test_random_packing_euler_and_reference(seed):
    snap, graph, faces = sup.analysed(sup.random_packing(50, seed))
    m, n, l = graph.num_edges, graph.num_nodes, faces.num_faces
    assert faces.cellular
    assert n - m + l == 0
    assert faces.valence.sum() == 2 * m
    assert sorted(faces.valence.tolist()) == _reference_valences(graph)
    stats = topology.graph_statistics(graph, faces)
    nbar = stats.mean_coordination
    # exact identity (Eq. CoordValence) up to float rounding of two divisions
    assert stats.mean_valence == pytest.approx(2 * nbar / (nbar - 2), rel=1e-12)
    assert stats.coordination_counts.sum() == n and stats.valence_counts.sum() == l
    assert np.all(graph.coordination >= 2)


def test_components_against_scipy():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from granjax.topology._graph import _components

    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(1, 60))
        edges = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
        label = _components(n, edges)
        adj = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
        _, ref = connected_components(adj, directed=False)
        # same partition: labels map one to one
        pairs = set(zip(label.tolist(), ref.tolist(), strict=True))
        assert len(pairs) == len(set(label.tolist())) == len(set(ref.tolist()))


def test_pooled_means_are_ratios_of_sums():
    parts = [
        topology.graph_statistics(*sup.analysed(sup.random_packing(40, s))[1:]) for s in range(3)
    ]
    pooled = topology.pool_statistics(parts)
    m = sum(p.contacts for p in parts)
    assert pooled.mean_coordination == 2 * m / sum(p.load_bearing for p in parts)
    assert pooled.mean_valence == pytest.approx(2 * m / sum(p.voids for p in parts), rel=1e-12)
    nbar = pooled.mean_coordination
    assert pooled.mean_valence == pytest.approx(2 * nbar / (nbar - 2), rel=1e-12)


# --- bad snapshots ------------------------------------------------------------------------


def _good():
    return sup.lattice("square", 3, 3)


@pytest.mark.parametrize(
    "edit,message",
    [
        (lambda d: d.pop("contacts"), "missing key 'contacts'"),
        (lambda d: d.pop("box"), "missing key 'box'"),
        (
            lambda d: d["contacts"].__setitem__((1, 1), 9),
            r"contacts: index 9 out of range \[0, 9\) at contact 1",
        ),
        (lambda d: d["contacts"].__setitem__((2, 0), -1), r"contacts: index -1 out of range"),
        (
            lambda d: d.__setitem__("shifts", np.zeros((d["contacts"].shape[0], 3), int)),
            r"shifts: shape \(18, 3\), expected \(18, 2\)",
        ),
        (
            lambda d: d.__setitem__("shifts", np.zeros((4, 2), int)),
            r"shifts: shape \(4, 2\), expected \(18, 2\)",
        ),
        (
            lambda d: d["normal_force"].__setitem__(2, -0.5),
            "normal_force: negative value -0.5 at contact 2",
        ),
        (
            lambda d: d["contacts"].__setitem__(3, [4, 4]),
            r"contacts: i == j \(particle 4 touches itself\) at contact 3",
        ),
        (
            lambda d: d.__setitem__("contacts", d["contacts"].astype(float)),
            "contacts: dtype float64, expected an integer",
        ),
        (lambda d: d.__setitem__("box", np.eye(3)), r"box: shape \(3, 3\), expected \(2, 2\)"),
        (lambda d: d.__setitem__("box", np.diag([3.0, -3.0])), "det H"),
        (lambda d: d["positions"].__setitem__((0, 0), np.nan), "positions: non-finite"),
        (lambda d: d["radii"].__setitem__(0, 0.0), "radii: non-positive"),
        (lambda d: d.__setitem__("radii", np.ones(4)), r"radii: shape \(4,\), expected \(9,\)"),
        (lambda d: d.__setitem__("meta", "{not json"), "meta: not valid JSON"),
    ],
)
def test_bad_snapshot(edit, message):
    d = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in _good().items()}
    edit(d)
    with pytest.raises(ValueError, match=message):
        topology.read_snapshot(d, name="bad.npz")
    with pytest.raises(ValueError, match="^bad.npz: "):
        topology.read_snapshot(d, name="bad.npz")


def test_duplicate_contact_rejected_and_reversed_pair_normalised():
    d = _good()
    c = d["contacts"].copy()
    s = d["shifts"].copy()
    dup = {
        **d,
        "contacts": np.concatenate([c, c[:1]]),
        "shifts": np.concatenate([s, s[:1]]),
        "normal_force": np.ones(len(c) + 1),
        "tangential_force": np.zeros(len(c) + 1),
    }
    with pytest.raises(ValueError, match="duplicate contact"):
        topology.read_snapshot(dup)
    rev = {**d, "contacts": c[:, ::-1].copy(), "shifts": -s}
    a, b = topology.read_snapshot(d), topology.read_snapshot(rev)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.shifts, b.shifts)


def test_read_snapshot_from_npz(tmp_path):
    from granjax import io

    d = _good()
    path = io.write_snapshot(tmp_path / "s.npz", **{**d, "meta": {"strain": 0.1}})
    snap = topology.read_snapshot(path)
    assert snap.meta == {"strain": 0.1} and snap.source == str(path)
    np.testing.assert_array_equal(snap.contacts, d["contacts"])
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{k: v for k, v in d.items() if k != "radii"})
    with pytest.raises(ValueError, match=f"^{bad}: missing key 'radii'"):
        topology.read_snapshot(bad)
    with pytest.raises(ValueError, match="cannot read"):
        topology.read_snapshot(tmp_path / "missing.npz")


def test_cluster_that_does_not_span_is_not_cellular():
    # a closed ring of six disks in a large cell: the hexagon inside is a void, the rest of
    # the torus is one face with zero shift sum walked clockwise (not a disk): reported
    box = np.diag([20.0, 20.0])
    ang = np.arange(6) * np.pi / 3
    pos = 10 + np.stack([np.cos(ang), np.sin(ang)], 1)
    contacts, shifts = sup.pair_contacts(box, pos, 1.05)
    snap, graph, faces = sup.analysed(
        sup.snapshot_dict(box, pos, np.full(6, 0.5), contacts, shifts)
    )
    assert graph.num_nodes == 6 and faces.num_faces == 2
    assert faces.wrapping_faces == 1 and faces.voids == 1 and not faces.cellular
    np.testing.assert_array_equal(faces.shift_sum, 0)
    assert faces.valence[~faces.wrapping].tolist() == [6]
    assert faces.real.tolist() == (~faces.wrapping).tolist()


def test_no_contacts_at_all():
    rng = np.random.default_rng(0)
    none = np.zeros((0, 2), int)
    d = sup.snapshot_dict(np.eye(2) * 5, rng.uniform(0, 5, (4, 2)), np.full(4, 0.3), none, none)
    snap, graph, faces = sup.analysed(d)
    assert graph.num_nodes == graph.num_edges == faces.num_faces == 0
    assert graph.rattler_fraction == 1.0 and graph.rattlers.all()
    stats = topology.graph_statistics(graph, faces)
    assert stats.load_bearing == 0 and np.isnan(stats.mean_coordination)


@pytest.mark.parametrize("compressed", [False, True])
def test_read_snapshot_npz_reader_matches_numpy_load(tmp_path, compressed):
    """The one-pass reader of plain .npz files gives numpy.load's arrays; other archives
    (compressed, a corrupted member) go to numpy.load and read or fail as before."""
    from pathlib import Path

    from granjax.topology._snapshot import _read_npz

    d = _good()
    arrays = {
        **d,
        "positions": np.asfortranarray(d["positions"]),  # Fortran order
        "shifts": d["shifts"].astype(">i4"),  # another integer width and byte order
        "meta": np.array('{"strain": 0.25}'),  # 0-d unicode
    }
    path = tmp_path / "s.npz"
    (np.savez_compressed if compressed else np.savez)(path, **arrays)
    fast = _read_npz(Path(path))
    with np.load(path) as z:
        ref = {k: z[k] for k in z.files}
    if compressed:
        assert fast is None
    else:
        assert fast is not None and fast.keys() == ref.keys()
        for k, v in ref.items():
            assert fast[k].dtype == v.dtype and fast[k].shape == v.shape
            np.testing.assert_array_equal(fast[k], v)
    snap = topology.read_snapshot(path)
    assert snap.meta == {"strain": 0.25}
    np.testing.assert_array_equal(snap.positions, d["positions"])
    np.testing.assert_array_equal(snap.shifts, d["shifts"])
    if not compressed:  # a flipped byte in a member's data or in its local header's name
        raw = path.read_bytes()
        data_at = raw.index(b"\x93NUMPY", raw.index(b"positions.npy")) + 140
        for at in (data_at, raw.index(b"positions.npy")):
            broken = tmp_path / "broken.npz"
            broken.write_bytes(raw[:at] + bytes([raw[at] ^ 0x01]) + raw[at + 1 :])
            assert _read_npz(broken) is None
            with pytest.raises(ValueError, match="cannot read"):
                topology.read_snapshot(broken)


def test_lattice_refuses_sizes_its_kind_cannot_tile():
    with pytest.raises(ValueError, match="ny = 3 must be even"):
        testing.lattice("triangular", 4, 3)
    with pytest.raises(ValueError, match="multiples of 3"):
        testing.lattice("honeycomb", 6, 4)
    with pytest.raises(ValueError, match="kind = 'kagome'"):
        testing.lattice("kagome", 3, 3)
