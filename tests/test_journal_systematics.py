"""experiments/journal_systematics.py: H_l's systematic errors and the seed study on the
committed critical-state graphs, and its estimators on synthetic journals with a known
answer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def _journal_systematics():
    import importlib
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    sys.path.insert(0, str(root / "experiments"))
    try:
        return importlib.import_module("journal_systematics")
    finally:
        sys.path.remove(str(root / "experiments"))


def test_seed_persistence_tells_kept_from_redrawn():
    # faces that keep their ΔM in every journal: kept = 1; ΔM re-drawn uniformly from 1..4 per
    # journal: kept = 1/4 = sum q^2, to the binomial s.e. of 200 faces x 30 pairs (~0.7 %)
    js = _journal_systematics()
    rng = np.random.default_rng(3)
    fixed = {f: (5, int(rng.integers(1, 5))) for f in range(200)}
    same = js.persistence([fixed] * 31, 5)
    assert same["kept"] == 1.0 and same["random_redraw"] == pytest.approx(0.25, abs=0.05)
    drawn = [{f: (5, int(rng.integers(1, 5))) for f in range(200)} for _ in range(31)]
    rnd = js.persistence(drawn, 5)
    assert rnd["kept"] == pytest.approx(0.25, abs=4 * np.sqrt(0.25 * 0.75 / 6000))
    assert rnd["random_redraw"] == pytest.approx(0.25, abs=0.01)


def test_p5_spread_of_random_redraws_is_the_binomial_floor():
    # 400 synthetic journals of one graph: 60 five-sided faces whose ΔM is re-drawn uniformly
    # from 1..4 per journal, 100 other faces fixed. The relative std of P_5,ΔM over the journals
    # is then sqrt((1 - q)/(n5 q)) = sqrt(3/60) = 0.224 for every ΔM; measured from 400 draws
    # to a relative s.e. of 1/sqrt(2 * 399) = 3.5 %, so 12 % is more than 3 s.e.
    from types import SimpleNamespace

    js = _journal_systematics()
    rng = np.random.default_rng(4)
    journals = []
    for _ in range(400):
        l5 = np.stack([np.full(60, 5), rng.integers(1, 5, 60)], 1)
        other = np.stack([np.full(100, 4), np.full(100, 2)], 1)
        entries = np.concatenate([[[6, 6]], l5, other])
        journals.append(SimpleNamespace(entries=entries, pseudo=np.zeros(len(entries), bool),
                                        forced=np.zeros(len(entries), bool)))
    rel, floor, n5 = js.p5_spread(journals)
    assert n5 == 60
    np.testing.assert_allclose(floor, np.sqrt(3 / 60), rtol=0.05)  # q from the draws
    np.testing.assert_allclose(rel, np.sqrt(3 / 60), rtol=0.12)



def test_committed_systematics_are_reproduced(tmp_path):
    # the terminus and forced-entry shifts use the default seed only: a rerun with fewer
    # random seeds gives the committed numbers to rounding
    js = _journal_systematics()
    doc = js.run(js.DEFAULT_GRAPHS, 3, tmp_path)
    committed = json.loads((Path(__file__).parents[1] / "results" / "journal_systematics"
                            / "summary.json").read_text())
    for key in ("terminus_shift", "forced_shift", "forced_fraction"):
        assert doc[key] == pytest.approx(committed[key], rel=1e-12, abs=1e-15), key
    assert (tmp_path / "section.md").read_text().startswith("On 2 committed")
