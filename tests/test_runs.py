"""granjax.runs: the run-folder formats (history.csv, snapshot names, run records, merge)."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from granjax import runs
from granjax.dem.scene import Scene
from granjax.io import _runs
from granjax.runs import HISTORY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
C = len(HISTORY_COLUMNS)


def _rows(n: int, seed: int = 0, assemblies: int = 4) -> np.ndarray:
    """(n, 9) rows: integer assemblies, floats over the whole double range."""
    rng = np.random.default_rng(seed)
    rows = rng.standard_normal((n, C)) * 10.0 ** rng.uniform(-300, 300, (n, C))
    rows[:, runs.column("assembly")] = np.arange(n) % assemblies
    return rows


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_append_then_read_is_bit_exact(tmp_path):
    path = tmp_path / runs.HISTORY
    rows = _rows(40)
    rows[:8, 2] = [0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, 0.1, 1 / 3, 2.0**-1074]
    with runs.HistoryWriter(path) as w:
        for block in np.split(rows, [3, 10, 10, 25]):  # an empty block writes nothing
            w.append(block)
    text = path.read_text()
    assert text.splitlines()[0] == ",".join(HISTORY_COLUMNS)
    assert text.splitlines()[1].split(",")[0] == "0"  # the assembly as an integer
    back = runs.read_history(path)
    assert back.shape == (40, C)
    np.testing.assert_array_equal(_bits(back), _bits(rows))


def test_write_history_is_the_writer_format(tmp_path):
    rows = _rows(7)
    with runs.HistoryWriter(tmp_path / "a.csv") as w:
        w.append(rows)
    runs.write_history(tmp_path / "b.csv", rows)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    runs.write_history(tmp_path / "empty.csv", np.zeros((0, C)))
    assert runs.read_history(tmp_path / "empty.csv").shape == (0, C)
    with pytest.raises(ValueError, match="expected"):
        runs.write_history(tmp_path / "c.csv", rows[:, :5])
    bad = rows.copy()
    bad[0, 0] = 0.5
    with pytest.raises(ValueError, match="'assembly'.*not integers"):
        runs.write_history(tmp_path / "c.csv", bad)
    assert not (tmp_path / "c.csv").exists()


def test_read_history_by_column_names(tmp_path):
    path = tmp_path / "h.csv"
    path.write_text("porosity,assembly,extra,strain\n0.2,1,9,0.001\n0.25,0,9,0.002\n")
    got = runs.read_history(path, ("assembly", "strain", "porosity"))
    np.testing.assert_array_equal(got, [[1, 0.001, 0.2], [0, 0.002, 0.25]])
    with pytest.raises(ValueError, match=r"h\.csv: no column 's11'"):
        runs.read_history(path)
    # np.savetxt's layout (a "# " header, %.18e values) reads the same values
    rows = _rows(5)
    np.savetxt(tmp_path / "s.csv", rows, delimiter=",", header=",".join(HISTORY_COLUMNS))
    np.testing.assert_array_equal(_bits(runs.read_history(tmp_path / "s.csv")), _bits(rows))


def test_partial_last_line_is_ignored_and_repaired(tmp_path):
    path = tmp_path / runs.HISTORY
    rows = _rows(6)
    runs.write_history(path, rows)
    whole = path.read_bytes()
    # killed mid-append: a last line without its newline
    with open(path, "ab") as f:
        f.write(b"1,0.00")
    np.testing.assert_array_equal(_bits(runs.read_history(path)), _bits(rows))
    # a last line with its newline but too few fields is dropped too
    path.write_bytes(whole + b"2,0.003\n")
    np.testing.assert_array_equal(_bits(runs.read_history(path)), _bits(rows))
    # a short line before the last is a damaged file
    path.write_bytes(whole + b"2,0.003\n" + whole.split(b"\n", 1)[1])
    with pytest.raises(ValueError, match="line 8 has 2 fields"):
        runs.read_history(path)
    # the writer cuts the partial line off before appending (no line glued onto it)
    path.write_bytes(whole + b"12")
    more = _rows(3, seed=1)
    with runs.HistoryWriter(path) as w:
        w.append(more)
    np.testing.assert_array_equal(_bits(runs.read_history(path)),
                                  _bits(np.concatenate([rows, more])))
    # a header cut short is rewritten
    path.write_bytes(b"assembly,str")
    with runs.HistoryWriter(path) as w:
        w.append(more)
    np.testing.assert_array_equal(_bits(runs.read_history(path)), _bits(more))


def test_header_only_and_empty_files(tmp_path):
    path = tmp_path / runs.HISTORY
    runs.HistoryWriter(path).close()
    assert path.read_text() == ",".join(HISTORY_COLUMNS) + "\n"
    assert runs.read_history(path).shape == (0, C)
    path.write_text("")
    with pytest.raises(ValueError, match="no header line"):
        runs.read_history(path)


def test_header_mismatch_raises_and_leaves_the_file(tmp_path):
    path = tmp_path / runs.HISTORY
    path.write_text("assembly,strain,p\n0,0.0,1.0\n")
    with pytest.raises(ValueError, match=r"history\.csv: header"):
        runs.HistoryWriter(path)
    (tmp_path / "x.csv").write_text("something else")
    with pytest.raises(ValueError, match=r"x\.csv: not a history file"):
        runs.HistoryWriter(tmp_path / "x.csv")
    assert (tmp_path / "x.csv").read_text() == "something else"
    assert path.read_text() == "assembly,strain,p\n0,0.0,1.0\n"
    with runs.HistoryWriter(path, ("assembly", "strain", "p")) as w:  # its own columns: fine
        w.append([[1, 0.001, 2.0]])
    assert path.read_text().endswith("\n1,0.001,2.0\n")
    with runs.HistoryWriter(path, new=True) as w:  # new: replaced, whatever was there
        pass
    assert runs.read_history(path).shape == (0, C)


def test_truncate_keeps_the_first_rows(tmp_path):
    path = tmp_path / runs.HISTORY
    rows = _rows(10)
    with runs.HistoryWriter(path) as w:
        w.append(rows[:4])
        w.append(rows[4:])
        w.truncate(6)
        np.testing.assert_array_equal(_bits(runs.read_history(path)), _bits(rows[:6]))
        w.append(rows[:2])  # appends go to the new file
        np.testing.assert_array_equal(_bits(runs.read_history(path)),
                                      _bits(np.concatenate([rows[:6], rows[:2]])))
        with pytest.raises(ValueError, match="holds 8 complete rows"):
            w.truncate(9)
        with pytest.raises(ValueError, match="n_rows = -1"):
            w.truncate(-1)
        w.truncate(0)
        assert runs.read_history(path).shape == (0, C)
    with pytest.raises(ValueError, match="closed"):
        w.append(rows)


def test_append_writes_only_its_lines(tmp_path, monkeypatch):
    """Each append is one os.write of just its block, on a file opened in append mode, and
    never an fsync (the cost of an append does not grow with the file)."""
    path = tmp_path / runs.HISTORY
    w = runs.HistoryWriter(path)
    assert fcntl.fcntl(w._fd, fcntl.F_GETFL) & os.O_APPEND
    writes, syncs = [], []
    real_write, real_fsync = os.write, os.fsync
    monkeypatch.setattr(os, "write", lambda fd, data: writes.append(len(data)) or
                        real_write(fd, data))
    monkeypatch.setattr(os, "fsync", lambda fd: syncs.append(fd) or real_fsync(fd))
    block = _rows(4)
    size = len(_runs._format_rows(block, HISTORY_COLUMNS, path))
    for _ in range(200):
        w.append(block)
    assert writes == [size] * 200
    assert syncs == []
    w.sync()
    assert len(syncs) == 1
    w.close()
    assert path.stat().st_size == len(",".join(HISTORY_COLUMNS)) + 1 + 200 * size


def test_column_names():
    assert runs.column("assembly") == 0 and runs.column("path_strain") == C - 1
    # the paper's nine columns first, in their order; the stages' four after them
    assert HISTORY_COLUMNS[:9] == runs.PAPER_HISTORY_COLUMNS
    assert runs.column("inertial_number") == 8
    assert HISTORY_COLUMNS[runs.column("q_over_p")] == "q_over_p"
    with pytest.raises(ValueError, match="allowed: assembly, strain"):
        runs.column("pressure")


@pytest.mark.parametrize("assembly, strain", [(0, 0.0), (7, 0.16), (123, 0.225), (1000, 0.25),
                                              (5, 1e-3)])
def test_snapshot_name_round_trip(assembly, strain):
    name = runs.snapshot_name(assembly, strain)
    assert name == f"a{assembly:03d}_strain{strain:.5f}.npz"
    assert runs.SNAPSHOT_PATTERN.search(name)
    assert runs.parse_snapshot_name(name) == (assembly, strain)
    assert runs.parse_snapshot_name(Path("run", runs.SNAPSHOTS, name)) == (assembly, strain)


def test_snapshot_names_rejected():
    for bad in ("a001_strain0.1.2.npz", "b001_strain0.10000.npz", "a001_strain0.10000.npy",
                "a001_strain.npz", "xa001_strain0.10000.npz"):
        with pytest.raises(ValueError, match="not a snapshot name"):
            runs.parse_snapshot_name(bad)
    with pytest.raises(ValueError, match="assembly"):
        runs.snapshot_name(-1, 0.1)
    with pytest.raises(ValueError, match="strain"):
        runs.snapshot_name(1, float("nan"))


def test_snapshot_files_sorted_by_assembly_then_strain(tmp_path):
    assert runs.snapshot_files(tmp_path) == []
    keys = [(1000, 0.0), (2, 0.25), (2, 0.16), (101, 0.2), (0, 0.0)]
    (tmp_path / runs.SNAPSHOTS).mkdir()
    for a, s in keys:
        (tmp_path / runs.SNAPSHOTS / runs.snapshot_name(a, s)).write_bytes(b"")
    (tmp_path / runs.SNAPSHOTS / "notes.npz").write_bytes(b"")
    got = [runs.parse_snapshot_name(p) for p in runs.snapshot_files(tmp_path)]
    assert got == sorted(keys)


def _run_folder(folder: Path, assemblies: int, *, scene: Scene, snapshots=(0.0, 0.16)):
    """A run folder: history rows for ``assemblies`` at 3 strains, empty snapshot files."""
    rows = []
    for k, s in enumerate((0.0, 0.001, 0.002)):
        for a in range(assemblies):
            row = np.full(C, 0.1 * k + a)
            row[runs.column("assembly")] = a
            row[runs.column("strain")] = s
            row[runs.column("inertial_number")] = scene.inertial_number()
            rows.append(row)
    runs.write_history(folder / runs.HISTORY, np.array(rows))
    (folder / runs.SNAPSHOTS).mkdir()
    for a in range(assemblies):
        for s in snapshots:
            (folder / runs.SNAPSHOTS / runs.snapshot_name(a, s)).write_bytes(f"{a} {s}".encode())
    return np.array(rows)


def test_merge_renumbers_and_links(tmp_path):
    scene = Scene().with_disks(40)
    h0 = _run_folder(tmp_path / "p0", 2, scene=scene)
    h1 = _run_folder(tmp_path / "p1", 3, scene=scene)
    dest = runs.merge([tmp_path / "p0", tmp_path / "p1"], tmp_path / "m",
                      record={"friction": [0.1] * 5, "scene": json.loads(scene.to_json())})
    h1[:, runs.column("assembly")] += 2
    np.testing.assert_array_equal(runs.read_history(dest / runs.HISTORY),
                                  np.concatenate([h0, h1]))
    got = {runs.parse_snapshot_name(p): p.read_bytes() for p in runs.snapshot_files(dest)}
    assert got[(4, 0.16)] == b"2 0.16" and len(got) == 10
    doc = json.loads((dest / runs.MERGED).read_text())
    assert list(doc)[:4] == ["format_version", "parts", "assemblies", "friction"]
    assert (doc["parts"], doc["assemblies"]) == (2, 5)
    info = runs.read_run_info(dest)
    assert (info["assemblies"], info["disks"], info["friction"]) == (5, 40, [0.1] * 5)
    # the mean of five equal values: exact up to the rounding of the sum
    assert info["inertial_number"] == pytest.approx(scene.inertial_number(), rel=1e-15)
    with pytest.raises(ValueError, match="outside 0..1"):
        runs.merge([tmp_path / "p1", tmp_path / "p0"], tmp_path / "m2", assemblies=[2, 2])
    with pytest.raises(ValueError, match="2 entries for 1 parts"):
        runs.merge([tmp_path / "p0"], tmp_path / "m3", assemblies=[2, 2])


def test_run_info_records(tmp_path):
    """The scene from merged.json, else run.json, else the checkpoint; the friction per
    assembly from merged.json, else the checkpoint, else the scene's."""
    scene = Scene(increment=2e-6).with_disks(40)
    run = tmp_path / "run"
    run.mkdir()
    _run_folder(run, 2, scene=scene)
    with pytest.raises(ValueError, match="cannot read the scene"):
        runs.read_run_info(run)
    info = {"scene": scene.to_json(), "friction": [0.3, 0.7], "seeds": [0, 1]}
    np.savez(run / runs.CHECKPOINT, info=np.asarray(json.dumps(info)))
    assert runs.checkpoint_info(run) == info
    got = runs.read_run_info(run)
    assert (got["increment"], got["friction"], got["scene"]) == (2e-6, [0.3, 0.7], scene)
    other = Scene(increment=5e-6).with_disks(40)
    (run / runs.RUN_RECORD).write_text(json.dumps({"scene": json.loads(other.to_json())}))
    got = runs.read_run_info(run)
    assert (got["increment"], got["friction"]) == (5e-6, [0.3, 0.7])
    os.unlink(run / runs.CHECKPOINT)
    assert runs.read_run_info(run)["friction"] == [other.friction] * 2


def test_runs_and_analysis_import_no_jax(tmp_path):
    scene = Scene().with_disks(40)
    run = tmp_path / "run"
    run.mkdir()
    _run_folder(run, 2, scene=scene)
    (run / runs.RUN_RECORD).write_text(json.dumps({"scene": json.loads(scene.to_json())}))
    code = textwrap.dedent(f"""
        import sys
        from granjax import analysis, runs
        info = runs.read_run_info({str(run)!r})
        cur = analysis.read_curves(runs.read_history({str(run / runs.HISTORY)!r}))
        assert info["assemblies"] == 2 and cur.assemblies.size == 2
        print("jax" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"
