"""experiments/near_contact_census.py: the near-contact census's n̄ and rattlers on the
committed graphs, and its sentence following the numbers."""

from __future__ import annotations

import copy
import importlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _script():
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        return importlib.import_module("near_contact_census")
    finally:
        sys.path.remove(str(ROOT / "experiments"))


def test_committed_census_is_reproduced_and_near_pairs_only_add(tmp_path):
    nc = _script()
    doc = nc.run(nc.DEFAULT_GRAPHS, tmp_path)
    committed = json.loads((ROOT / "results" / "near_contact_census" / "summary.json")
                           .read_text())
    committed.pop("format_version", None)  # the writer stamps the file, not the dict
    assert doc == committed
    for r in doc["graphs"]:  # more contacts: never more rattlers, never a lower n̄
        assert r["near"]["rattler_fraction"] <= r["default"]["rattler_fraction"]
        assert r["near"]["mean_coordination"] >= r["default"]["mean_coordination"]


def test_section_follows_the_numbers(tmp_path):
    nc = _script()
    doc = json.loads((ROOT / "results" / "near_contact_census" / "summary.json").read_text())
    high = nc.write_section(doc, tmp_path / "a.md")
    assert "above the paper's 3.23" in high
    d2 = copy.deepcopy(doc)
    for r in d2["graphs"]:  # near-contact n̄ at the paper's value: no side claimed
        r["near"]["mean_coordination"] = 3.23 + (0.01 if r is d2["graphs"][0] else -0.01)
    d2["near_mean_coordination"] = 3.23
    same = nc.write_section(d2, tmp_path / "b.md")
    assert "consistent with the paper's 3.23" in same
