import json

import numpy as np
import pytest

from granjax import io


def _tiny():
    return dict(
        box=np.diag([2.0, 2.0]),
        positions=np.array([[0.5, 0.5], [1.4, 0.5]]),
        radii=np.array([0.5, 0.45]),
        contacts=np.array([[0, 1]]),
        shifts=np.array([[0, 0]]),
        normal_force=np.array([0.01]),
        tangential_force=np.array([-0.002]),
        meta={"strain": 0.0, "version": "test"},
    )


def test_write_snapshot_round_trip(tmp_path):
    p = io.write_snapshot(tmp_path / "a" / "s.npz", **_tiny())
    with np.load(p) as z:
        assert set(z.files) == set(io.SNAPSHOT_KEYS) | {"format_version"}
        assert z["format_version"].shape == () and int(z["format_version"]) == 1
        assert z["contacts"].dtype == np.int64
        assert json.loads(str(z["meta"]))["version"] == "test"
        np.testing.assert_array_equal(z["positions"], _tiny()["positions"])
    # no temporary files left behind
    assert [f.name for f in (tmp_path / "a").iterdir()] == ["s.npz"]


def test_write_snapshot_rejects_bad_shape(tmp_path):
    bad = _tiny()
    bad["normal_force"] = np.array([0.1, 0.2])
    with pytest.raises(ValueError, match="normal_force"):
        io.write_snapshot(tmp_path / "s.npz", **bad)
    assert not any(tmp_path.iterdir())


def test_atomic_json(tmp_path):
    p = io.atomic_write_json(tmp_path / "x.json", {"a": 1})
    doc = json.loads(p.read_text())
    assert doc == {"format_version": io.JSON_FORMAT_VERSION, "a": 1}
    assert list(doc)[0] == "format_version"  # first, where a reader looks
    with pytest.raises(TypeError, match="mapping"):
        io.atomic_write_json(tmp_path / "y.json", [1, 2])
    assert not (tmp_path / "y.json").exists()


def test_atomic_files_get_the_umask_mode(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        p = io.atomic_write_text(tmp_path / "m.txt", "x")
        q = io.atomic_savez(tmp_path / "m.npz", {"a": np.zeros(2)})
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == 0o644
    assert q.stat().st_mode & 0o777 == 0o644


def test_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "keep.npz"
    io.atomic_savez(target, {"a": np.arange(3)})

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        io.atomic_savez(target, {"a": Boom()})
    with np.load(target) as z:
        np.testing.assert_array_equal(z["a"], np.arange(3))
    assert sorted(f.name for f in tmp_path.iterdir()) == ["keep.npz"]
