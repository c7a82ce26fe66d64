"""granjax.analysis: run statistics definitions and the quasi-static extrapolation."""

import numpy as np
import pytest

from granjax import analysis
from granjax.runs import HISTORY_COLUMNS


def _history(qp_curve, por_curve, strain, inertial=1e-3, assemblies=3, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(assemblies):
        for s, q, p in zip(strain, qp_curve, por_curve, strict=True):
            row = dict.fromkeys(HISTORY_COLUMNS, 0.0)
            row.update(assembly=a, strain=s, q_over_p=q + noise * rng.standard_normal(),
                       porosity=p, inertial_number=inertial)
            rows.append([row[c] for c in HISTORY_COLUMNS])
    return np.array(rows)


def test_peak_and_critical_strain_of_a_known_curve():
    strain = np.round(np.arange(0, 0.2501, 1e-3), 9)
    # a symmetric q/p bump at 2 % on 0.3 (the running mean keeps its peak in place)
    qp = 0.3 + 0.4 * np.exp(-((strain - 0.02) / 0.01) ** 2)
    flat = np.full_like(strain, 0.18)
    cur = analysis.read_curves(_history(qp, flat, strain))
    assert analysis.peak_strain(cur.strain, cur.q_over_p) == pytest.approx(0.02, abs=1e-9)
    crit = analysis.critical_strain(cur.strain, cur.q_over_p, cur.porosity)
    # the raw bump falls below 10 % of 0.3 at 2 % + 1 % sqrt(ln(0.4 / 0.03)); the 11-row
    # running mean (±0.005 of strain) can only delay that, by at most its half-width
    raw_end = 0.02 + 0.01 * np.sqrt(np.log(0.4 / 0.03))
    assert raw_end <= crit <= raw_end + 0.005 + 1e-3
    # a porosity ramp that settles later decides: the solid fraction 0.83 - 0.02 min(s/8 %, 1)
    # is within 0.002 of 0.81 from s = 7.2 %; on the linear ramp the running mean is exact
    por = 0.17 + 0.02 * np.clip(strain / 0.08, 0, 1)
    cur = analysis.read_curves(_history(qp, por, strain))
    crit = analysis.critical_strain(cur.strain, cur.q_over_p, cur.porosity)
    assert crit == pytest.approx(0.072, abs=1e-9)


def test_read_curves_keeps_last_duplicate_row():
    strain = np.array([0.0, 1e-3, 2e-3])
    h = _history([0.1, 0.2, 0.3], [0.2, 0.2, 0.2], strain, assemblies=1)
    dup = h[1].copy()
    dup[HISTORY_COLUMNS.index("q_over_p")] = 0.25
    cur = analysis.read_curves(np.vstack([h, dup]))
    np.testing.assert_array_equal(cur.q_over_p[0], [0.1, 0.25, 0.3])


def test_quasistatic_limit_recovers_a_known_law():
    rng = np.random.default_rng(1)
    inertial = np.array([1e-3, 2e-3, 4e-3, 1e-2, 2e-2])
    x0, a, b = 3.2, -4.0, 0.5
    sigma = 0.002
    values = [x0 + a * i**b + sigma * rng.standard_normal(16) for i in inertial]
    fit = analysis.quasistatic_limit(inertial, values, bootstrap=300, seed=0)
    # the bootstrap spread is the uncertainty of x0: the truth lies within a few of it
    assert abs(fit.x0 - x0) < 4 * fit.x0_sem
    assert 0 < fit.x0_sem < 0.1
    assert fit.b == pytest.approx(b, abs=0.2)
    assert fit.residual < 3 * sigma


def test_quasistatic_limit_rejects_bad_input():
    with pytest.raises(ValueError, match="needs >= 4"):
        analysis.quasistatic_limit([1e-3, 2e-3, 4e-3], [[1.0, 1.1]] * 3)
    with pytest.raises(ValueError, match="must be > 0"):
        analysis.quasistatic_limit([0.0, 1e-3, 2e-3, 4e-3], [[1.0, 1.1]] * 4)
    with pytest.raises(ValueError, match="no finite values"):
        analysis.quasistatic_limit([1e-3, 2e-3, 4e-3, 8e-3], [[1.0], [np.nan], [1.0], [1.0]])


def test_kl_divergence():
    assert analysis.kl_divergence([0.5, 0.5], [0.5, 0.5]) == 0.0
    assert analysis.kl_divergence([0.5, 0.5], [1.0, 0.0]) == np.inf
    assert analysis.kl_divergence([1, 3], [2, 2]) == pytest.approx(
        0.25 * np.log(0.5) + 0.75 * np.log(1.5))
