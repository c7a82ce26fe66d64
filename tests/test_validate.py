"""``granjax validate`` and the declared formats: each format written by today's code
conforms, each broken case fails naming its key, old files (format version 0) still read."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from granjax import cli, config, io, runs, topology
from granjax.io import _validate
from granjax.topology.testing import random_packing

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"


def _snapshot(path: Path, **change) -> Path:
    snap = random_packing(30, 1)
    snap.update(change)
    return io.write_snapshot(path, **snap)


def _arrays(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _keys(problems) -> list[str]:
    return [p.key for p in problems]


# --- snapshots ---------------------------------------------------------------------------------

def test_a_snapshot_written_today_conforms_and_carries_its_version(tmp_path):
    path = _snapshot(tmp_path / "s.npz")
    assert int(_arrays(path)["format_version"]) == io.SNAPSHOT_FORMAT_VERSION
    assert _validate.validate_file(path) == []
    # the table names every key written, and every key it requires is written
    declared = {f.key for f in io.SNAPSHOT_FIELDS}
    assert set(_arrays(path)) <= declared
    assert {f.key for f in io.SNAPSHOT_FIELDS if f.required} <= set(_arrays(path))


def test_a_version_0_snapshot_still_reads_and_validate_names_the_missing_version(tmp_path):
    arrays = _arrays(_snapshot(tmp_path / "new.npz"))
    del arrays["format_version"]
    old = io.atomic_savez(tmp_path / "old.npz", arrays)
    snap = topology.read_snapshot(old)  # reads as it did
    assert snap.num_particles == 30
    assert io.snapshot_format_version(arrays) == 0
    (problem,) = _validate.validate_file(old)
    assert problem.key == "format_version" and problem.message.startswith("missing")


@pytest.mark.parametrize("edit, key", [
    (lambda a: a.update(positions=np.zeros((30, 3))), "positions"),
    (lambda a: a.update(radii=np.ones(29)), "radii"),
    (lambda a: a.update(contacts=a["contacts"].astype(np.float64)), "contacts"),
    (lambda a: a.update(shifts=a["shifts"][:-1]), "shifts"),
    (lambda a: a.update(normal_force=a["normal_force"][:, None]), "normal_force"),
    (lambda a: a.pop("box"), "box"),
    (lambda a: a.update(meta=np.asarray("[1, 2]")), "meta"),
    (lambda a: a.update(meta=np.asarray("{not json")), "meta"),
    (lambda a: a.update(format_version=np.asarray(99)), "format_version"),
    (lambda a: a.update(format_version=np.asarray(1.0)), "format_version"),
])
def test_a_broken_snapshot_fails_naming_the_key(tmp_path, edit, key):
    arrays = _arrays(_snapshot(tmp_path / "s.npz"))
    edit(arrays)
    path = io.atomic_savez(tmp_path / "broken.npz", arrays)
    problems = _validate.validate_file(path)
    assert _keys(problems) == [key], problems
    assert str(problems[0]).startswith(f"{path}: {key}: ")


def test_a_snapshot_of_a_newer_version_is_refused_on_reading(tmp_path):
    arrays = _arrays(_snapshot(tmp_path / "s.npz"))
    arrays["format_version"] = np.asarray(io.SNAPSHOT_FORMAT_VERSION + 1)
    path = io.atomic_savez(tmp_path / "newer.npz", arrays)
    with pytest.raises(ValueError, match=r"format_version: 2 is not one this granjax reads"):
        topology.read_snapshot(path)


# --- checkpoints -------------------------------------------------------------------------------

def test_a_checkpoint_conforms_and_a_corrupt_one_fails_its_checksum(tmp_path):
    path = runs.save_checkpoint(tmp_path / runs.CHECKPOINT,
                                {"x": np.arange(5.0), "info": np.asarray("{}")})
    assert _validate.validate_file(path) == []
    arrays = dict(runs.load_checkpoint(path))
    arrays["x"] = arrays["x"] + 1  # the stored checksum no longer matches
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    assert _keys(_validate.validate_file(path)) == ["checksum"]


# --- JSON records and run.toml -----------------------------------------------------------------

@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """A copy of the committed quick reproduction whose analysis.json and summary.json are
    written again by today's code (``render_report`` from the typed results)."""
    from granjax.reproduce import Reproduction, render_report

    out = tmp_path_factory.mktemp("results") / "reproduce-quick"
    shutil.copytree(RESULTS / "reproduce-quick", out)
    doc = json.loads((out / "analysis.json").read_text())
    io.atomic_write_json(out / "analysis.json", Reproduction.from_json(doc).to_json())
    (out / "summary.json").unlink()
    render_report(out, sections_root=RESULTS)
    return out


def test_summary_and_analysis_written_today_conform(reproduction):
    assert json.loads((reproduction / "summary.json").read_text())["format_version"] == 1
    checked, problems = _validate.validate_paths([reproduction])
    # analysis, summary, plan, wall, the variants' files, figures/*.json
    assert problems == [] and checked >= 15


@pytest.mark.parametrize("name, edit, key", [
    ("summary.json", lambda d: d.update(mean_coordination="3.2"), "mean_coordination"),
    ("summary.json", lambda d: d.pop("scale"), "scale"),
    ("summary.json", lambda d: d.update(distances={"model1": "far"}), "distances.model1"),
    ("summary.json", lambda d: d.pop("format_version"), "format_version"),
    ("analysis.json", lambda d: d.update(scale_name=3), "scale_name"),
    ("analysis.json", lambda d: d.pop("fig4"), "fig4"),
    ("analysis.json", lambda d: d.update(format_version=7), "format_version"),
    ("plan.json", lambda d: d.pop("format_version"), "format_version"),
])
def test_a_broken_record_fails_naming_the_key(reproduction, tmp_path, name, edit, key):
    doc = json.loads((reproduction / name).read_text())
    edit(doc)
    folder = tmp_path / "copy"
    folder.mkdir()
    if name == "summary.json":
        shutil.copy(reproduction / "analysis.json", folder / "analysis.json")
    (folder / name).write_text(json.dumps(doc))
    problems = _validate.validate_file(folder / name)
    assert _keys(problems) == [key], problems


def test_a_record_that_is_not_an_object_fails_as_a_whole(tmp_path):
    (tmp_path / "wall.json").write_text("[1, 2]")
    (tmp_path / "bad.json").write_text("{")
    assert _keys(_validate.validate_file(tmp_path / "wall.json")) == [_validate.WHOLE_FILE]
    assert _keys(_validate.validate_file(tmp_path / "bad.json")) == [_validate.WHOLE_FILE]


def _shear_args(out: Path) -> argparse.Namespace:
    parser = cli._build_parser()
    return parser.parse_args(["shear", "--out", str(out)])


def test_run_toml_written_today_conforms_and_a_broken_one_fails(tmp_path):
    path = config.write_run_config(_shear_args(tmp_path), tmp_path, "shear")
    assert path.name == "run.toml"
    assert _validate.validate_file(path) == []
    (tmp_path / "bad").mkdir()
    bad = tmp_path / "bad" / "run.toml"
    bad.write_text(path.read_text() + "\n[table]\nkey = 1\n")
    assert _keys(_validate.validate_file(bad)) == ["table"]


def test_run_json_in_the_shape_shear_writes_conforms_and_broken_ones_fail(tmp_path):
    from granjax.dem.scene import Scene

    doc = {"scene": json.loads(Scene().to_json()), "inertial_number": [1e-4, 2e-4],
           "servo_error_mean": 1e-3, "servo_error_max": 2e-3,
           "final": [[0.0] * len(runs.HISTORY_COLUMNS)] * 2,
           "history_columns": list(runs.HISTORY_COLUMNS), "wall_seconds": {"shear": 1.5},
           "processes": 1}
    io.atomic_write_json(tmp_path / runs.RUN_RECORD, doc)
    assert _validate.validate_file(tmp_path / runs.RUN_RECORD) == []
    io.atomic_write_json(tmp_path / runs.RUN_RECORD, dict(doc, processes=0))
    assert _keys(_validate.validate_file(tmp_path / runs.RUN_RECORD)) == ["processes"]
    io.atomic_write_json(tmp_path / runs.RUN_RECORD, dict(doc, inertial_number=[-1.0]))
    assert _keys(_validate.validate_file(tmp_path / runs.RUN_RECORD)) == ["inertial_number[0]"]


def test_granjax_analyze_output_conforms(tmp_path):
    for k in range(2):
        _snapshot(tmp_path / "in" / f"p{k}.npz")
    assert cli.main(["analyze", str(tmp_path / "in"), "--out", str(tmp_path / "out"),
                     "--seeds", "1", "--figures", "0"]) == 0
    assert _validate.validate_file(tmp_path / "out" / "analysis.json") == []


# --- the command -------------------------------------------------------------------------------

def test_the_command_exit_status_and_one_line_per_problem(tmp_path, capsys):
    good = _snapshot(tmp_path / "ok" / "s.npz")
    assert cli.main(["validate", str(good)]) == 0
    arrays = _arrays(good)
    arrays["radii"] = arrays["radii"][:3]
    bad = io.atomic_savez(tmp_path / "bad" / "s.npz", arrays)
    (tmp_path / "bad" / "wall.json").write_text("{}")
    capsys.readouterr()
    assert cli.main(["validate", str(tmp_path / "ok"), str(tmp_path / "bad")]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert sorted(lines) == sorted([f"{bad}: radii: shape (3,), expected (N,) with N = 30 "
                                    "(from positions)",
                                    f"{tmp_path / 'bad' / 'wall.json'}: format_version: missing "
                                    "(a file of format version 0: granjax reads it; rewrite it "
                                    "to conform)"])
    assert cli.main(["validate", str(tmp_path / "nowhere")]) == 2


@pytest.mark.parametrize("folder", sorted(p.name for p in RESULTS.iterdir()
                                          if p.is_dir() and any(p.rglob("*.json"))))
def test_the_committed_results_conform(folder):
    checked, problems = _validate.validate_paths([RESULTS / folder])
    assert checked > 0 and problems == [], "\n".join(map(str, problems))


def test_the_summary_schema_requires_every_summary_key():
    from granjax.reproduce._report import SUMMARY_KEYS

    assert _validate.schema("summary.schema.json")["required"] == ["format_version",
                                                                   *SUMMARY_KEYS]
