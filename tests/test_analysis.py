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
    np.testing.assert_allclose(analysis.peak_strains(cur.strain, cur.q_over_p), 0.02,
                               atol=1e-9)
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



def test_assemblies_sampled_at_their_own_strains():
    """A batch with an increment per assembly writes each assembly's rows at its own strains
    (every 1e-3 of strain rounded to its whole steps): the window means are each assembly's
    own, as in a run of that assembly alone, and the curves are on the union of the strains."""
    fine = np.round(np.arange(0, 0.25 + 1e-12, 1e-3), 9)
    coarse = np.round(np.arange(0, 0.25 + 1e-12, 1.008e-3), 9)  # 63 steps of 1.6e-5
    qp = lambda s: 0.3 + 0.1 * np.sin(40 * s)  # noqa: E731
    a = _history(qp(fine), 0.18 + 0 * fine, fine, assemblies=1)
    b = _history(qp(coarse), 0.19 + 0 * coarse, coarse, assemblies=1)
    b[:, HISTORY_COLUMNS.index("assembly")] = 1
    both = np.vstack([a, b])
    qp_w, por_w = analysis.window_means(both, (0.16, 0.25))
    alone = [analysis.window_means(h, (0.16, 0.25)) for h in (a, b)]
    # the same rows averaged in the same order: equal to the last bit
    np.testing.assert_array_equal(qp_w, [alone[0][0][0], alone[1][0][0]])
    np.testing.assert_array_equal(por_w, [alone[0][1][0], alone[1][1][0]])
    # a mean of ~90 equal values: within a few ulps of the value
    np.testing.assert_allclose(por_w, [0.18, 0.19], rtol=1e-14)
    cur = analysis.read_curves(both)
    # the union grid over the range both cover (coarse ends at 248 x 1.008e-3 = 0.249984)
    assert cur.strain[0] == 0.0 and cur.strain[-1] == coarse[-1]
    assert np.all(np.isin(fine[fine <= coarse[-1]], cur.strain))
    assert np.all(np.isin(coarse, cur.strain))
    # linear interpolation of a smooth curve sampled every 1e-3: |error| <= h^2/8 max|q''|
    # = (1.008e-3)^2 / 8 x 0.1 x 40^2 = 2.0e-5
    np.testing.assert_allclose(cur.q_over_p, qp(cur.strain)[None].repeat(2, 0), atol=2.1e-5)
def test_quasistatic_limit_recovers_a_known_law():
    rng = np.random.default_rng(1)
    inertial = np.array([1e-3, 2e-3, 4e-3, 1e-2, 2e-2])
    x0, a, b = 3.2, -4.0, 0.5
    sigma = 0.002
    values = [x0 + a * i**b + sigma * rng.standard_normal(16) for i in inertial]
    fit = analysis.quasistatic_limit(inertial, values)
    # the jackknife s.e. is the uncertainty of x0: the truth lies within a few of it
    assert abs(fit.x0 - x0) < 4 * fit.x0_sem
    assert 0 < fit.x0_sem < 0.1
    assert fit.b == pytest.approx(b, abs=0.2)
    assert fit.residual < 3 * sigma
    # the per-run s.e. of a mean is the jackknife's: std / sqrt(16) for leave-one-out
    np.testing.assert_allclose(fit.sem, [analysis.mean_sem(v)[1] for v in values], rtol=1e-12)
    spread = analysis.limit_spread(inertial, fit.mean, fit.sem)
    # 3 ranges of 3 runs, 2 of 4, 1 of 5; the full range is the fit above
    assert len(spread["x0"]) == 6 and spread["ranges"][-1] == [1e-3, 2e-2]
    assert spread["x0"][-1] == pytest.approx(fit.x0, abs=1e-9)
    assert spread["spread"] == pytest.approx(max(spread["x0"]) - min(spread["x0"]))


def test_quasistatic_limit_of_a_pooled_statistic():
    # per assembly: coordination counts; the run's statistic is the pooled n̄ (ratio of sums)
    rng = np.random.default_rng(2)
    inertial = np.array([1e-4, 3e-4, 1e-3, 3e-3])
    runs = []
    for i in inertial:
        p3 = 0.6 + 40 * i  # more n = 2 particles at larger I
        runs.append(np.stack([rng.multinomial(1000, [0, 0, p3 / 2, 1 - p3, p3 / 2]) * 0
                              + rng.multinomial(1000, [0, 0, 0.2 + 40 * i, 0.5, 0.3 - 40 * i])
                              for _ in range(10)]))
    fit = analysis.quasistatic_limit(inertial, runs, statistic=analysis.pooled_mean)
    np.testing.assert_allclose(fit.mean, [analysis.pooled_mean(r) for r in runs])
    assert abs(fit.x0 - 3.1) < 4 * fit.x0_sem + 1e-3 and np.all(fit.sem > 0)


def test_jackknife_sem_of_a_mean_and_of_groups():
    v = np.random.default_rng(3).standard_normal(12)
    se = analysis.jackknife_sem(lambda keep: v[keep].mean(), v.size)
    assert se == pytest.approx(v.std(ddof=1) / np.sqrt(v.size), rel=1e-12)
    assert len(analysis.jackknife_groups(168)) == 20
    assert np.isnan(analysis.jackknife_sem(lambda keep: 1.0, 2))


def test_peak_plateau_and_critical_strains_per_assembly():
    strain = np.round(np.arange(0, 0.2501, 1e-3), 9)
    # a flat-topped q/p: 0.5 between 1 % and 3 %, falling to 0.3 by 6 %
    qp = np.interp(strain, [0, 0.01, 0.03, 0.06, 0.25], [0.0, 0.5, 0.5, 0.3, 0.3])
    plateau = analysis.peak_plateau(strain, np.stack([qp, qp]), points=1)
    assert plateau["within_1pct"][0] <= 0.0105 and plateau["within_1pct"][1] >= 0.03
    assert plateau["within_2pct"][0] <= plateau["within_1pct"][0]
    assert plateau["within_2pct"][1] >= plateau["within_1pct"][1]
    por = np.full_like(strain, 0.18)
    # noise-free tail: the band is 5 % of the drop 0.5 -> 0.3 (0.01), which the raw curve
    # enters at 5.85 %; the running mean (±1 % of strain) can only delay that, by at most 1 %
    crit = analysis.critical_strains(strain, np.stack([qp, qp]), np.stack([por, por]))
    assert crit.shape == (2,) and crit[0] == crit[1]
    assert 0.0585 - 1e-9 <= crit[0] <= 0.0685


def test_pooled_mean_is_a_ratio_of_sums():
    c = np.array([[0, 0, 1, 1], [0, 0, 0, 2]])
    assert analysis.pooled_mean(c) == pytest.approx((2 + 3 + 6) / 4)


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


# -- the I -> 0 estimator of the reports (limit_estimate) ---------------------------------------
_I_SERIES = np.array([9.2e-5, 2.3e-4, 4.6e-4, 9.2e-4, 1.8e-3])  # the paper-scale I series
_SIGMA = np.array([0.004, 0.003, 0.003, 0.001, 0.003])  # its rattler-fraction s.e. (rounded)


@pytest.mark.parametrize(("b_true", "a"), [(0.5, -3.9), (1.0, 11.5), (0.7, 1.5)])
@pytest.mark.parametrize("with_se", [True, False])
def test_limit_estimate_covers_the_true_limit(b_true, a, with_se):
    # a known law x0 + a I^b with noise of known size, 400 times: the stated total error
    # covers the true x0 at 2 s.e. in at least 95 % of the trials less 3 binomial s.e.
    # (sqrt(0.95 * 0.05 / 400) = 0.011); b = 0.7 is not one of the compared exponents, so
    # there the exponent's profile has to carry the difference
    rng = np.random.default_rng(int(10 * b_true) + with_se)
    x0, trials, hits = 0.145, 400, 0
    for _ in range(trials):
        y = x0 + a * _I_SERIES**b_true + _SIGMA * rng.standard_normal(_I_SERIES.size)
        e = analysis.limit_estimate(_I_SERIES, y, _SIGMA if with_se else [None] * 5)
        hits += abs(e.x0 - x0) <= 2 * e.total_se
        assert e.dof == 3 and e.weighted == with_se
    assert hits / trials >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / trials)


def test_limit_estimate_statistical_error_is_the_scatter_of_x0():
    # at the true exponent the statistical s.e. (before the sqrt(chi2/dof) inflation) is the
    # standard deviation of x0 over repeated experiments: 1000 trials measure that std to
    # 1/sqrt(2 * 999) = 2.2 %, so 8 % is more than 3 s.e.
    rng = np.random.default_rng(5)
    x0s, se = [], None
    for _ in range(1000):
        y = 3.26 - 3.9 * _I_SERIES**0.5 + _SIGMA * rng.standard_normal(_I_SERIES.size)
        e = analysis.limit_estimate(_I_SERIES, y, _SIGMA, exponents=(0.5,))
        x0s.append(e.x0)
        se = e.stat_se / e.scale
    assert np.std(x0s, ddof=1) == pytest.approx(se, rel=0.08)
    assert abs(np.mean(x0s) - 3.26) < 4 * se / np.sqrt(1000)  # unbiased


def test_limit_estimate_statistical_error_is_the_jackknife_of_the_refit():
    # each run's s.e. is its jackknife over assemblies; at fixed b and weights x0 is linear in
    # the runs' values, so the covariance equals the jackknife variance of the refit (runs'
    # variances added) to rounding
    rng = np.random.default_rng(9)
    runs = [0.145 + 11.5 * i + 0.01 * rng.standard_normal(8) for i in _I_SERIES]
    mean = np.array([r.mean() for r in runs])
    sem = np.array([analysis.mean_sem(r)[1] for r in runs])
    e = analysis.limit_estimate(_I_SERIES, mean, sem, exponents=(1.0,))
    w = 1 / sem**2
    var = 0.0
    for k, r in enumerate(runs):
        def refit(keep, k=k, r=r):
            m = mean.copy()
            m[k] = r[keep].mean()
            basis = np.stack([np.ones(5), _I_SERIES], 1)
            return np.linalg.solve(basis.T @ (basis * w[:, None]), basis.T @ (w * m))[0]

        var += analysis.jackknife_sem(refit, r.size) ** 2
    assert e.stat_se / e.scale == pytest.approx(np.sqrt(var), rel=1e-9)


def test_limit_estimate_model_systematic_and_exponent_choice():
    # data exactly on x0 / (1 + c I): the second form recovers x0, and the systematic is the
    # power law's miss; data exactly on x0 + a sqrt(I): b = 1/2 is chosen with chi^2 ~ 0
    y = 0.11 / (1 + 300 * _I_SERIES)
    e = analysis.limit_estimate(_I_SERIES, y, _SIGMA, exponents=(1.0,))
    assert e.model_alternative == pytest.approx(0.11, rel=1e-9)
    assert e.model_systematic == pytest.approx(abs(e.x0 - 0.11), rel=1e-9)
    y2 = 3.26 - 3.9 * np.sqrt(_I_SERIES)
    e2 = analysis.limit_estimate(_I_SERIES, y2, _SIGMA)
    assert e2.exponent == 0.5 and e2.chi2 < 1e-12 and e2.x0 == pytest.approx(3.26, abs=1e-9)
    assert e2.candidates[1.0]["chi2"] > 1.0
    with pytest.raises(ValueError, match="needs >= 4"):
        analysis.limit_estimate(_I_SERIES[:3], y2[:3], _SIGMA[:3])
