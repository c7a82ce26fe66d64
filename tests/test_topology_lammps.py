"""granjax.lammps.from_lammps on small LAMMPS dumps made once with the peer runner (tests/data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granjax import io, lammps, topology
from granjax.lammps import compute_columns

DATA = Path(__file__).parent / "data" / "lammps"


def _load():
    return lammps.from_lammps(DATA / "atoms.dump", DATA / "pairs.dump")


def test_from_lammps_reads_every_timestep():
    snaps = _load()
    assert [s["meta"]["timestep"] for s in snaps] == [59000, 60000, 61000]
    stress = np.loadtxt(DATA / "stress.txt")
    for s, row in zip(snaps, stress, strict=True):
        snap = topology.read_snapshot(s)  # passes every check of the format
        assert snap.num_particles == 40
        # box lengths as LAMMPS printed them (17 digits)
        np.testing.assert_allclose(np.diag(snap.box), row[4:6], rtol=1e-15)
        # contacts overlap (pair/local with cutoff radius) and forces are repulsive
        gap = np.linalg.norm(snap.branch, axis=1) - snap.radii[snap.contacts].sum(axis=1)
        assert np.all(gap < 0) and np.all(snap.normal_force >= 0)
        graph = topology.load_bearing_graph(snap)
        faces = topology.faces(graph)
        assert faces.valence.sum() == 2 * graph.num_edges


def test_from_lammps_at_rest_matches_lammps_forces_and_virial():
    # step 59000: compacted and at rest (kinetic energy 8e-12 per disk), so the recomputed
    # pair forces are the step's forces. Both files carry 17 significant digits; the sums
    # below cancel to about 1e-10 of their terms, hence rtol 1e-8.
    snap = topology.read_snapshot(_load()[0])
    atoms = np.loadtxt(DATA / "atoms.dump", skiprows=9, max_rows=40)
    n = snap.branch / np.linalg.norm(snap.branch, axis=1, keepdims=True)
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    f = snap.normal_force[:, None] * n + snap.tangential_force[:, None] * t  # on j from i
    total = np.zeros((40, 2))
    np.add.at(total, snap.contacts[:, 1], f)
    np.add.at(total, snap.contacts[:, 0], -f)
    np.testing.assert_allclose(total, atoms[:, 4:6], atol=1e-8 * np.abs(f).max())
    area = np.linalg.det(snap.box)
    sigma = np.einsum("ca,cb->ab", snap.branch, f) / area  # sigma[a, b] = sum l_a f_b / A
    pxx, pyy, pxy = np.loadtxt(DATA / "stress.txt")[0, 1:4]
    np.testing.assert_allclose([sigma[0, 0], sigma[1, 1], sigma[0, 1]], [pxx, pyy, pxy], rtol=1e-8)
    # the tangential sign matters at this tolerance: flipping it moves sigma_xy by more
    flipped = snap.normal_force[:, None] * n - snap.tangential_force[:, None] * t
    sxy = np.einsum("c,c->", snap.branch[:, 0], flipped[:, 1]) / area
    assert abs(sxy - pxy) > 1e-8 * abs(pxy)


def test_from_lammps_round_trip_through_npz(tmp_path):
    snaps = _load()
    path = io.write_snapshot(tmp_path / "s.npz", **snaps[-1])
    snap = topology.read_snapshot(path)
    assert snap.meta["timestep"] == 61000
    np.testing.assert_array_equal(snap.contacts, snaps[-1]["contacts"])


def test_from_lammps_errors(tmp_path):
    bad = tmp_path / "atoms.dump"
    bad.write_text((DATA / "atoms.dump").read_text().replace(" radius ", " rad "))
    with pytest.raises(ValueError, match="radius"):
        lammps.from_lammps(bad, DATA / "pairs.dump")
    with pytest.raises(ValueError, match="TIMESTEP"):
        lammps.from_lammps(DATA / "README.md", DATA / "pairs.dump")
    lone = tmp_path / "pairs.dump"
    lone.write_text(
        (DATA / "pairs.dump")
        .read_text()
        .replace("59000", "1", 1)
        .replace("60000", "2", 1)
        .replace("61000", "3", 1)
    )
    with pytest.raises(ValueError, match="share no timestep"):
        lammps.from_lammps(DATA / "atoms.dump", lone)


def test_from_lammps_tilted_box_and_diameter_column(tmp_path):
    # a square lattice (spacing 1, disks of diameter 1.01) in a cell sheared by xy = 2
    # (an integer number of lattice spacings, so the lattice stays periodic); every bond
    # carries a repulsive normal force 1e-3 along the branch and no shear force
    nx, ny, xy = 4, 3, 2.0
    ids, xs = [], []
    for a in range(nx):
        for b in range(ny):
            ids.append(len(ids) + 1)
            xs.append((a + 0.3, b + 0.4))
    xs = np.array(xs)
    box = np.array([[nx, xy], [0.0, ny]])
    frac = xs @ np.linalg.inv(box).T
    xs = (frac - np.floor(frac)) @ box.T
    lo = np.array([-1.0, -0.5])
    head = "ITEM: TIMESTEP\n7\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS xy xz yz pp pp pp\n"
    bounds = (
        f"{lo[0] + min(0, xy)} {lo[0] + nx + max(0, xy)} {xy}\n{lo[1]} {lo[1] + ny} 0\n-0.5 0.5 0\n"
    )
    rows = "\n".join(f"{i} 1.01 {x + lo[0]} {y + lo[1]}" for i, (x, y) in zip(ids, xs, strict=True))
    atoms = tmp_path / "atoms.dump"
    atoms.write_text(
        head.format(n=len(ids)) + bounds + "ITEM: ATOMS id diameter x y\n" + rows + "\n"
    )
    pairs = []
    for i in range(len(ids)):
        for j in range(len(ids)):
            images = [xs[j] - xs[i] + box @ (a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
            d = min(images, key=np.linalg.norm)
            if i < j and np.linalg.norm(d) < 1.005:
                f1 = -1e-3 * d / np.linalg.norm(d)  # on atom 1 (i), pushed away from j
                pairs.append(f"{ids[i]} {ids[j]} {f1[0]} {f1[1]} 0 0 0 0 0")
    local = tmp_path / "pairs.dump"
    local.write_text(
        "ITEM: TIMESTEP\n7\nITEM: NUMBER OF ENTRIES\n"
        + f"{len(pairs)}\nITEM: BOX BOUNDS xy xz yz pp pp pp\n"
        + bounds
        + "ITEM: ENTRIES c_1[1] c_1[2] c_2[1] c_2[2] c_2[3] c_2[4] c_2[5] c_2[6] c_2[7]\n"
        + "\n".join(pairs)
        + "\n"
    )
    names = {**compute_columns("1", "patom1 patom2"),
             **compute_columns("2", "fx fy fz p1 p2 p3 p4")}
    (snap,) = lammps.from_lammps(atoms, local, columns=names)
    snap = topology.read_snapshot(snap)
    np.testing.assert_allclose(snap.box, box, atol=1e-12)
    assert snap.num_contacts == 2 * nx * ny  # the four bonds of each site, counted once
    np.testing.assert_allclose(np.linalg.norm(snap.branch, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(snap.normal_force, 1e-3, rtol=1e-9)
    np.testing.assert_allclose(snap.tangential_force, 0.0, atol=1e-15)
    np.testing.assert_allclose(snap.radii, 0.505)
    faces = topology.faces(topology.load_bearing_graph(snap))
    assert faces.cellular and np.all(faces.valence == 4)


def _local_dump_with(tmp_path, names, name="pairs.dump"):
    """tests/data's local dump with only the columns ``names``, in that order."""
    text = (DATA / "pairs.dump").read_text()
    header = "ITEM: ENTRIES patom1 patom2 fx fy fz p1 p2 p3 p4"
    full = header.split()[2:]
    keep = [full.index(n) for n in names]
    out, take = [], False
    for line in text.splitlines():
        if line.startswith("ITEM: ENTRIES"):
            out.append("ITEM: ENTRIES " + " ".join(names))
            take = True
        elif line.startswith("ITEM:"):
            out.append(line)
            take = False
        elif take and line.strip():
            row = line.split()
            out.append(" ".join(row[k] for k in keep))
        else:
            out.append(line)
    path = tmp_path / name
    path.write_text("\n".join(out) + "\n")
    return path


def _same(a, b):
    # the same numbers read from the same strings: identical to the last bit
    for s, t in zip(a, b, strict=True):
        for key in io.SNAPSHOT_KEYS[:-1]:
            np.testing.assert_array_equal(s[key], t[key], err_msg=key)


def test_pair_columns_are_found_by_name_with_or_without_fz(tmp_path):
    ref = _load()
    # 2D without fz and p3, and in another order: position-based reading would take the
    # shear force from the wrong columns
    no_fz = _local_dump_with(tmp_path, ["p2", "p1", "patom2", "fy", "patom1", "fx"], "a.dump")
    _same(lammps.from_lammps(DATA / "atoms.dump", no_fz), ref)
    with_fz = _local_dump_with(tmp_path, ["patom1", "patom2", "fx", "fy", "fz", "p1", "p2"],
                               "b.dump")
    _same(lammps.from_lammps(DATA / "atoms.dump", with_fz), ref)


def test_missing_pair_column_is_named(tmp_path):
    no_p2 = _local_dump_with(tmp_path, ["patom1", "patom2", "fx", "fy", "fz", "p1"])
    with pytest.raises(ValueError, match=r"timestep 59000: no column 'p2'"):
        lammps.from_lammps(DATA / "atoms.dump", no_p2)
    # a header that names computes: the message says how to map them
    computes = tmp_path / "c.dump"
    computes.write_text((DATA / "pairs.dump").read_text().replace(
        "ITEM: ENTRIES patom1 patom2 fx fy fz p1 p2 p3 p4",
        "ITEM: ENTRIES c_pid[1] c_pid[2] c_pf[1] c_pf[2] c_pf[3] c_pf[4] c_pf[5] c_pf[6] c_pf[7]"))
    with pytest.raises(ValueError, match=r"no column 'patom1'.*compute_columns"):
        lammps.from_lammps(DATA / "atoms.dump", computes)
    names = {**compute_columns("pid", "patom1 patom2"),
             **compute_columns("pf", "fx fy fz p1 p2 p3 p4")}
    _same(lammps.from_lammps(DATA / "atoms.dump", computes, columns=names), _load())


def test_from_lammps_reads_gzipped_dumps(tmp_path):
    import gzip

    for name in ("atoms.dump", "pairs.dump"):
        (tmp_path / f"{name}.gz").write_bytes(gzip.compress((DATA / name).read_bytes()))
    _same(lammps.from_lammps(tmp_path / "atoms.dump.gz", tmp_path / "pairs.dump.gz"), _load())


def test_size_order_and_truncated_dump(tmp_path):
    ref, by_size = _load()[0], lammps.from_lammps(DATA / "atoms.dump", DATA / "pairs.dump",
                                               order="size")[0]
    assert np.all(np.diff(by_size["radii"]) >= 0)
    # the same contacts and forces, relabelled
    key = lambda s: sorted(  # noqa: E731
        (round(float(np.linalg.norm(s["positions"][j] - s["positions"][i])), 9), fn)
        for (i, j), fn in zip(s["contacts"], s["normal_force"].round(15), strict=True))
    assert key(ref) == key(by_size)
    with pytest.raises(ValueError, match="order"):
        lammps.from_lammps(DATA / "atoms.dump", DATA / "pairs.dump", order="type")
    cut = tmp_path / "atoms.dump"
    cut.write_text("\n".join((DATA / "atoms.dump").read_text().splitlines()[:-1]) + "\n")
    with pytest.raises(ValueError, match="header says 40 rows"):
        lammps.from_lammps(cut, DATA / "pairs.dump")
