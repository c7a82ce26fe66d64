"""``granjax export``: snapshots as LAMMPS dumps (read back by ``granjax.lammps.from_lammps``)
and as extended XYZ; OVITO opens both when it is installed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from granjax import io, lammps, runs, topology
from granjax.cli import main

DATA = Path(__file__).parent / "data" / "lammps"


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A run folder of two 40-disk snapshots (LAMMPS's, tests/data) with a step in meta."""
    root = tmp_path_factory.mktemp("run")
    for k, snap in enumerate(lammps.from_lammps(DATA / "atoms.dump", DATA / "pairs.dump")[1:]):
        snap["meta"] = {"strain": 0.01 * (k + 1), "step": 1000 * (k + 1), "friction": 0.5}
        io.write_snapshot(root / runs.SNAPSHOTS / runs.snapshot_name(0, 0.01 * (k + 1)), **snap)
    return root


def _tilted():
    """A square lattice (spacing 1, radius 0.505) in a cell tilted by xy = 1.3 (not a
    lattice vector, so the bonds across the tilted boundary are not all of length 1), with
    random repulsive normal and signed tangential forces."""
    nx, ny, xy = 5, 4, 1.3
    box = np.array([[nx, xy], [0.0, ny]])
    xs = np.array([(a + 0.3, b + 0.4) for a in range(nx) for b in range(ny)], float)
    inv = np.linalg.inv(box)
    xs = xs - np.floor(xs @ inv.T) @ box.T
    contacts, shifts = [], []
    trial = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    for i in range(len(xs)):
        for j in range(i + 1, len(xs)):
            s = min(trial, key=lambda s: np.linalg.norm(xs[j] + box @ s - xs[i]))
            if np.linalg.norm(xs[j] + box @ s - xs[i]) < 1.01:
                contacts.append((i, j))
                shifts.append(s)
    rng = np.random.default_rng(0)
    m = len(contacts)
    return {"box": box, "positions": xs, "radii": np.full(len(xs), 0.505),
            "contacts": np.array(contacts), "shifts": np.array(shifts),
            "normal_force": rng.uniform(0.1, 1.0, m), "tangential_force": rng.uniform(-0.3, 0.3, m),
            "meta": {"strain": 0.25, "step": 7}}


def _assert_same(back, snap, *, box_rtol=0.0):
    # positions and radii are the printed doubles (17 digits) as they are; the forces go through
    # n = l / |l| twice (export, import), a few ulp of the largest force; the box of a tilted
    # cell through LAMMPS's bounds (xhi + xy) - xy, one ulp
    np.testing.assert_allclose(back["box"], snap.box, rtol=box_rtol, atol=0)
    np.testing.assert_allclose(back["positions"], snap.positions, rtol=0,
                               atol=4 * np.finfo(float).eps * np.abs(snap.box).max())
    np.testing.assert_array_equal(back["radii"], snap.radii)
    np.testing.assert_array_equal(back["contacts"], snap.contacts)
    np.testing.assert_array_equal(back["shifts"], snap.shifts)
    scale = np.abs(snap.normal_force).max()
    for key in ("normal_force", "tangential_force"):
        np.testing.assert_allclose(back[key], getattr(snap, key), rtol=0, atol=1e-14 * scale)


def test_export_lammps_round_trip(run_folder, tmp_path, capsys):
    out = tmp_path / "lmp"
    assert main(["export", str(run_folder), "--format", "lammps", "--out", str(out)]) == 0
    assert "4 files" in capsys.readouterr().out
    for path in runs.snapshot_files(run_folder):
        name = path.stem
        atoms, pairs = out / f"{name}.dump", out / f"{name}.contacts.dump"
        lines = atoms.read_text().splitlines()
        assert lines[8] == "ITEM: ATOMS id type radius x y vx vy fx fy"
        assert "ITEM: ENTRIES patom1 patom2 fx fy fz p1 p2 p3" in pairs.read_text()
        snap = topology.read_snapshot(path)
        (back,) = lammps.from_lammps(atoms, pairs)
        assert back["meta"]["timestep"] == snap.meta["step"]
        _assert_same(back, snap)
        # the per-atom force is the sum of the contact forces (LAMMPS's fx fy at rest)
        rows = np.loadtxt(atoms, skiprows=9)
        np.testing.assert_array_equal(rows[:, 1], np.where(snap.radii == 0.5, 1, 2))
        _, _, net = io.snapshot_forces(snap)
        np.testing.assert_array_equal(rows[:, 7:9], net)


def test_export_lammps_tilted_cell(tmp_path):
    snap = topology.read_snapshot(_tilted())
    a, p = lammps.write_snapshot_dumps(snap, tmp_path / "t.dump", tmp_path / "t.contacts.dump.gz")
    assert "ITEM: BOX BOUNDS xy xz yz pp pp pp" in a.read_text()
    (back,) = lammps.from_lammps(a, p)
    assert back["meta"]["timestep"] == 7
    _assert_same(back, snap, box_rtol=np.finfo(float).eps)
    bad = dict(_tilted(), box=np.array([[5.0, 1.3], [0.2, 4.0]]))
    with pytest.raises(ValueError, match=r"box\[1, 0\]"):
        lammps.format_snapshot_dumps(bad)


def test_export_extxyz_round_trip(run_folder, tmp_path):
    out = tmp_path / "xyz"
    assert main(["export", str(run_folder), "--format", "extxyz", "--out", str(out)]) == 0
    for path in runs.snapshot_files(run_folder):
        snap = topology.read_snapshot(path)
        back = io.read_extxyz(out / f"{path.stem}.extxyz")
        np.testing.assert_array_equal(back["box"], snap.box)  # 17 digits read back exactly
        np.testing.assert_array_equal(back["positions"], snap.positions)
        np.testing.assert_array_equal(back["radii"], snap.radii)
        np.testing.assert_array_equal(back["forces"], io.snapshot_forces(snap)[2])
        np.testing.assert_array_equal(back["ids"], np.arange(1, snap.num_particles + 1))
        assert back["info"]["pbc"] == "T T F"
        assert back["info"]["strain"] == snap.meta["strain"]
        assert sorted(set(back["species"])) == ["T1", "T2"]
    tilted = topology.read_snapshot(_tilted())
    back = io.read_extxyz(io.write_extxyz(tmp_path / "t.extxyz", tilted))
    np.testing.assert_array_equal(back["box"], tilted.box)


@pytest.mark.skipif(importlib.util.find_spec("ovito") is None, reason="ovito not installed")
def test_ovito_opens_the_exports(run_folder, tmp_path):
    from ovito.io import import_file
    from ovito.modifiers import LoadTrajectoryModifier

    out = tmp_path / "lmp"
    assert main(["export", str(run_folder), "--format", "lammps", "--out", str(out)]) == 0
    assert main(["export", str(run_folder), "--format", "extxyz", "--out", str(out)]) == 0
    path = runs.snapshot_files(run_folder)[0]
    snap = topology.read_snapshot(path)
    pipeline = import_file(str(out / f"{path.stem}.dump"))
    bonds = LoadTrajectoryModifier()
    bonds.source.load(str(out / f"{path.stem}.contacts.dump"),
                      columns=["Particle Identifiers.1", "Particle Identifiers.2",
                               "fx", "fy", "fz", "p1", "p2", "p3"])
    pipeline.modifiers.append(bonds)
    for data in (pipeline.compute(), import_file(str(out / f"{path.stem}.extxyz")).compute()):
        assert data.particles.count == snap.num_particles
        order = np.argsort(np.asarray(data.particles["Particle Identifier"]))
        np.testing.assert_array_equal(np.asarray(data.particles["Radius"])[order], snap.radii)
        np.testing.assert_array_equal(np.asarray(data.cell[:2, :2]), snap.box)
        assert tuple(data.cell.pbc[:2]) == (True, True)
    data = pipeline.compute()
    assert data.particles.bonds.count == snap.num_contacts
    # bonds between the dump's rows (ids 1..N in granjax's order): the snapshot's contacts
    topo = np.sort(np.asarray(data.particles.bonds["Topology"]), axis=1)
    mine = snap.contacts
    np.testing.assert_array_equal(topo[np.lexsort(topo.T[::-1])], mine[np.lexsort(mine.T[::-1])])


def test_velocities_of_a_snapshot_are_the_dumps_vx_vy(tmp_path):
    # a snapshot with velocities (the DEM writes them) exports them as vx vy, printed with 17
    # significant digits, so they read back exactly; one without gets zeros
    snap = _tilted()
    vel = np.random.default_rng(1).normal(size=(len(snap["radii"]), 2)) * 1e-3
    path = io.write_snapshot(tmp_path / "v.npz", **snap, velocities=vel)
    back = topology.read_snapshot(path)
    np.testing.assert_array_equal(back.velocities, vel)
    atoms, _ = lammps.format_snapshot_dumps(back)
    rows = atoms.splitlines()
    start = next(k for k, ln in enumerate(rows) if ln.startswith("ITEM: ATOMS")) + 1
    table = np.array([[float(x) for x in ln.split()] for ln in rows[start:]])
    cols = rows[start - 1].split()[2:]
    order = np.argsort(table[:, cols.index("id")])
    np.testing.assert_array_equal(table[order][:, [cols.index("vx"), cols.index("vy")]], vel)
    atoms0, _ = lammps.format_snapshot_dumps(topology.read_snapshot(
        io.write_snapshot(tmp_path / "n.npz", **snap)))
    assert topology.read_snapshot(tmp_path / "n.npz").velocities is None
    rows0 = atoms0.splitlines()
    table0 = np.array([[float(x) for x in ln.split()] for ln in rows0[start:]])
    assert np.all(table0[:, [cols.index("vx"), cols.index("vy")]] == 0)
    with pytest.raises(ValueError, match="velocities"):
        io.write_snapshot(tmp_path / "bad.npz", **snap, velocities=vel[:-1])
