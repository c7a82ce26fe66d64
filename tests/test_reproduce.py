"""``granjax reproduce`` (issue 6): the plan and its cost, the CLI's argument errors, and
summary.json / report.md on a tiny hand-made run (no DEM: snapshots from the topology test
packings, a synthetic history)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_topology_support import random_packing

from granjax import io, runs
from granjax.dem.scene import Scene
from granjax.reproduce import (
    COMPACTION_STEPS,
    SEM_KEYS,
    SUMMARY_KEYS,
    plan,
    render_report,
    reproduce,
)
from granjax.scales import SCALES, Scale


def test_paper_plan_cost_chunks_and_reuse():
    p = plan(SCALES["paper"])
    main, sweep = p.runs[0], p.runs[1]
    # the paper's I (9.2e-4) at dt 0.2 t_c: twice the paper's 1e-6 per step, half the steps
    assert (main.assemblies, main.increment) == (168, 2e-6)
    assert SCALES["paper"].dt_ratio == 0.2
    assert [len(x) for x in p.parts(main)] == [32] * 5 + [8]
    # one batch for the sweep, the packings of the main run reused, one μ per assembly
    assert sweep.assemblies == 5 * SCALES["paper"].sweep_assemblies
    assert len(p.parts(sweep)) == 1  # 40 assemblies, one batch although chunk = 32
    assert sorted(set(sweep.friction)) == [0.1, 0.3, 0.5, 0.7, 0.9]
    assert max(sweep.packings) < SCALES["paper"].sweep_assemblies
    limits = [r for r in p.runs if r.name.startswith("limit_")]
    assert [r.increment for r in limits] == [6e-8, 2e-7, 5e-7, 1e-6, 4e-6]  # main's 2e-6 not rerun
    cost = p.cost()
    assert cost["main"] == pytest.approx(168 * 676 * 125_000)
    # compaction of 168 packings in chunks of 32 at the estimate's steps per batch
    assert cost["compaction"] == pytest.approx(6 * COMPACTION_STEPS * 32 * 676)
    text = p.estimate(rate=3e6)
    assert "particle-steps" in text and "min at 3.0e+06" in text


def test_plan_rejects_bad_arguments():
    with pytest.raises(ValueError, match="disks"):
        plan(SCALES["quick"], disks=4)
    with pytest.raises(ValueError, match="chunk"):
        plan(SCALES["quick"], chunk=0)
    with pytest.raises(ValueError, match="limit_assemblies"):
        plan(SCALES["paper"], chunk=4)
    with pytest.raises(ValueError, match="main_run"):
        plan(SCALES["quick"], main_run="/nonexistent/run")
    with pytest.raises(ValueError, match="scale"):
        reproduce("huge", "/tmp/unused")


def _fake_run(folder, assemblies=3, disks=80):
    """A shear-folder layout: history.csv (synthetic q/p and porosity), run.json, snapshots."""
    scene = Scene().with_disks(disks)
    strain = np.round(np.arange(0, 0.2501, 0.005), 6)
    rows = []
    rng = np.random.default_rng(0)
    for a in range(assemblies):
        qp = 0.28 + 0.12 * np.exp(-strain / 0.03) * (strain > 0) + 0.01 * rng.standard_normal(
            strain.size)
        por = 0.188 - 0.03 * np.exp(-strain / 0.04) + 0.0003 * rng.standard_normal(strain.size)
        for s, q, ph in zip(strain, qp, por, strict=True):
            rows.append([a, s, 2.4e-4, 1.6e-4, 2e-4, q, ph, 3.5, scene.inertial_number(),
                         0.0, s, 0.0, s])  # s12, shear_strain, tau_over_p, path_strain
    folder.mkdir(parents=True)
    runs.write_history(folder / runs.HISTORY, np.array(rows))
    io.atomic_write_json(folder / runs.RUN_RECORD, {"scene": json.loads(scene.to_json())})
    for a in range(assemblies):
        for k, s in enumerate((0.0, 0.16, 0.2, 0.25)):
            snap = random_packing(n=disks, seed=10 * a + k)
            snap["meta"] = {"strain": s, "friction": 0.5}
            io.write_snapshot(folder / runs.SNAPSHOTS / runs.snapshot_name(a, s), **snap)


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("fake") / "run"
    _fake_run(run)
    return run


@pytest.mark.parametrize("script", ["fig3_stress_porosity", "deficit_angles"])
def test_experiment_scripts_write_results(script, fake_run, tmp_path):
    import runpy

    mod = runpy.run_path(str(Path(__file__).parents[1] / "experiments" / f"{script}.py"))
    mod["main"](["--run", str(fake_run), "--out", str(tmp_path)])
    doc = json.loads(next((tmp_path / script).glob("*.json")).read_text())
    assert next((tmp_path / script).glob("*.png")).stat().st_size > 1000
    key = "critical_strain" if script.startswith("fig3") else "deficit_small_deg"
    assert key in doc


@pytest.mark.slow
def test_summary_keys_and_report_on_a_tiny_run(fake_run, tmp_path):
    run = fake_run
    tiny = Scale(name="tiny", assemblies=3, increment=1e-6, friction_sweep=(),
                 limit_increments=(), journal_seeds=4)
    out = tmp_path / "out"
    s = reproduce(tiny, out, main_run=run, progress=False, log=lambda *a: None,
                  sections_root=tmp_path / "none")
    doc = json.loads((out / "summary.json").read_text())
    assert doc == json.loads(json.dumps(s))
    for key in SUMMARY_KEYS:
        assert key in doc, key
    for key in SEM_KEYS:
        assert key + "_sem" in doc, key
    assert set(doc["distances"]) == {"model1", "model2", "model3"}
    assert set(doc["scale"]) == {"assemblies", "disks", "increment", "strain", "dt",
                                 "inertial_number"}
    assert doc["scale"]["assemblies"] == 3 and doc["scale"]["disks"] == 80
    assert doc["model3_reading"] in ("cell", "spread")
    assert 2 < doc["mean_coordination"] < 6 and doc["mean_coordination_sem"] > 0
    assert doc["mean_coordination_limit"] is None  # no I series in this plan
    report = (out / "report.md").read_text()
    for fig in ("fig1a_initial", "fig3_stress_porosity", "fig4_journal", "fig5_model1",
                "fig8_model2", "fig10_model3", "deficit_angles"):
        assert f"figures/{fig}.png" in report
        assert (out / "figures" / f"{fig}.png").stat().st_size > 1000
    assert "| quantity | paper | granjax | note |" in report
    # the report again from summary.json + analysis.json alone: the same text
    (out / "report.md").unlink()
    assert render_report(out, sections_root=tmp_path / "none") == report
    assert (out / "report.md").read_text() == report
    # a second call into the same folder needs resume=True
    with pytest.raises(ValueError, match="resume"):
        reproduce(tiny, out, main_run=run, progress=False, log=lambda *a: None)


def test_read_run_info_of_a_merged_run(fake_run, tmp_path):
    import shutil

    from granjax.reproduce import read_run_info

    run = tmp_path / "merged"
    shutil.copytree(fake_run, run)
    (run / "run.json").unlink()
    scene = Scene(increment=2e-6).with_disks(80)
    io.atomic_write_json(run / "merged.json", {
        "friction": [0.1, 0.5, 0.9], "scene": json.loads(scene.to_json())})
    info = read_run_info(run)
    assert info["increment"] == 2e-6 and info["disks"] == 80 and info["assemblies"] == 3
    assert info["friction"] == [0.1, 0.5, 0.9]
    (run / "merged.json").unlink()
    with pytest.raises(ValueError, match="cannot read the scene"):
        read_run_info(run)


def test_table2_distance_over_the_bins_the_dem_populates():
    from granjax.analysis import model_distance

    values, model = np.arange(2, 8), np.array([0.1, 0.4, 0.3, 0.1, 0.06, 0.04])
    pn = np.array([0, 0, 0.2, 0.4, 0.3, 0.1, 0.0, 0.0])  # n = 0..7, no n = 6 or 7
    d, out = model_distance(values, model, pn)
    p, q = model[:4], pn[2:6]
    assert d == pytest.approx(float(np.sum(p * np.log(p / q))))
    assert out == pytest.approx(0.10)
    full = np.array([0, 0, 0.1, 0.4, 0.3, 0.1, 0.06, 0.04])
    assert model_distance(values, model, full) == (pytest.approx(0.0), 0.0)


def test_stage_merge_joins_the_parts_of_a_run(tmp_path):
    from granjax.reproduce import read_run_info
    from granjax.reproduce._chain import stage_merge

    tiny = Scale(name="tiny", assemblies=3, increment=1e-6, friction_sweep=(),
                 limit_increments=(), limit_assemblies=2)
    p = plan(tiny, chunk=2, disks=80)
    assert [len(x) for x in p.parts(p.main)] == [2, 1]
    out = tmp_path / "out"
    parts = [out / "runs" / "main" / "part_000", out / "runs" / "main" / "part_001"]
    _fake_run(parts[0], assemblies=2)
    _fake_run(parts[1], assemblies=1)
    stage_merge(p, out, log=lambda *a: None)
    dest = out / "runs" / "main"
    h0, h1 = (runs.read_history(q / runs.HISTORY) for q in parts)
    h1[:, runs.column("assembly")] += 2
    np.testing.assert_array_equal(runs.read_history(dest / runs.HISTORY),
                                  np.concatenate([h0, h1]))
    names = [runs.parse_snapshot_name(f) for f in runs.snapshot_files(dest)]
    assert names == [(a, s) for a in range(3) for s in (0.0, 0.16, 0.2, 0.25)]
    assert (dest / runs.SNAPSHOTS / runs.snapshot_name(2, 0.16)).read_bytes() == (
        parts[1] / runs.SNAPSHOTS / runs.snapshot_name(0, 0.16)).read_bytes()
    info = read_run_info(dest)
    assert (info["assemblies"], info["disks"], info["friction"]) == (3, 80, [0.5] * 3)
    doc = json.loads((dest / runs.MERGED).read_text())
    assert list(doc) == ["format_version", "parts", "assemblies", "packings", "friction",
                         "increment", "inertial_number", "dt", "scene"]


def test_an_interrupted_call_keeps_its_wall_time(tmp_path):
    """A call killed after a finished part leaves its time so far in wall.json; the next
    call counts it as an interrupted call in the total and the note."""
    import time

    from granjax.reproduce import _chain, _wall

    _chain.mark_call(tmp_path, time.monotonic() - 100.0)  # killed after a part at 100 s
    _chain.open_call(tmp_path)  # the next call into the folder
    total, note, rec = _wall(tmp_path, 50.0)
    assert rec["interrupted"] == [0] and len(rec["calls"]) == 2
    assert 100.0 <= rec["calls"][0] < 110.0  # its time to the mark, not lost
    assert total == pytest.approx(rec["calls"][0] + 50.0)
    assert note.startswith("2 call(s)") and "interrupted" in note
    # a call that ran to its report: no open entry, nothing counted twice
    (tmp_path / "wall.json").unlink()
    _chain.open_call(tmp_path)
    total, note, rec = _wall(tmp_path, 50.0)
    assert rec == {"calls": [50.0], "interrupted": []} and total == 50.0
