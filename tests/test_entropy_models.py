"""Model II (packing prior), Model III (MinXEnt) and Table 2's distance."""

import itertools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import rel_entr

from granjax import entropy

PAPER_D = [1.0, 1.5]
PAPER_F = [2.25 / 3.25, 1 / 3.25]


def brute_force_q(diameters, fractions, mu, n_cap):
    """Eqs. (estimateIIpre0)–(estimateII) with plain loops over all r^n ordered sets."""
    r = [d / 2 for d in diameters]
    q = [4 * math.atan(mu)]  # n = 2: the squirt limit
    for n in range(3, n_cap + 1):
        total = 0.0
        for i0, p0 in enumerate(fractions):
            for s in itertools.product(range(len(r)), repeat=n):
                angle = 0.0
                for j in range(n):
                    a, b = s[j], s[(j + 1) % n]
                    ra, rb = r[i0] + r[a], r[i0] + r[b]
                    c = r[a] + r[b]
                    angle += math.acos((ra * ra + rb * rb - c * c) / (2 * ra * rb))
                gap = 2 * math.pi - angle
                if gap > 1e-12:  # exact zeros (e.g. six equal disks) come out as ±1e-16
                    w = p0
                    for k in s:
                        w *= fractions[k]
                    total += gap * w
        q.append(total)
    return np.array(q)


@pytest.mark.parametrize(
    "diameters, fractions, mu",
    [
        (PAPER_D, PAPER_F, 0.5),
        (PAPER_D, PAPER_F, 0.1),
        ([1.0, 1.3, 1.6], [0.5, 0.3, 0.2], 0.3),
        ([1.0], [1.0], 0.7),
    ],
)
def test_packing_prior_matches_brute_force(diameters, fractions, mu):
    n_cap = 9
    ref = brute_force_q(diameters, fractions, mu, n_cap)
    out = entropy.packing_prior(diameters, fractions, mu, n_cap=n_cap, method="exact")
    # float64 sums of ≤ 3^9 terms of O(1): agreement to ~1e-13 relative
    np.testing.assert_allclose(np.asarray(out.q), ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.asarray(out.marginal), ref / ref.sum(), rtol=1e-12, atol=1e-15)
    assert int(out.n_max) == int(np.nonzero(ref)[0].max() + 2)


def test_paper_model2_scene():
    out = entropy.packing_prior(PAPER_D, PAPER_F, 0.5)
    # Paper Section 3: Model II over-estimates n̄ at 3.40 (two decimals given); n_max = 7
    # because no more than seven small disks fit around a large one.
    assert float(out.mean) == pytest.approx(3.40, abs=5e-3)
    assert int(out.n_max) == 7
    assert not bool(out.truncated)
    assert float(out.q[0]) == pytest.approx(4 * math.atan(0.5), rel=1e-15)


def test_six_equal_disks_are_an_exact_zero():
    out = entropy.packing_prior([1.0], [1.0], 0.5, n_cap=8, method="exact")
    assert int(out.n_max) == 5
    assert float(out.q[4]) == 0.0  # n = 6: Σθ = 2π exactly, gap zero


def test_cap_truncation_is_an_error():
    with pytest.raises(ValueError, match="n_cap=6 truncates Model II"):
        entropy.packing_prior([1.0, 3.0], [0.5, 0.5], 0.5, n_cap=6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(diameters=[1.0, -1.5], fractions=PAPER_F, friction=0.5), "diameters must be"),
        (dict(diameters=PAPER_D, fractions=[0.5, 0.6], friction=0.5), "must sum to 1"),
        (dict(diameters=PAPER_D, fractions=[1.2, -0.2], friction=0.5), "fractions must be"),
        (dict(diameters=PAPER_D, fractions=PAPER_F, friction=-0.1), "friction must be"),
        (dict(diameters=PAPER_D, fractions=[1.0], friction=0.5), "equal length"),
        (dict(diameters=PAPER_D, fractions=PAPER_F, friction=0.5, n_cap=2), "n_cap must"),
        (dict(diameters=PAPER_D, fractions=PAPER_F, friction=0.5, method="mc"), "method must"),
    ],
)
def test_packing_prior_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        entropy.packing_prior(**kwargs)


@pytest.mark.parametrize(
    "diameters, fractions",
    [(PAPER_D, PAPER_F), ([1.0, 1.3, 2.0], [0.5, 0.3, 0.2])],
)
def test_transfer_operator_against_exact(diameters, fractions):
    exact = entropy.packing_prior(diameters, fractions, 0.5, n_cap=10, method="exact")
    approx = entropy.packing_prior(
        diameters, fractions, 0.5, n_cap=10, method="transfer", bins=4096
    )
    # Linear mass splitting keeps mass and mean of Σθ exactly; the ReLU kink at 2π sees a
    # smear of one grid step h = 2π/4096, an error O(h²)·density ≲ 1e-5 in P_n.
    np.testing.assert_allclose(np.asarray(approx.marginal), np.asarray(exact.marginal), atol=2e-5)
    # halving h shrinks the error: the method converges
    coarse = entropy.packing_prior(diameters, fractions, 0.5, n_cap=10, method="transfer", bins=512)
    err_fine = np.abs(np.asarray(approx.marginal - exact.marginal)).max()
    err_coarse = np.abs(np.asarray(coarse.marginal - exact.marginal)).max()
    assert err_fine < err_coarse


# Central differences, h = 1e-6: truncation O(h²) and rounding eps/h ≈ 1e-10 — the angles
# and sums are smooth away from a gap's kink, which none of these configurations sits on.
def test_packing_prior_gradients_against_finite_differences():
    h = 1e-6

    def p2(mu, d_large):
        return entropy.packing_prior([1.0, d_large], PAPER_F, mu).marginal

    jac_mu = np.asarray(jax.jacfwd(p2, argnums=0)(0.5, 1.5))
    fd_mu = (np.asarray(p2(0.5 + h, 1.5)) - np.asarray(p2(0.5 - h, 1.5))) / (2 * h)
    np.testing.assert_allclose(jac_mu, fd_mu, rtol=1e-6, atol=1e-9)
    jac_d = np.asarray(jax.jacfwd(p2, argnums=1)(0.5, 1.5))
    fd_d = (np.asarray(p2(0.5, 1.5 + h)) - np.asarray(p2(0.5, 1.5 - h))) / (2 * h)
    np.testing.assert_allclose(jac_d, fd_d, rtol=1e-6, atol=1e-9)
    # friction lowers n̄ (the squirt gap widens): paper Fig. 9's trend
    assert float(jax.grad(lambda m: entropy.packing_prior(PAPER_D, PAPER_F, m).mean)(0.5)) < 0


def test_packing_prior_vmaps_over_friction():
    mus = jnp.linspace(0.1, 0.9, 5)
    batched = jax.vmap(lambda m: entropy.packing_prior(PAPER_D, PAPER_F, m).mean)(mus)
    single = [float(entropy.packing_prior(PAPER_D, PAPER_F, float(m)).mean) for m in mus]
    np.testing.assert_allclose(batched, single, rtol=1e-13)
    assert np.all(np.diff(np.asarray(batched)) < 0)


# ---------------------------------------------------------------- Model III


@pytest.fixture(scope="module")
def paper_prior():
    return entropy.packing_prior(PAPER_D, PAPER_F, 0.5)


def test_minxent_cell_reading_with_uniform_prior_is_model1():
    for nbar in (2.6, 3.23, 4.5):
        m3 = entropy.minxent_particles(nbar, np.ones(6), reading="cell")
        m1 = entropy.maxent_particles(nbar, n_max=7)
        np.testing.assert_allclose(m3.joint, m1.joint, rtol=1e-11, atol=1e-15)


def test_minxent_spread_reading_returns_a_prior_with_the_right_mean(paper_prior):
    q = paper_prior
    m3 = entropy.minxent_particles(float(q.mean), q, reading="spread")
    # the constraints carry no new information: P^III = P^II, multipliers 0
    np.testing.assert_allclose(m3.marginal, q.marginal, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(m3.multipliers, 0.0, atol=1e-10)
    assert float(m3.divergence) == pytest.approx(0.0, abs=1e-12)
    # the cell reading does not have this property: it moves the prior
    cell = entropy.minxent_particles(float(q.mean), q, reading="cell")
    assert np.abs(np.asarray(cell.marginal - q.marginal)).max() > 1e-3


@pytest.mark.parametrize("reading", ["cell", "spread"])
def test_minxent_meets_constraints_and_restricts_support(paper_prior, reading):
    s = entropy.minxent_particles(3.23, paper_prior, reading=reading)
    assert bool(s.converged)
    assert float(s.mean) == pytest.approx(3.23, rel=2e-12)
    assert float(s.mean_delta_m) == pytest.approx(3.23 / 2, rel=2e-12)
    assert np.all(np.asarray(s.marginal)[6:] == 0)  # n > 7 has no prior mass
    assert float(s.max_value) == 7


def test_minxent_is_minimal(paper_prior):
    """MinXEnt: the solution's divergence is below that of other feasible distributions."""
    s = entropy.minxent_particles(3.23, paper_prior, reading="cell")
    rng = np.random.default_rng(1)
    j = np.asarray(s.joint)
    n = np.asarray(s.values)[:, None] * (j > 0)
    dm = np.asarray(s.delta_m)[None, :] * (j > 0)
    mask = j > 1e-4
    a = np.stack([np.ones(mask.sum()), n[mask], dm[mask]])
    q_cell = np.where(j > 0, np.asarray(paper_prior.marginal)[:, None], 0)
    q_cell = q_cell / q_cell.sum()
    for _ in range(10):
        v = rng.normal(size=mask.sum())
        v -= a.T @ np.linalg.lstsq(a.T, v, rcond=None)[0]
        p = j.copy()
        p[mask] += 0.5 * j[mask].min() / np.abs(v).max() * v
        on = p > 0
        div = np.sum(p[on] * np.log(p[on] / q_cell[on]))
        assert div > float(s.divergence)


def test_minxent_gradients_against_finite_differences(paper_prior):
    h = 1e-5
    q = np.asarray(paper_prior.marginal)

    def p3(nbar):
        return entropy.minxent_particles(nbar, q).marginal

    jac = np.asarray(jax.jacfwd(p3)(3.23))
    fd = (np.asarray(p3(3.23 + h)) - np.asarray(p3(3.23 - h))) / (2 * h)
    # see test_entropy_solver: solves converged to 1e-12, so FD good to ~1e-7
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-9)

    def p3_mu(mu):
        prior = entropy.packing_prior(PAPER_D, PAPER_F, mu)
        return entropy.minxent_particles(3.23, prior).marginal

    jac_mu = np.asarray(jax.jacfwd(p3_mu)(0.5))
    fd_mu = (np.asarray(p3_mu(0.5 + h)) - np.asarray(p3_mu(0.5 - h))) / (2 * h)
    np.testing.assert_allclose(jac_mu, fd_mu, rtol=1e-6, atol=1e-9)


# ---------------------------------------------------------------- distance


def test_distance_is_kl_of_the_estimate_from_dem():
    rng = np.random.default_rng(3)
    a = rng.dirichlet(np.ones(6))
    b = rng.dirichlet(np.ones(6))
    assert float(entropy.distance(a, b)) == pytest.approx(rel_entr(a, b).sum(), rel=1e-13)
    assert float(entropy.distance(a, a)) == pytest.approx(0.0, abs=1e-15)


def test_distance_aligns_on_values(paper_prior):
    m1 = entropy.maxent_particles(3.23)
    # Model II's support n = 2..12 (zeros above 7) vs Model I's n = 2..7
    d = float(entropy.distance(m1, paper_prior))
    ref = rel_entr(np.asarray(m1.marginal), np.asarray(paper_prior.marginal)[:6]).sum()
    assert d == pytest.approx(ref, rel=1e-13)


def test_distance_infinite_bin_warns_with_its_name():
    est = entropy.maxent_particles(3.23)
    dem_values = np.arange(2, 8)
    dem = type("D", (), {"values": dem_values, "marginal": np.array([0.1, 0.5, 0.3, 0.1, 0, 0])})
    with pytest.warns(RuntimeWarning) as record:
        d = entropy.distance(est, dem)
    messages = [str(w.message) for w in record]
    assert any(m.startswith("distance: bin 6 has P_est = ") for m in messages)
    assert any(m.startswith("distance: bin 7 has P_est = ") for m in messages)
    assert math.isinf(float(d))
    # a bin where the estimate is zero is harmless
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = entropy.distance(np.array([0.5, 0.5, 0.0]), np.array([0.4, 0.6, 0.0]))
    assert math.isfinite(float(d))


def test_distance_is_differentiable():
    b = jnp.array([0.2, 0.5, 0.3])
    g = jax.grad(lambda a: entropy.distance(a, b))(jnp.array([0.3, 0.3, 0.4]))
    np.testing.assert_allclose(g, np.log(np.array([0.3, 0.3, 0.4]) / b) + 1, rtol=1e-13)


# ---------------------------------------------------------------- Model II with pre-knowledge


def brute_force_deficit_stats(diameters, fractions, mu, n_cap, eta):
    """Per inner size: (Σ w e^{−ηδ}, Σ w δ e^{−ηδ}) and Q_n, by plain loops (w = α Π P)."""
    r = [d / 2 for d in diameters]

    def theta(i0, a, b):
        ra, rb, c = r[i0] + r[a], r[i0] + r[b], r[a] + r[b]
        return math.acos((ra * ra + rb * rb - c * c) / (2 * ra * rb))

    q = np.zeros(n_cap - 1)
    means = []
    for i0, p0 in enumerate(fractions):
        t0 = t1 = 0.0
        for n in range(2, n_cap + 1):
            for s in itertools.product(range(len(r)), repeat=n):
                w = 1.0
                for k in s:
                    w *= fractions[k]
                if n == 2:
                    delta = 2 * math.pi - 2 * theta(i0, s[0], s[1])
                    w *= 4 * math.atan(mu)
                else:
                    delta = 2 * math.pi - sum(theta(i0, s[j], s[(j + 1) % n]) for j in range(n))
                    if delta <= 1e-12:
                        continue
                    w *= delta
                w *= math.exp(-eta[i0] * delta)
                t0 += w
                t1 += w * delta
                q[n - 2] += p0 * w
        means.append(t1 / t0)
    return np.array(means), q


def test_model2_mean_deficit_against_brute_force():
    out = entropy.packing_prior(PAPER_D, PAPER_F, 0.5, n_cap=8)
    means, q = brute_force_deficit_stats(PAPER_D, PAPER_F, 0.5, 8, [0.0, 0.0])
    np.testing.assert_allclose(out.mean_deficit, means, rtol=1e-12)
    np.testing.assert_allclose(out.q, q, rtol=1e-12)


def test_pre_knowledge_meets_the_deficits_and_matches_brute_force():
    target = np.radians([162.0, 172.0])  # the paper's measured critical-state deficits
    out = entropy.packing_prior(PAPER_D, PAPER_F, 0.5, n_cap=8, mean_deficit=target)
    # a 1-D Newton solve to 1e-13 relative; the returned mean is recomputed from the sums
    np.testing.assert_allclose(out.mean_deficit, target, rtol=1e-12)
    means, q = brute_force_deficit_stats(PAPER_D, PAPER_F, 0.5, 8, np.asarray(out.tilt))
    np.testing.assert_allclose(means, target, rtol=1e-12)
    np.testing.assert_allclose(out.marginal, q / q.sum(), rtol=1e-11, atol=1e-15)


def test_pre_knowledge_equal_to_the_models_own_deficits_changes_nothing():
    plain = entropy.packing_prior(PAPER_D, PAPER_F, 0.5)
    same = entropy.packing_prior(PAPER_D, PAPER_F, 0.5, mean_deficit=plain.mean_deficit)
    np.testing.assert_allclose(same.tilt, 0.0, atol=1e-10)
    np.testing.assert_allclose(same.marginal, plain.marginal, rtol=1e-10, atol=1e-15)


def test_pre_knowledge_gradients_against_finite_differences():
    target = np.radians([162.0, 172.0])
    h = 1e-6

    def mean_n(mu, deficits):
        return entropy.packing_prior(PAPER_D, PAPER_F, mu, mean_deficit=deficits).mean

    g_mu = float(jax.grad(mean_n, argnums=0)(0.5, jnp.asarray(target)))
    fd_mu = (float(mean_n(0.5 + h, target)) - float(mean_n(0.5 - h, target))) / (2 * h)
    # implicit derivative through the tilt solve vs central differences of two solves
    # (each to 1e-13): agreement to ~1e-6 relative
    assert g_mu == pytest.approx(fd_mu, rel=1e-5, abs=1e-8)
    g_d = np.asarray(jax.grad(mean_n, argnums=1)(0.5, jnp.asarray(target)))
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        fd = (float(mean_n(0.5, target + e)) - float(mean_n(0.5, target - e))) / (2 * h)
        assert g_d[i] == pytest.approx(fd, rel=1e-5, abs=1e-8)


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(mean_deficit=[2.8]), ValueError, "one value per diameter"),
        (dict(mean_deficit=[2.8, 7.0]), ValueError, r"\(0, 2π\)"),
        (dict(mean_deficit=[2.8, 3.0], method="transfer"), ValueError, "needs method='exact'"),
        (dict(mean_deficit=[2.8, 6.2]), ValueError, "must stay below the largest deficit"),
    ],
)
def test_pre_knowledge_bad_input(kwargs, err, match):
    with pytest.raises(err, match=match):
        entropy.packing_prior(PAPER_D, PAPER_F, 0.5, **kwargs)


# ---------------------------------------------------------------- calibration (optax)


@pytest.mark.parametrize("model", ["model2", "model3"])
def test_fit_friction_recovers_a_known_friction(model):
    """A histogram made by the model at μ = 0.3 is fitted back from μ = 0.7."""
    kw = dict(n_cap=8)
    prior = entropy.packing_prior(PAPER_D, PAPER_F, 0.3, **kw)
    if model == "model2":
        target = np.asarray(prior.marginal)
    else:
        target = np.asarray(entropy.minxent_particles(3.23, prior).marginal)
    fit = entropy.fit_friction(
        target,
        PAPER_D,
        PAPER_F,
        model=model,
        mean_coordination=3.23,
        start=0.7,
        steps=250,
        learning_rate=0.05,
        **kw,
    )
    # the distance is quadratic near its zero, so μ is recovered to ~sqrt(final loss)
    assert fit.loss < 1e-8
    assert fit.friction == pytest.approx(0.3, rel=1e-3)
    assert fit.history[0] > 100 * fit.history[-1]
    assert fit.history.shape == (251,) and fit.friction_history.shape == (251,)


def test_fit_friction_rejects_unfittable_histograms():
    with pytest.raises(ValueError, match="zero at n = \\[6, 7\\]"):
        entropy.fit_friction([0.2, 0.4, 0.3, 0.1], PAPER_D, PAPER_F, n_cap=8)
    with pytest.raises(ValueError, match="needs mean_coordination"):
        entropy.fit_friction([0.5, 0.5], PAPER_D, PAPER_F, model="model3")
    with pytest.raises(ValueError, match="probability distribution"):
        entropy.fit_friction([0.5, 0.6], PAPER_D, PAPER_F)
