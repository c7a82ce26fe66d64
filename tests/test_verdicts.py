"""The one verdict rule of the reports (granjax.reproduce._verdicts): a side only at |z| >= 2,
none without a standard error, identities labelled, seed-spread bounds with the s.e. of a
standard deviation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granjax.reproduce._verdicts import RESOLVED, phrase, std_se, verdict


@pytest.mark.parametrize(("value", "se", "words"), [
    (3.2501, 0.01, "above"),          # z = +2.01: resolved (the rule is |z| >= 2)
    (3.2499, 0.01, "consistent with"),  # z = +1.99
    (3.2099, 0.01, "below"),          # z = -2.01
    (3.2101, 0.01, "consistent with"),
    (3.30, None, "no standard error"),  # no s.e.: no side is claimed, however far
])
def test_side_only_at_two_standard_errors(value, se, words):
    v = verdict("x", value, se, 3.23)
    assert v["words"] == words
    if se is not None:
        assert v["z"] == pytest.approx((value - 3.23) / se)
    assert set(v) >= {"statistic", "value", "se", "reference", "z", "words"}


def test_reference_error_enters_in_quadrature():
    # 0.05 apart with s.e. 0.02 and 0.02: z = 0.05 / 0.0283 = 1.77, not resolved
    v = verdict("x", 1.05, 0.02, 1.0, 0.02)
    assert v["z"] == pytest.approx(0.05 / math.hypot(0.02, 0.02))
    assert v["words"] == "consistent with" and RESOLVED == 2.0


def test_identity_range_and_bound_kinds():
    ident = verdict("journal_mean_dm", 2.65, 0.006, 2.60, kind="identity")
    assert ident["words"] == "identity" and "bookkeeping, not a test" in phrase(ident)
    inside = verdict("critical_strain", 0.17, 0.01, (0.16, 0.18), kind="range")
    assert inside["words"] == "within" and inside["z"] == 0.0
    low = verdict("critical_strain", 0.143, 0.016, (0.16, 0.18), kind="range")
    assert low["words"] == "consistent with" and low["z"] == pytest.approx(-0.017 / 0.016)
    far = verdict("critical_strain", 0.10, 0.01, (0.16, 0.18), kind="range")
    assert far["words"] == "below" and "6.0 points below the paper's 16–18 %" in phrase(
        far, 1, True)
    b = verdict("spread", 0.0053, std_se(0.0053, 50), 0.005, kind="upper_bound")
    assert b["words"] == "consistent with the bound"  # 0.53 % against 0.5 %: z = 0.4
    with pytest.raises(ValueError, match="kind"):
        verdict("x", 1.0, 0.1, 1.0, kind="nearly")


def test_std_se_is_the_spread_of_a_sample_standard_deviation():
    # Monte Carlo: the std over 50 normal draws scatters by sigma / sqrt(2 (n - 1)); with
    # 4000 repetitions the measured scatter has a relative s.e. of ~1.1 %, so 5 % is > 4 s.e.
    rng = np.random.default_rng(7)
    stds = rng.standard_normal((4000, 50)).std(axis=1, ddof=1)
    assert stds.std() == pytest.approx(std_se(1.0, 50), rel=0.05)
    assert std_se(1.0, 1) is None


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
