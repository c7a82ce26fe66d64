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

