"""``granjax.trajectory``: snapshots as GSD frames, read back exactly (as the .npz of
``granjax.io.write_snapshot`` loads), the cell and positions as ``gsd.hoomd`` (and so OVITO)
reads them, resume truncation, and ``granjax analyze`` / ``granjax export`` on trajectories."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granjax import io, runs, trajectory
from granjax.cli import main

gsd_hoomd = pytest.importorskip("gsd.hoomd")

DATA = Path(__file__).parent / "data"
PACKING = DATA / "packing40" / "a000_strain0.00000.npz"
CRITICAL = DATA / "critical676" / "a000_strain0.25000.npz"


def _load(path) -> dict:
    """A snapshot file's arrays, ``meta`` as its JSON string (as write_snapshot takes it)."""
    with np.load(path) as z:
        snap = {k: z[k] for k in z.files}
    snap["meta"] = str(snap["meta"])
    return snap


def _synthetic(seed=0, n=12, m=9, tilt=0.0, step=100, strain=0.05, velocities=True):
    """A snapshot dict with random values of every key (positions partly outside the cell,
    to exercise the image flags), int32 contacts as the DEM gives them, meta a dict."""
    rng = np.random.default_rng(seed)
    box = np.array([[7.3, tilt], [0.0, 5.1]])
    frac = rng.uniform(-0.2, 1.2, (n, 2))
    snap = {
        "box": box,
        "positions": frac @ box.T,
        "radii": rng.choice([0.5, 0.75], n),
        "contacts": np.sort(rng.choice(n, (m, 2), replace=True), axis=1).astype(np.int32),
        "shifts": rng.integers(-1, 2, (m, 2)),
        "normal_force": rng.uniform(0, 1, m),
        "tangential_force": rng.uniform(-0.3, 0.3, m),
        "meta": {"step": step, "strain": strain, "friction": 0.5, "note": "μ ≠ 0",
                 "stress": rng.normal(size=(2, 2)).tolist()},
    }
    if velocities:
        snap["velocities"] = rng.normal(size=(n, 2))
    return snap


def _npz(tmp_path, snap, name="ref.npz") -> dict:
    """What numpy.load gives from the .npz that io.write_snapshot writes of ``snap``."""
    path = io.write_snapshot(tmp_path / name, **snap)
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _assert_identical(got: dict, want: dict):
    assert list(got) == list(want)
    for key in want:
        assert got[key].dtype == want[key].dtype, key
        assert got[key].shape == want[key].shape, key
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


@pytest.mark.parametrize("tilt", [0.0, 2.9, -1.7])
@pytest.mark.parametrize("velocities", [True, False])
def test_frame_is_the_snapshot_exactly(tmp_path, tilt, velocities):
    snaps = [_synthetic(seed=k, tilt=tilt, step=10 * k, strain=0.01 * k,
                        velocities=velocities) for k in range(3)]
    path = tmp_path / "trajectory" / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        for snap in snaps:
            w.append(snap)
    frames = trajectory.read_trajectory(path)
    assert [f.step for f in frames] == [0, 10, 20]
    assert [f.strain for f in frames] == [0.0, 0.01, 0.02]
    assert [f.name for f in frames] == ["a000_strain0.00000", "a000_strain0.01000",
                                        "a000_strain0.02000"]
    for k, snap in enumerate(snaps):
        want = _npz(tmp_path, snap, f"s{k}.npz")
        _assert_identical(frames[k].snapshot, want)
        _assert_identical(trajectory.frame_snapshot(path, k), want)
        np.testing.assert_array_equal(frames[k].stress, snap["meta"]["stress"])
        assert frames[k].spins is None
    _assert_identical(trajectory.frame_snapshot(path, -1), _npz(tmp_path, snaps[-1]))
    assert trajectory.frame_count(path) == 3


def test_frame_keeps_the_rolling_moment(tmp_path):
    """A snapshot of a law with rolling resistance (its per-contact ``rolling_moment``) comes
    back from the trajectory as the .npz holds it."""
    snaps = []
    for k in range(2):
        snap = _synthetic(seed=k, step=10 * k, strain=0.01 * k)
        snap["rolling_moment"] = np.random.default_rng(k).normal(size=9)
        snaps.append(snap)
    path = tmp_path / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        for snap in snaps:
            w.append(snap)
    for k, snap in enumerate(snaps):
        want = _npz(tmp_path, snap, f"s{k}.npz")
        assert "rolling_moment" in want
        _assert_identical(trajectory.frame_snapshot(path, k), want)


@pytest.mark.parametrize("source", [PACKING, CRITICAL], ids=["packing40", "critical676"])
def test_real_snapshot_round_trip(tmp_path, source):
    with np.load(source) as z:
        snap = {k: z[k] for k in z.files}
    path = tmp_path / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        w.append(snap)  # meta a 0-d str array, as loaded
    # the stored file predates the format's version key, which today's snapshots carry
    snap.setdefault("format_version", np.asarray(io.SNAPSHOT_FORMAT_VERSION, np.int64))
    _assert_identical(trajectory.frame_snapshot(path, 0), snap)
    # the same snapshot goes through write_snapshot to the same .npz contents
    _assert_identical(trajectory.frame_snapshot(path, 0), _npz(tmp_path, _load(source)))


def test_gsd_reads_the_cell_and_positions_as_ovito_would(tmp_path):
    """gsd.hoomd's own reader: box [Lx, Ly, 1, t/Ly, 0, 0], 2D, positions inside the centred
    box [-1/2, 1/2) in fractional coordinates of the float32 box, image flags that give the
    granjax positions back (x = position + H image + H (1/2, 1/2)), diameters 2r, velocities
    and spins."""
    snap = _synthetic(seed=3, n=40, tilt=2.9)
    spins = np.random.default_rng(1).normal(size=40)
    path = tmp_path / "a001.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        w.append(snap, spins=spins)
    with gsd_hoomd.open(path) as traj:
        frame = traj[0]
    h = snap["box"]
    box = frame.configuration.box
    assert frame.configuration.dimensions == 2
    assert frame.configuration.step == 100
    np.testing.assert_array_equal(box, np.array([7.3, 5.1, 1.0, 2.9 / 5.1, 0, 0], np.float32))
    pos = frame.particles.position.astype(np.float64)
    np.testing.assert_array_equal(pos[:, 2], 0)
    fy = pos[:, 1] / box[1]
    fx = (pos[:, 0] - box[3] * pos[:, 1]) / box[0]
    assert np.all((fx >= -0.5) & (fx < 0.5)) and np.all((fy >= -0.5) & (fy < 0.5))
    img = frame.particles.image
    np.testing.assert_array_equal(img[:, 2], 0)
    back = pos[:, :2] + img[:, :2] @ h.T + h @ [0.5, 0.5]
    np.testing.assert_allclose(back, snap["positions"], rtol=0, atol=1e-5)
    assert np.any(img[:, :2] != 0)  # some positions were outside the cell
    np.testing.assert_array_equal(frame.particles.diameter,
                                  (2 * snap["radii"]).astype(np.float32))
    np.testing.assert_allclose(frame.particles.velocity[:, :2], snap["velocities"], rtol=1e-6)
    np.testing.assert_array_equal(frame.particles.velocity[:, 2], 0)
    np.testing.assert_array_equal(frame.log["particles/spin"], spins)
    assert frame.log["particles/spin"].dtype == np.float64
    assert frame.particles.types == ["T1", "T2"]
    np.testing.assert_array_equal(frame.particles.typeid, (snap["radii"] > 0.5).astype(int))
    np.testing.assert_array_equal(trajectory.read_trajectory(path)[0].spins, spins)


@pytest.mark.skipif(importlib.util.find_spec("ovito") is None, reason="ovito not installed")
def test_ovito_opens_the_trajectory(tmp_path):
    """OVITO's GSD reader: the 2D cell H (float32) with its origin at -H (1/2, 1/2), the
    positions and image flags that give the granjax positions back, radii, velocities, the
    spin property and the step of each frame."""
    from ovito.io import import_file

    snaps = [_synthetic(seed=3, n=40, tilt=2.9), _synthetic(seed=4, n=40, tilt=3.3, step=200)]
    spins = [np.arange(40.0), -np.arange(40.0)]
    path = tmp_path / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        for snap, spin in zip(snaps, spins, strict=True):
            w.append(snap, spins=spin)
    pipeline = import_file(str(path))
    assert pipeline.num_frames == 2
    for k, snap in enumerate(snaps):
        data = pipeline.compute(k)
        h = snap["box"]
        cell = np.asarray(data.cell[...])
        assert data.cell.is2D and tuple(data.cell.pbc[:2]) == (True, True)
        np.testing.assert_array_equal(cell[:2, :2], h.astype(np.float32))
        np.testing.assert_allclose(cell[:2, 3], -h @ [0.5, 0.5], rtol=1e-6)
        pos = np.asarray(data.particles.positions)
        image = np.asarray(data.particles["Periodic Image"])
        back = pos[:, :2] + image[:, :2] @ h.T - cell[:2, 3]
        np.testing.assert_allclose(back, snap["positions"], rtol=0, atol=1e-5)
        np.testing.assert_allclose(np.asarray(data.particles["Radius"]), snap["radii"])
        np.testing.assert_allclose(np.asarray(data.particles["Velocity"])[:, :2],
                                   snap["velocities"], rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(data.particles["spin"]), spins[k])
        assert data.attributes["Timestep"] == snap["meta"]["step"]


def test_positions_on_the_upper_face_after_rounding(tmp_path):
    """Fractions just below 1 round (float32) onto the centred box's upper face L/2: they are
    moved one ulp inside, and the exact record is unchanged."""
    box = np.array([[3.0, 0.7], [0.0, 3.0]])
    frac = np.array([[1 - 1e-12, 0.3], [0.2, 1 - 1e-12], [1 - 1e-12, 1 - 1e-12], [0.0, 0.0]])
    snap = {"box": box, "positions": frac @ box.T, "radii": np.full(4, 0.4),
            "contacts": np.zeros((0, 2), int), "shifts": np.zeros((0, 2), int),
            "normal_force": np.zeros(0), "tangential_force": np.zeros(0),
            "meta": {"step": 0}}
    path = tmp_path / "edge.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        w.append(snap)
    with gsd_hoomd.open(path) as traj:
        frame = traj[0]
    b, pos = frame.configuration.box, frame.particles.position.astype(np.float64)
    fy = pos[:, 1] / b[1]
    fx = (pos[:, 0] - b[3] * pos[:, 1]) / b[0]
    assert np.all((fx >= -0.5) & (fx < 0.5)) and np.all((fy >= -0.5) & (fy < 0.5))
    got = trajectory.frame_snapshot(path, 0)
    _assert_identical(got, _npz(tmp_path, snap))
    assert got["contacts"].shape == (0, 2) and got["normal_force"].shape == (0,)
    assert trajectory.read_trajectory(path)[0].name == "edge_step0"  # no strain recorded


def test_resume_truncates_to_the_checkpoint_step(tmp_path):
    path = tmp_path / "trajectory" / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        for k in range(4):
            w.append(_synthetic(seed=k, step=10 * k, strain=0.001 * k), spins=np.full(12, k))
        assert len(w) == 4 and w.last_step == 30
    before = trajectory.read_trajectory(path)

    # resumed from a checkpoint at step 15: the frames at 20 and 30 were written after it
    with trajectory.TrajectoryWriter(path, resume_step=15) as w:
        assert len(w) == 2 and w.last_step == 10
        with pytest.raises(ValueError, match="step = 10 must exceed the last frame's step 10"):
            w.append(_synthetic(seed=9, step=10))
        with pytest.raises(ValueError, match="particles/spin is missing from this "
                           "frame, unlike frame 0"):
            w.append(_synthetic(seed=7, step=20, strain=0.002))
        with pytest.raises(ValueError, match="granjax/velocities is missing from"):
            w.append(_synthetic(seed=7, step=20, strain=0.002, velocities=False),
                     spins=np.zeros(12))
        w.append(_synthetic(seed=7, step=20, strain=0.002), spins=np.full(12, 7.0))
        w.append(_synthetic(seed=8, step=30, strain=0.003), spins=np.full(12, 8.0))
    after = trajectory.read_trajectory(path)
    assert [f.step for f in after] == [0, 10, 20, 30]
    for k in (0, 1):
        _assert_identical(after[k].snapshot, before[k].snapshot)
        np.testing.assert_array_equal(after[k].spins, np.full(12, k))
    for k, seed in ((2, 7), (3, 8)):
        _assert_identical(after[k].snapshot,
                          _npz(tmp_path, _synthetic(seed=seed, step=10 * k, strain=0.001 * k)))
        np.testing.assert_array_equal(after[k].spins, np.full(12, seed))

    # a checkpoint past every frame keeps the file as it is; so does one at the last frame
    size = path.stat().st_size
    for step in (30, 1000):
        with trajectory.TrajectoryWriter(path, resume_step=step) as w:
            assert len(w) == 4 and w.last_step == 30
        assert path.stat().st_size == size
    # a checkpoint before the first frame leaves an empty file to append to
    with trajectory.TrajectoryWriter(path, resume_step=0) as w:
        assert len(w) == 1
    with trajectory.TrajectoryWriter(tmp_path / "new.gsd", resume_step=50) as w:
        assert len(w) == 0 and w.last_step is None
        w.append(_synthetic(step=60))
    assert trajectory.frame_count(tmp_path / "new.gsd") == 1
    assert not list(path.parent.glob(".*"))  # no temporary file left


def test_names_of_revisited_strains_carry_the_step(tmp_path):
    path = tmp_path / "a002.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        for step, strain in ((0, 0.0), (10, 0.01), (20, 0.0), (30, -0.01)):
            w.append(_synthetic(step=step, strain=strain))
    assert [f.name for f in trajectory.read_trajectory(path)] == [
        "a002_strain0.00000_step0", "a002_strain0.01000", "a002_strain0.00000_step20",
        "a002_strain-0.01000"]


def test_keyword_arrays_and_overrides(tmp_path):
    snap = _synthetic(velocities=False)
    path = tmp_path / "a000.gsd"
    with trajectory.TrajectoryWriter(path) as w:
        w.append(**snap, step=5, strain=0.5, stress=np.eye(2))
    frame = trajectory.read_trajectory(path)[0]
    assert (frame.step, frame.strain) == (5, 0.5)
    np.testing.assert_array_equal(frame.stress, np.eye(2))
    _assert_identical(frame.snapshot, _npz(tmp_path, snap))  # meta kept as given


@pytest.mark.parametrize("change, message", [
    ({"extra": 1}, r"unknown keys \['extra'\]"),
    ({"radii": np.ones(3)}, "radii has shape"),
    ({"box": np.array([[7.3, 0.0], [0.4, 5.1]])}, "must be upper triangular"),
    ({"meta": {"strain": 0.1}}, "step = None must be an integer >= 0"),
    ({"positions": np.full((12, 2), np.nan)}, "positions has non-finite values"),
    ({"contacts": np.zeros(3, int)}, r"contacts has shape \(3,\), expected \(C, 2\)"),
    ({"meta": "{step: 1"}, "meta is not valid JSON"),
])
def test_bad_frames(tmp_path, change, message):
    with trajectory.TrajectoryWriter(tmp_path / "bad.gsd") as w:
        with pytest.raises(ValueError, match=message):
            w.append({**_synthetic(), **change})
        with pytest.raises(ValueError, match=r"spins has shape \(3,\), expected \(12,\)"):
            w.append(_synthetic(), spins=np.zeros(3))
        assert len(w) == 0


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="resume_step = -1 must be an integer >= 0"):
        trajectory.TrajectoryWriter(tmp_path / "a.gsd", resume_step=-1)
    with pytest.raises(ValueError, match="no such file"):
        trajectory.read_trajectory(tmp_path / "missing.gsd")
    junk = tmp_path / "junk.gsd"
    junk.write_bytes(b"not a gsd file at all" * 10)
    with pytest.raises(ValueError, match="cannot read as a GSD trajectory"):
        trajectory.read_trajectory(junk)
    with pytest.raises(ValueError, match="cannot read as a GSD trajectory"):
        trajectory.TrajectoryWriter(junk, resume_step=0)
    plain = tmp_path / "plain.gsd"  # a hoomd file of another program: no granjax record
    with gsd_hoomd.open(plain, "w") as f:
        frame = gsd_hoomd.Frame()
        frame.particles.N = 1
        f.append(frame)
    with pytest.raises(ValueError, match="frame 0 has no log/granjax/box"):
        trajectory.read_trajectory(plain)
    with trajectory.TrajectoryWriter(tmp_path / "one.gsd") as w:
        w.append(_synthetic())
    with pytest.raises(ValueError, match="index = 1 out of range for 1 frame"):
        trajectory.frame_snapshot(tmp_path / "one.gsd", 1)


def _trajectory_run(tmp_path) -> tuple[Path, list[dict]]:
    """A run folder with only a checkpoint and trajectory/a000.gsd of two frames (the 40-disk
    packing, the second a step later with the strain 0.1)."""
    snap = _load(PACKING)
    second = dict(snap, meta=json.dumps({**io.snapshot_meta(snap), "step": 1, "strain": 0.1}))
    run = tmp_path / "run"
    with trajectory.TrajectoryWriter(run / trajectory.FOLDER / trajectory.trajectory_name(0)) as w:
        w.append(snap)
        w.append(second)
    (run / "checkpoint.npz").write_bytes(b"")  # a run folder's other .npz is not a snapshot
    return run, [snap, second]


def test_analyze_reads_trajectories(tmp_path, capsys):
    run, snaps = _trajectory_run(tmp_path)
    for k, snap in enumerate(snaps):
        io.write_snapshot(tmp_path / "npz" / f"s{k}.npz", **snap)
    assert main(["analyze", str(run), "--out", str(tmp_path / "a"), "--figures", "0"]) == 0
    assert main(["analyze", str(tmp_path / "npz"), "--out", str(tmp_path / "b"),
                 "--figures", "0"]) == 0
    capsys.readouterr()
    got = json.loads((tmp_path / "a" / "analysis.json").read_text())
    want = json.loads((tmp_path / "b" / "analysis.json").read_text())
    gsd_file = run / "trajectory" / "a000.gsd"
    assert [g.pop("source") for g in got["graphs"]] == [f"{gsd_file}[0]", f"{gsd_file}[1]"]
    for g in want["graphs"]:
        g.pop("source")
    assert got == want
    # the file itself, and the trajectory folder, name the same frames
    for item in (gsd_file, run / "trajectory"):
        names = [name for name, _, _ in trajectory.snapshot_sources([str(item)])]
        assert names == ["a000_strain0.00000", "a000_strain0.10000"]


def test_a_run_folder_with_snapshots_gives_its_snapshots(tmp_path):
    run, snaps = _trajectory_run(tmp_path)
    io.write_snapshot(run / runs.SNAPSHOTS / runs.snapshot_name(0, 0.0), **snaps[0])
    sources = trajectory.snapshot_sources([str(run)])
    assert [(name, label) for name, label, _ in sources] == [("a000_strain0.00000", None)]
    with pytest.raises(ValueError, match="no .npz snapshot found in"):
        trajectory.snapshot_sources([str(tmp_path / "empty")] if (tmp_path / "empty").mkdir()
                                    is None else [])


def test_export_reads_trajectories(tmp_path, capsys):
    run, snaps = _trajectory_run(tmp_path)
    for k, snap in enumerate(snaps):
        io.write_snapshot(tmp_path / "npz" / f"a000_strain{0.1 * k:.5f}.npz", **snap)
    for fmt in ("extxyz", "lammps"):
        assert main(["export", str(run), "--format", fmt, "--out", str(tmp_path / fmt / "a")]) == 0
        assert main(["export", str(tmp_path / "npz"), "--format", fmt,
                     "--out", str(tmp_path / fmt / "b")]) == 0
        got = sorted(p.name for p in (tmp_path / fmt / "a").iterdir())
        assert got == sorted(p.name for p in (tmp_path / fmt / "b").iterdir())
        assert any(name.startswith("a000_strain0.10000") for name in got)
        for name in got:
            assert (tmp_path / fmt / "a" / name).read_bytes() == \
                (tmp_path / fmt / "b" / name).read_bytes(), name
    # the same frame names from two trajectories are refused, as two snapshots of one name
    other = tmp_path / "other"
    _trajectory_run(other)
    assert main(["export", str(run), str(other / "run"), "--format", "extxyz",
                 "--out", str(tmp_path / "twice")]) == 2
    assert "two snapshots named 'a000_strain0.00000'" in capsys.readouterr().err


def test_missing_gsd_names_the_extra(tmp_path):
    """Without the gsd package: ``import granjax.trajectory`` works, writing or reading says
    which extra to install, and analyze / export stop with that message (exit status 2)."""
    gsd_file = tmp_path / "a000.gsd"
    gsd_file.write_bytes(b"")
    script = f"""
import sys
sys.modules["gsd"] = None  # import gsd raises ImportError
from granjax import trajectory
from granjax.cli import main
try:
    trajectory.TrajectoryWriter({str(tmp_path / 'x.gsd')!r})
except ImportError as exc:
    print("writer:", exc)
print("analyze:", main(["analyze", {str(gsd_file)!r}, "--out", {str(tmp_path / 'o')!r}]))
print("export:", main(["export", {str(gsd_file)!r}, "--format", "extxyz",
                        "--out", {str(tmp_path / 'e')!r}]))
"""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1]))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    extra = "pip install 'granjax[trajectory]'"
    assert "writer: granjax.trajectory needs the 'gsd' package" in done.stdout
    assert extra in done.stdout
    assert "analyze: 2" in done.stdout and "export: 2" in done.stdout
    assert done.stderr.count(extra) == 2
