"""Checkpoints are verified, not trusted: a checksum and the scene are checked on resume, a
damaged latest checkpoint falls back to the previous one (the last two are kept), and a
foreign or fully damaged one stops the run with an error naming the file."""

import dataclasses
import errno
import os

import numpy as np
import pytest

from granjax import runs
from granjax.dem import Scene, compact, shear

SCENE = Scene(n_small=28, n_large=12, increment=1e-4, strain=0.01, snapshot_strains=(0.01,))


@pytest.fixture(scope="module")
def packed():
    return compact(SCENE, [3, 4], progress=False)


@pytest.fixture(scope="module")
def reference(packed, tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    shear(SCENE, packed, out=out, progress=False)
    with np.load(out / runs.SNAPSHOTS / runs.snapshot_name(1, 0.01)) as z:
        return {k: z[k] for k in ("positions", "normal_force")}


def _interrupted(packed, out):
    """A run stopped twice, so that a checkpoint and its previous one are on disk."""
    shear(SCENE, packed, out=out, progress=False, stop_after_steps=30)
    shear(SCENE, None, out=out, resume=True, progress=False, stop_after_steps=30)
    assert (out / runs.CHECKPOINT).exists() and (out / runs.CHECKPOINT_PREVIOUS).exists()


def _finished_equals(out, reference):
    with np.load(out / runs.SNAPSHOTS / runs.snapshot_name(1, 0.01)) as z:
        for k, v in reference.items():
            np.testing.assert_array_equal(z[k], v)


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_a_damaged_checkpoint_falls_back_to_the_previous_one(packed, reference, tmp_path,
                                                              damage):
    _interrupted(packed, tmp_path)
    path = tmp_path / runs.CHECKPOINT
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        path.write_bytes(bytes(data[: len(data) // 2]))
    else:  # one byte inside an array's data (not a zip header field that nothing reads)
        raw = runs.load_checkpoint(path)["state.position"].tobytes()
        at = bytes(data).find(raw)
        assert at > 0
        data[at + len(raw) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    with pytest.raises(runs.CheckpointError, match=str(path)):
        runs.load_checkpoint(path)
    with pytest.warns(UserWarning, match="using the previous checkpoint"):
        shear(SCENE, None, out=tmp_path, resume=True, progress=False)
    _finished_equals(tmp_path, reference)  # resumed from the previous: the same run


def test_no_trustworthy_checkpoint_is_a_clear_error(packed, tmp_path):
    _interrupted(packed, tmp_path)
    for name in (runs.CHECKPOINT, runs.CHECKPOINT_PREVIOUS):
        p = tmp_path / name
        p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(runs.CheckpointError, match="no trustworthy checkpoint"):
        shear(SCENE, None, out=tmp_path, resume=True, progress=False)


def test_a_foreign_checkpoint_is_refused(packed, tmp_path):
    _interrupted(packed, tmp_path)
    other = dataclasses.replace(SCENE, damping_ratio=0.2)
    with pytest.raises(runs.CheckpointError, match="another scene"):
        shear(other, None, out=tmp_path, resume=True, progress=False)


def test_the_checksum_covers_every_array():
    arrays = {"info": np.asarray("{}"), "x": np.arange(4.0)}
    base = runs.checkpoint_checksum(arrays)
    assert runs.checkpoint_checksum({**arrays, "x": np.arange(4.0) + 1}) != base
    assert runs.checkpoint_checksum({**arrays, "x": np.arange(4, dtype=np.float32)}) != base
    assert runs.checkpoint_checksum({**arrays, "checksum": np.asarray("any")}) == base


def test_a_full_disk_stops_the_run_and_keeps_the_last_checkpoint(packed, reference, tmp_path,
                                                                 monkeypatch):
    """ENOSPC from the 5th fsync of the resumed run on (where a full disk shows itself to an
    atomic write): the history's truncation, the two snapshots and the history's sync pass,
    the checkpoint's write fails."""
    shear(SCENE, packed, out=tmp_path, progress=False, stop_after_steps=40)
    good = runs.load_checkpoint(tmp_path / runs.CHECKPOINT)
    real, calls = os.fsync, [0]

    def full(fd):
        calls[0] += 1
        if calls[0] >= 5:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(runs.DiskFullError,
                       match="no space left.*the checkpoint.*checkpoint.npz is intact"):
        shear(SCENE, None, out=tmp_path, resume=True, progress=False)
    monkeypatch.setattr(os, "fsync", real)
    assert calls[0] == 5
    kept = runs.load_checkpoint(tmp_path / runs.CHECKPOINT)
    assert kept.keys() == good.keys()
    assert all(np.array_equal(kept[k], good[k]) for k in good)
    assert not list(tmp_path.rglob(".*"))  # the failed write's temporary file is gone
    shear(SCENE, None, out=tmp_path, resume=True, progress=False)  # space freed: it finishes
    _finished_equals(tmp_path, reference)


def test_a_checkpoint_from_before_the_pressure_field_resumes(packed, reference, tmp_path):
    """A checkpoint written before DEMState.pressure existed (no ``state.pressure`` array)
    resumes with p taken from its stored stress: the run finishes and lands on the
    uninterrupted run's snapshot within round-off grown over the remaining steps (p of the
    stress and p of sum fn |l| differ in the last bits; 1e-9 of the cell is far above that
    growth over 70 steps and far below any physical difference)."""
    from granjax.dem import cell, driver

    out = tmp_path / "old"
    shear(SCENE, packed, out=out, progress=False, stop_after_steps=30)
    arrays = runs.load_checkpoint(out / runs.CHECKPOINT)
    assert "state.pressure" in arrays
    stress = arrays["state.stress"]
    old = {k: v for k, v in arrays.items() if k not in ("state.pressure", "checksum")}
    runs.save_checkpoint(out / runs.CHECKPOINT, old)
    eng = driver.engine_for(SCENE, "biaxial")
    state, *_ = driver.read_checkpoint(out / runs.CHECKPOINT, eng)
    np.testing.assert_array_equal(np.asarray(state.pressure), cell.mean_stress(stress))
    shear(SCENE, None, out=out, resume=True, progress=False)
    with np.load(out / runs.SNAPSHOTS / runs.snapshot_name(1, 0.01)) as z:
        np.testing.assert_allclose(z["positions"], reference["positions"], rtol=0, atol=1e-9)


def test_a_checkpoint_from_before_the_contact_laws_resumes(packed, reference, tmp_path):
    """A checkpoint written before ContactLaw.hertz existed (no ``law.hertz`` array) is of the
    linear law, which does not read the field: it reads back with hertz = 0 and the resumed
    run lands on the uninterrupted run's snapshot bit for bit."""
    from granjax.dem import checkpoint

    out = tmp_path / "old"
    shear(SCENE, packed, out=out, progress=False, stop_after_steps=30)
    arrays = runs.load_checkpoint(out / runs.CHECKPOINT)
    assert "law.hertz" in arrays
    old = {k: v for k, v in arrays.items() if k not in ("law.hertz", "checksum")}
    runs.save_checkpoint(out / runs.CHECKPOINT, old)
    law = checkpoint.read(out / runs.CHECKPOINT).params.law
    np.testing.assert_array_equal(np.asarray(law.hertz), np.zeros(2))
    shear(SCENE, None, out=out, resume=True, progress=False)
    _finished_equals(out, reference)


def test_a_run_started_under_another_scene_than_its_packings_resumes(packed, tmp_path):
    """granjax reproduce initialises every run's folder from the packings of one compaction,
    each run under its own scene (another increment, damping, snapshots): the folder's
    checkpoint records the run's scene, not the packings', so the run resumes, with the
    run's damping for every assembly."""
    other = dataclasses.replace(SCENE, increment=2e-4, damping_ratio=0.2,
                                snapshot_strains=(0.0, 0.01))
    out = tmp_path / "other"
    shear(other, packed, out=out, progress=False, stop_after_steps=0)
    info = runs.checkpoint_info(out)
    assert Scene.from_json(info["scene"]) == other
    res = shear(other, None, out=out, resume=True, progress=False)
    np.testing.assert_array_equal(res.assemblies.damping, [0.2, 0.2])
    assert res.assemblies.scene == other
