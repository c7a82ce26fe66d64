"""The report's prose follows the numbers: two contrasting analysis records give opposite
sentences (granjax.reproduce._report / _notes)."""

from __future__ import annotations

import copy

import pytest

from granjax import paper
from granjax.reproduce import Attached, Fabric, Reproduction, build_summary, write_report


def _record(*, entropy_gap=0.1, order=True, low_n=3.225, crossing=True) -> dict:
    """A minimal analysis record (the JSON of ``DIR/analysis.json`` with its plan record)."""
    inertial = [1e-4, 2e-4, 5e-4, 1e-3, 2e-3]
    n_series = [low_n, 3.20, 3.16, 3.11, 3.03]
    h = 3.40
    d = ({"model1": 0.23, "model2": 0.12, "model3": 0.015} if order else
         {"model1": 0.10, "model2": 0.40, "model3": 0.007})
    mu = [0.1, 0.3, 0.5, 0.7, 0.9]
    dem = [3.68, 3.32, 3.11, 2.99, 2.93]
    m2 = [3.60 if crossing else 3.75, 3.52, 3.40, 3.31, 3.24]

    def rec(mean, sem, estimator):
        return {"estimator": estimator, "mean": mean, "sem": sem, "fit": None, "error": "-",
                "spread": None}

    return {
        "scale_name": "test", "version": "0", "wall_seconds": 10.0, "wall_note": "1 call(s)",
        "scale": {"assemblies": 8, "disks": 676, "increment": 1e-6, "strain": 0.25,
                  "dt": 0.0886, "inertial_number": 1e-3},
        "pooled": {"mean_coordination": 3.11, "mean_coordination_sem": 0.002,
                   "mean_valence": paper.mean_valence_of(3.11), "mean_valence_sem": 0.004,
                   "rattler_fraction": 0.165, "rattler_fraction_sem": 0.001},
        "fig3": {"peak_strain": 0.009, "peak_strain_sem": 0.001, "critical_strain": 0.15,
                 "critical_strain_sem": 0.01, "critical_strain_settled": 8, "assemblies": 8,
                 "critical_strain_mean_curve": 0.11,
                 "peak_plateau": {"within_1pct": [0.006, 0.017], "within_2pct": [0.006, 0.025]},
                 "q_over_p_critical": 0.28, "q_over_p_critical_sem": 0.001,
                 "porosity_critical": 0.188, "porosity_critical_sem": 0.0002},
        "fig4": {"journal_entropy": h, "journal_entropy_sem": 0.002, "journals": 40,
                 "model1_entropy": h + entropy_gap, "journal_mean_l": 5.60,
                 "journal_mean_l_sem": 0.004, "journal_mean_dm": 2.80,
                 "journal_mean_dm_sem": 0.002,
                 "seed_study": {"seeds": 50, "relative_spread": 0.004,
                                "l5_relative_std_of_probabilities": [0.05, 0.08, 0.2, 0.1]}},
        "fig8": {"model2_mean_coordination": 3.40},
        "fig9": {"friction": mu, "dem": dem, "dem_sem": [0.005] * 5, "model2": m2,
                 "dem_slope": -0.9, "model2_slope": -0.55, "inertial_number": 1e-3,
                 "assemblies_per_friction": 8},
        "table2": {"distances": d, "distances_sem": dict.fromkeys(d, 0.002),
                   "excluded_mass": dict.fromkeys(d, 0.0), "model3_reading": "cell",
                   "all": {"model3_cell": d["model3"], "model3_spread": 0.04}},
        "deficits": {"deficit_small_deg": 168.0, "deficit_small_deg_sem": 0.1,
                     "deficit_large_deg": 183.0, "deficit_large_deg_sem": 0.1,
                     "small_n_ge_3": 143.0, "large_n_ge_3": 170.0,
                     "by_coordination": {"2": {"small": 229.0}, "5": {"small": 38.0}}},
        "limit": {"inertial_number": inertial, "assemblies": [8, 8, 8, 8, 8],
                  "span_decades": 1.3,
                  "mean_coordination": rec(n_series, [0.002] * 5, "pooled"),
                  "rattler_fraction": rec([0.145, 0.144, 0.15, 0.165, 0.19], [0.003] * 5,
                                          "mean over assemblies"),
                  "journal_entropy": rec([3.21, 3.24, 3.30, 3.37, 3.50], [0.006] * 5,
                                         "pooled")},
        "limit_failed": {},
        "plan_record": {"scale": "test", "main_run": None,
                        "cost_particle_steps": {"main": 1e9}},
    }


def _results(a: dict) -> Reproduction:
    """The typed results of a record (its ``plan_record`` and ``lammps`` beside it)."""
    a = copy.deepcopy(a)
    return Reproduction.from_json(a, a.get("plan_record"), Attached(lammps=a.get("lammps")))


def _report(tmp_path, name, a) -> tuple[dict, str]:
    r = _results(a)
    s = build_summary(r)
    text = write_report(tmp_path / name / "report.md", s, r, sections_root=tmp_path / "none")
    return s, text


def _contrast(tmp_path, **values) -> tuple[tuple[dict, str], tuple[dict, str]]:
    """(summary, report) of two records that differ only in the one :func:`_record` argument
    given as ``name=(value_a, value_b)``, written to folders "a" and "b"."""
    ((name, (a, b)),) = values.items()
    return (_report(tmp_path, "a", _record(**{name: a})),
            _report(tmp_path, "b", _record(**{name: b})))


@pytest.fixture
def folders(tmp_path):
    for n in ("a", "b"):
        (tmp_path / n).mkdir()
    return tmp_path


def test_entropy_gap_sign_decides_the_sentence(folders):
    (_, pos), (_, neg) = _contrast(folders, entropy_gap=(0.1, -0.1))
    assert "more ordered than Model I, as in the paper" in pos
    assert "less ordered than Model I, unlike in the paper" in neg
    assert "more ordered" not in neg and "less ordered" not in pos
    _, tie = _report(folders, "b", _record(entropy_gap=0.001))
    assert "gap unresolved" in tie


def test_table2_order_follows_the_distances(folders):
    (_, yes), (_, no) = _contrast(folders, order=(True, False))
    assert "| Table 2 order | I > II > III | I > II > III | reproduced, each step at z ≥ 2:" in yes
    assert "| Table 2 order | I > II > III | II > I > III | NOT reproduced:" in no


def test_trend_toward_the_limit_follows_the_series(folders):
    # the lowest-I n̄ nearer the paper than the main run's: the gap narrows; farther: widens
    (s_up, up), (s_dn, dn) = _contrast(folders, low_n=(3.225, 3.05))
    assert "the gap narrows from -0.120 to -0.005" in up
    assert "the gap widens from -0.120 to -0.180" in dn
    assert s_up["lowest_inertial"]["mean_coordination"] == 3.225
    assert s_dn["lowest_inertial"]["inertial_number"] == 1e-4
    # every fit range of >= 3 contiguous runs is refitted: 3 + 2 + 1 ranges for five runs
    assert s_up["mean_coordination_limit_spread"] > 0
    assert s_dn["mean_coordination_limit_spread"] != s_up["mean_coordination_limit_spread"]


def test_friction_crossing_follows_the_sweep(folders):
    (_, cross), (_, none) = _contrast(folders, crossing=(True, False))
    assert "Model II above the DEM (z ≥ 2) at μ = 0.3, 0.5, 0.7, 0.9; below at 0.1" in cross
    assert "Model II above the DEM (z ≥ 2) at μ = 0.1, 0.3, 0.5, 0.7, 0.9; below at none" in none


def test_bounds_and_identities_are_computed(folders):
    s, text = _report(folders, "a", _record())
    assert s["journal_seed_spread_p5"] == 0.2
    assert "above the paper's bound 9 % (2.2× it, z = +" in text  # P5: 0.2 against 9 %
    # H_l: 0.4 % against 0.5 %, s.e. of a std of 50 seeds 0.4/√98 % -> z = -2.5
    assert "below the paper's bound 0.5 % (0.8× it, z = -2.5)" in text
    assert "= 2n̄/(n̄ − 2) of the reported n̄" in text
    a = _record()
    a["pooled"]["mean_valence"] += 1e-3
    _, text = _report(folders, "b", a)
    assert "not one pooled sum" in text


def test_report_names_no_machine_path_or_build_story(folders):
    a = _record()
    a["plan_record"]["main_run"] = "/some/machine/folder"
    _, text = _report(folders, "a", a)
    assert "/some/machine" not in text and "--main-run RUN" in text
    assert "We believe" not in text and "session" not in text.lower()


# -- the study sections (experiments/{speed_accuracy,stability,sensitivity}.py) ---------------
# Each writer rewrites its section from stored numbers alone; two contrasting records must give
# opposite sentences. The committed summaries are the base records; each test changes one number.

def _study(name: str):
    import importlib
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    sys.path.insert(0, str(root / "experiments"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(root / "experiments"))


def _stored(study: str) -> dict:
    import json
    from pathlib import Path

    return json.loads((Path(__file__).parents[1] / "results" / study / "summary.json")
                      .read_text())


def test_speed_accuracy_section_follows_the_stored_comparisons(tmp_path):
    sa = _study("speed_accuracy")
    doc = _stored("speed_accuracy")
    key = "inc4e-06_dt0.4_float64_b8 - inc1e-06_dt0.1_float64_b8"
    biased = sa.write_section(doc["rows"], doc["limit"], tmp_path / "a.md",
                              doc["comparisons"], None)
    flat = copy.deepcopy(doc["comparisons"])
    flat[key]["nbar"] = [0.01, 0.013]  # within 2 s.e. of zero
    unbiased = sa.write_section(doc["rows"], doc["limit"], tmp_path / "b.md", flat, None)
    assert "they do not.**" in biased and "a time-step error, not an inertial one" in biased
    assert "do too, within the errors" in unbiased and "no time-step error resolved" in unbiased
    assert "time-step error, not" not in unbiased
    # the stability limit is quoted only from the stability study's record
    stab = {"boundary": {"stability_limit_checked": 0.5, "dt_ratio_blows_up": 0.7}}
    text = sa.write_section(doc["rows"], doc["limit"], tmp_path / "c.md", doc["comparisons"],
                            stab)
    assert "below the enforced stability limit (0.500)" in text and "(0.70, results" in text
    assert "stability limit" not in biased
    assert (tmp_path / "c.md").read_text() == text


def test_stability_section_follows_the_stored_scan(tmp_path):
    st = _study("stability")
    doc = _stored("stability")
    first = st.write_section(doc, tmp_path / "a.md")
    d2 = copy.deepcopy(doc)
    for c in d2["model2_transfer"]["cases"]:  # second order instead of first
        c["max_abs_error"] = [1.0 / b ** 2 for b in c["bins"]]
    b = d2["dem_time_step"]["boundary"]
    b["dt_ratio_blows_up"] = 2.0 * b["stability_limit_checked"]
    second = st.write_section(d2, tmp_path / "b.md")
    assert "falls as 1/bins (first order) in every case" in first
    assert "observed order over the two finest grids is 2.00" in second
    assert "+6 % from the enforced limit: the enforced bound is close" in first
    assert "+100 % from the enforced limit." in second and "is close" not in second
    sa = _stored("speed_accuracy")
    with_sa = st.write_section(doc, tmp_path / "c.md", sa)
    assert "Stable is not accurate" in with_sa and "Stable is not accurate" not in first


def test_sensitivity_section_follows_the_stored_fit(tmp_path):
    se = _study("sensitivity")
    doc = _stored("sensitivity")
    barely = se.write_section(doc, tmp_path / "a.md")
    d2 = copy.deepcopy(doc)
    d2["calibration"]["loss_final"] = 0.5 * d2["calibration"]["loss_initial"]
    d2["calibration"]["value"] = 1.7
    helps = se.write_section(d2, tmp_path / "b.md")
    assert "the fit barely helps: the loss falls by 5 %" in barely
    assert "the fit helps: the loss falls by 50 %" in helps
    assert "outside (0, 1)" in helps and "a possible friction coefficient" in barely
    # the horizon paragraph follows the FD-step scan
    d3 = copy.deepcopy(doc)
    sc = d3["details"]["fd_step_scan_compacted"]
    for row in sc["rel_error"].values():
        for q in row:
            row[q][-1] = 1.0  # no h agrees at the longest scanned horizon
    text = se.write_section(d3, tmp_path / "c.md")
    assert f"at {sc['horizons'][-1]} steps no h agrees" in text
    assert f"at least {sc['horizons'][-2]} steps" in text


def test_crossing_indentation_lammps_and_lowest_rows(folders):
    a = _record(crossing=True)
    a["compaction"] = {"mean_indentation_over_mean_radius": 4e-4,
                       "mean_indentation_over_mean_radius_sem": 1e-6, "packings": 8}
    a["lammps"] = {"source": "test", "granjax": {"inertial_number": 1e-3, "q_over_p": 0.284,
                                                 "q_over_p_sem": 0.003},
                   "lammps": [{"inertial_number": 5e-4, "q_over_p": 0.27, "q_over_p_sem": 0.004},
                              {"inertial_number": 2e-3, "q_over_p": 0.26, "q_over_p_sem": 0.004}]}
    a["lowest"] = {"inertial_number": 1e-4, "mean_coordination": 3.225,
                   "mean_coordination_sem": 0.002,
                   "distances": {"model1": 0.20, "model2": 0.12, "model3": 0.015},
                   "distances_sem": {"model1": 0.002, "model2": 0.002, "model3": 0.002},
                   "deficit_small_deg": 165.0, "deficit_small_deg_sem": 0.1,
                   "deficit_large_deg": 183.0, "deficit_large_deg_sem": 0.1}
    s, text = _report(folders, "a", a)
    assert s["friction_crossing"]["paper_statement_holds"]
    assert ("the paper's statement holds: Model II above the DEM (z ≥ 2, pooled within-μ "
            "s.e.) at μ = 0.3") in text
    assert "| 0.0002 | 0.0004 ± 1e-06 | 2.00× the paper's target" in text
    # LAMMPS at I = 1e-3: halfway in log I between 5e-4 and 2e-3 -> 0.265
    assert s["q_over_p_lammps"]["lammps"] == pytest.approx(0.265)
    assert "0.284 ± 0.003 against 0.265 ± 0.004" in text and "(z = +3.8)" in text
    # the lowest-I table: n̄ moved toward the paper, Model II's distance did not move
    assert "| n̄ | 3.23 | 3.110 ± 0.002 | 3.225 ± 0.002 | +0.115 (z = +40.7) | yes |" in text
    assert "| Table 2: distance of Model II | 0.077 | 0.1200 ± 0.0020 | 0.1200 ± 0.0020 |" in text
    b = _record(crossing=False)
    s2, text2 = _report(folders, "b", b)
    assert not s2["friction_crossing"]["paper_statement_holds"]
    assert "the paper's statement does not hold" in text2
    assert "no compaction markers" in text2 and "not compared" in text2
    assert "Census variants: not run. Physics variants: not run" in text2


def _variant_files(closing: bool) -> tuple[dict, dict]:
    """A census file (the default at 14.5 %, paper ≈ 11 %) and a physics file in which one
    variant closes the gap (``closing``) or none does."""
    census = {"run": "limit_1e-07", "inertial_number": 9.2e-5, "variants": [
        {"variant": "iterated, island rule (default)", "rattler_fraction": 0.145, "sem": 0.003,
         "d_rattler_fraction": 0.0, "d_rattler_fraction_sem": 0.0, "default": True},
        {"variant": "single pass", "rattler_fraction": 0.140, "sem": 0.003,
         "d_rattler_fraction": -0.005, "d_rattler_fraction_sem": 0.0005}]}
    physics = {"inertial_number": 9.2e-5, "assemblies": 8, "increment": 2e-7, "dt_ratio": 0.2,
               "baseline": {"rattler_fraction": 0.145, "rattler_fraction_sem": 0.003,
                            "mean_coordination": 3.22, "mean_coordination_sem": 0.002},
               "variants": [
                   {"variant": "damping_ratio=0.05", "d_rattler_fraction": 0.002,
                    "d_rattler_fraction_sem": 0.002, "d_mean_coordination": -0.003,
                    "d_mean_coordination_sem": 0.003},
                   {"variant": "inertia_factor=4",
                    "d_rattler_fraction": -0.030 if closing else -0.009,
                    "d_rattler_fraction_sem": 0.003, "d_mean_coordination": 0.02,
                    "d_mean_coordination_sem": 0.003},
                   {"variant": "damping_ratio=0.15", "d_rattler_fraction": 0.013,
                    "d_rattler_fraction_sem": 0.003, "d_mean_coordination": 0.0,
                    "d_mean_coordination_sem": 0.005},
                   {"variant": "inertia_factor=0.25", "d_rattler_fraction": -0.084,
                    "d_rattler_fraction_sem": 0.003, "d_mean_coordination": 0.66,
                    "d_mean_coordination_sem": 0.008,
                    "superseded_by": "inertia_factor=0.25,dt_ratio=0.1"},
                   {"variant": "inertia_factor=0.25,dt_ratio=0.1", "d_rattler_fraction": 0.003,
                    "d_rattler_fraction_sem": 0.002, "d_mean_coordination": 0.007,
                    "d_mean_coordination_sem": 0.007}]}
    return census, physics


@pytest.mark.parametrize("closing", [True, False])
def test_variant_files_decide_which_candidates_remain(tmp_path, closing):
    import json

    from granjax.reproduce import render_report

    out = tmp_path / "rep"
    out.mkdir()
    a = _record()
    plan = a.pop("plan_record")
    (out / "analysis.json").write_text(json.dumps(a))
    (out / "plan.json").write_text(json.dumps(plan))
    if closing:  # absent files: the rows say so
        absent = render_report(out, sections_root=tmp_path / "none")
        assert "Census variants: not run. Physics variants: not run" in absent
        assert "Deficit-angle variants: not run" in absent
    census, physics = _variant_files(closing)
    (out / "rattler_variants.json").write_text(json.dumps(census))
    (out / "physics_variants.json").write_text(json.dumps(physics))
    (out / "deficit_variants.json").write_text(json.dumps({"variants": [
        {"variant": "load-bearing, 2π − 2θ", "small_deg": 168.0, "large_deg": 183.0,
         "default": True},
        {"variant": "load-bearing, n = 2 excluded", "small_deg": 143.0, "large_deg": 170.0}],
        "default_reason": "the measured graph's neighbour sets"}))
    text = render_report(out, sections_root=tmp_path / "none")
    s = json.loads((out / "summary.json").read_text())
    assert [v["variant"] for v in s["physics_variants"]] == ["damping_ratio=0.05",
                                                             "inertia_factor=4",
                                                             "damping_ratio=0.15",
                                                             "inertia_factor=0.25",
                                                             "inertia_factor=0.25,dt_ratio=0.1"]
    # a variant whose smaller-step rerun removes the effect is not a candidate
    assert ("excluded: a time-step effect, gone at the smaller step of "
            "`inertia_factor=0.25,dt_ratio=0.1`") in text
    assert "closes at least half the gap" not in text.split("inertia_factor=0.25 |")[1][:200]
    # resolved but away from the paper (more rattlers): it cannot close the gap
    assert "| damping_ratio=0.15 |" in text and "excluded: resolved, but it widens the gap" in text
    assert s["rattler_variants"][0] == {"variant": "iterated, island rule (default)",
                                        "rattler_fraction": 0.145, "sem": 0.003}
    assert s["deficit_variants"][1]["small_deg"] == 143.0
    assert "| physics | damping_ratio=0.05 |" in text
    assert "excluded: consistent with 0 (z = +1.0)" in text
    assert "excluded: 0.5 points, under a fifth of the 3.5-point gap" in text  # single pass
    assert "Default: `load-bearing, 2π − 2θ` (the measured graph's neighbour sets)" in text
    if closing:
        assert "| inertia_factor=4 | 11.5 % | -3.0 ± 0.3 % |" in text
        assert "remains: closes at least half the gap" in text
        assert "Remaining: `inertia_factor=4`." in text
    else:
        assert "closes at least half" not in text and "Remaining: `inertia_factor=4`" in text
        assert "remains: resolved, part of the gap" in text


def _fabric_record(reconstructed, deviator_share):
    return Fabric.from_json({
        "graphs": 40, "assemblies": 8, "inertial_number": 9.2e-5, "contacts": 36000,
        "fabric_anisotropy": 0.25, "fabric_anisotropy_sem": 0.01,
        "force_anisotropy_normal": 0.24, "force_anisotropy_tangential": 0.06,
        "branch_anisotropy": 0.012, "stress_ratio": 0.286, "stress_ratio_sem": 0.007,
        "stress_ratio_reconstructed": reconstructed, "strong_contact_fraction": 0.42,
        "strong_stress_share": 0.71, "strong_deviator_share": deviator_share,
        "sliding_fraction": 0.065, "force_tail_exponent": 1.5, "q_over_p_history": 0.283})


def test_fabric_section_follows_the_numbers():
    from granjax.reproduce._report import fabric_section

    low = "\n".join(fabric_section(_fabric_record(0.278, 0.94)))
    high = "\n".join(fabric_section(_fabric_record(0.300, 1.08)))
    assert "0.278 against the contacts' own 0.286 (2.8 % low" in low
    assert "0.300 against the contacts' own 0.286 (4.9 % high" in high
    # the weak network's share of q is what the strong one leaves, negative where it exceeds 1
    assert "the weak network the other 29 % of p and 6 % of q" in low
    assert "and -8 % of q" in high
    assert "| fabric anisotropy a_c (load-bearing contacts) | 0.250 ± 0.010 |" in low
    # no pipe inside a cell: every table row has exactly three
    rows = [ln for ln in low.splitlines() if ln.startswith("| ")]
    assert rows and all(ln.count("|") == 3 for ln in rows)
    assert fabric_section(None) == ["Not computed for this analysis (older analysis.json)."]


@pytest.mark.parametrize("folder", ["reproduce-quick", "reproduce"])
def test_report_only_rebuilds_the_committed_summary_and_report(tmp_path, folder):
    # the typed results hold every number of analysis.json, and summary.json and report.md
    # are functions of them alone: --report-only on a copy gives the committed files again
    import json
    import shutil
    from pathlib import Path

    from granjax.reproduce import render_report

    results = Path(__file__).parents[1] / "results"
    out = tmp_path / "results" / folder
    shutil.copytree(results / folder, out)
    a = json.loads((out / "analysis.json").read_text())
    assert a.pop("format_version") == 1  # the file's, not a result's
    assert Reproduction.from_json(a).to_json() == a
    (out / "summary.json").unlink()
    text = render_report(out, sections_root=results)
    assert json.loads((out / "summary.json").read_text()) == json.loads(
        (results / folder / "summary.json").read_text())
    # the study sections' figure links are relative to the copy; every other line is the same
    committed = (results / folder / "report.md").read_text().splitlines()
    same = [(x, y) for x, y in zip(text.splitlines(), committed, strict=True)
            if not (x.startswith("![") and "results/" in x)]
    assert all(x == y for x, y in same) and len(same) > 200


def test_limit_verdict_is_one_rule_and_follows_the_series(folders):
    # a rattler series that falls to the paper's 11 % at I -> 0 against one flat at 14.5 %:
    # the one rule (the limit's verdict, every error in quadrature) decides the sentence
    near = _record()
    near["limit"]["rattler_fraction"]["mean"] = [0.11 + 11.5 * i for i in
                                                 near["limit"]["inertial_number"]]
    far = _record()
    far["limit"]["rattler_fraction"]["mean"] = [0.145 + 11.5 * i for i in
                                                far["limit"]["inertial_number"]]
    s_near, t_near = _report(folders, "a", near)
    s_far, t_far = _report(folders, "b", far)
    from granjax.reproduce._verdicts import find

    v_near, v_far = find(s_near, "limit.rattler_fraction"), find(s_far, "limit.rattler_fraction")
    assert v_near["words"] == "consistent with" and abs(v_near["z"]) < 2
    assert v_far["words"] == "above" and v_far["z"] >= 2
    assert "so the inertial number can account for the gap" in t_near
    assert "the inertial number cannot account for all of the gap" in t_far
    lim = s_far["limit"]["rattler_fraction"]
    assert lim["dof"] == 3 and lim["exponent"] == 1.0 and lim["weighted"]
    assert s_far["rattler_fraction_limit"] == lim["x0"]
    for v in s_far["verdicts"]:  # the contract's keys, every record
        assert {"statistic", "value", "se", "reference", "z", "words"} <= set(v)


def test_runs_without_a_standard_error_are_named_and_not_weighted(folders):
    a = _record()
    a["limit"]["assemblies"] = [8, 2, 2, 2, 2]
    for name in ("mean_coordination", "rattler_fraction", "journal_entropy"):
        a["limit"][name]["sem"] = [0.002, None, None, None, None]
    s, text = _report(folders, "a", a)
    assert not s["limit"]["mean_coordination"]["weighted"]
    assert s["limit"]["mean_coordination"]["runs_without_se"] == 4
    assert "have fewer than 3 assemblies: no jackknife s.e." in text
    assert "weighted by 1/s.e.²" not in text
