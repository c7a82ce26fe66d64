"""The exponential-family solver and Model I (float64 from conftest)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granjax import entropy
from granjax.entropy import _solver

# Solver tolerance in float64 is 1e-12 relative; the moments are recomputed from the
# returned distribution with ~K·D·eps ≈ 1e-14 rounding, so 2e-12 relative is the bound.
CONSTRAINT_RTOL = 2e-12
# λ2 = 0 exactly at the solution; the returned λ2 differs by the solver's residual divided
# by the smallest covariance eigenvalue (≥ 1e-2 on these supports): ≤ 1e-10.
LAMBDA2_ATOL = 1e-9


def _voids_range(l_max):
    return 2 * l_max / (l_max - 2), 6.0


@pytest.mark.parametrize("nbar", [2.6, 3.0, 3.23, 4.0, 5.0])
def test_maxent_voids_meets_constraints(nbar):
    s = entropy.maxent_voids(nbar)
    lbar = 2 * nbar / (nbar - 2)
    assert bool(s.converged)
    assert float(s.marginal.sum()) == pytest.approx(1.0, abs=1e-14)
    assert float(s.mean) == pytest.approx(lbar, rel=CONSTRAINT_RTOL)
    assert float(s.mean_delta_m) == pytest.approx(nbar / (nbar - 2), rel=CONSTRAINT_RTOL)
    assert float(s.residual) <= 1e-12
    # joint is zero outside the support ΔM ≤ l − 1
    l = np.asarray(s.values)[:, None]
    dm = np.asarray(s.delta_m)[None, :]
    assert np.all(np.asarray(s.joint)[dm > l - 1] == 0)


@pytest.mark.parametrize("nbar", [2.2, 3.23, 4.5, 6.5])
def test_maxent_particles_meets_constraints(nbar):
    s = entropy.maxent_particles(nbar)
    assert bool(s.converged)
    assert float(s.mean) == pytest.approx(nbar, rel=CONSTRAINT_RTOL)
    assert float(s.mean_delta_m) == pytest.approx(nbar / 2, rel=CONSTRAINT_RTOL)


def test_paper_model1_entropy():
    # Paper Section 2: with n̄ = 3.23 the predicted H_l is 3.306 (three decimals given).
    s = entropy.maxent_voids(3.23, l_max=14)
    assert float(s.entropy) == pytest.approx(3.306, abs=5e-4)


@pytest.mark.parametrize(
    "solve",
    [
        lambda n: entropy.maxent_voids(n),
        lambda n: entropy.maxent_particles(n),
        lambda n: entropy.minxent_particles(
            n, np.array([0.2, 0.35, 0.25, 0.12, 0.06, 0.02]), reading="spread"
        ),
        lambda n: entropy.minxent_particles(
            n, np.array([0.2, 0.35, 0.25, 0.12, 0.06, 0.02]), reading="cell"
        ),
    ],
    ids=["voids", "particles", "minxent-spread", "minxent-cell"],
)
@pytest.mark.parametrize("nbar", [2.7, 3.23, 4.1])
def test_lambda2_vanishes(solve, nbar):
    # ⟨ΔM⟩ = ⟨k⟩/2 is what a uniform ΔM within each column gives, so λ2 = 0 at the solution.
    s = solve(nbar)
    assert abs(float(s.multipliers[1])) < LAMBDA2_ATOL
    # and then P(ΔM | k) is uniform: every non-zero cell of a column is equal
    j = np.asarray(s.joint)
    for row, k in zip(j, np.asarray(s.values), strict=True):
        cells = row[: int(k) - 1]
        if cells.sum() > 0:
            np.testing.assert_allclose(cells, cells.mean(), rtol=1e-9)


@st.composite
def _perturbation(draw):
    nbar = draw(st.floats(2.45, 5.9))
    seed = draw(st.integers(0, 2**31 - 1))
    return nbar, seed


@settings(max_examples=40, deadline=None)
@given(_perturbation())
def test_maxent_is_maximal(case):
    """No perturbation that keeps normalisation and both moments raises the entropy."""
    nbar, seed = case
    s = entropy.maxent_voids(nbar)
    col, row = _solver._support(3, 14, jnp.float64)[2][:2]
    p = np.asarray(s.joint)[col, row]
    k = np.asarray(s.values)[col]
    dm = np.asarray(s.delta_m)[row]
    # Perturb only cells with visible mass, so that the step ε (bounded by the smallest
    # such cell to keep q ≥ 0) is large enough for the entropy drop to exceed rounding.
    big = p >= 1e-4
    assert big.sum() >= 5
    a = np.stack([np.ones_like(k), k, dm])[:, big]  # constraints: Σp, Σ k p, Σ ΔM p
    rng = np.random.default_rng(seed)
    v = np.zeros_like(p)
    vb = rng.normal(size=big.sum())
    vb -= a.T @ np.linalg.lstsq(a.T, vb, rcond=None)[0]  # project onto the null space
    v[big] = vb
    assert np.allclose(np.stack([np.ones_like(k), k, dm]) @ v, 0, atol=1e-10)
    eps = 0.5 * p[big].min() / np.abs(vb).max()  # keeps every cell strictly positive
    q = p + eps * v

    def h(x):
        x = x[x > 0]
        return -np.sum(x * np.log(x))

    # Strict concavity: H(q) − H(p) ≈ −ε²/2 Σ v²/p; the test is meaningful only while
    # that drop is far above the ~1e-15 rounding of H.
    drop = 0.5 * eps**2 * np.sum(vb**2 / p[big])
    assert drop > 1e-12
    assert h(q) < h(p) - 0.1 * drop


@pytest.mark.parametrize("l_max", [8, 14, 20])
def test_stability_sweep_converges(l_max):
    """Damped Newton from the default start converges over the whole feasible range."""
    lo, hi = _voids_range(l_max)
    # open interval; 1e-4 from each end keeps l̄ inside (3, l_max)
    ns = jnp.linspace(lo + 1e-4, hi - 1e-4, 400)
    sols = jax.vmap(lambda n: entropy.maxent_voids(n, l_max=l_max, throw=False))(ns)
    assert bool(jnp.all(sols.converged)), np.asarray(ns)[~np.asarray(sols.converged)]
    assert int(sols.iterations.max()) <= 60
    lbar = 2 * ns / (ns - 2)
    np.testing.assert_allclose(sols.mean, lbar, rtol=CONSTRAINT_RTOL)


def test_vmap_equals_one_by_one():
    ns = np.linspace(2.5, 5.5, 7)
    batched = jax.vmap(lambda n: entropy.maxent_voids(n, throw=False))(jnp.asarray(ns))
    for i, n in enumerate(ns):
        single = entropy.maxent_voids(float(n))
        # same algorithm, different fusion under vmap: equal to a few ulps
        np.testing.assert_allclose(batched.marginal[i], single.marginal, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(batched.multipliers[i], single.multipliers, atol=1e-12)
        assert int(batched.iterations[i]) == int(single.iterations)


def test_vmap_over_priors_and_targets():
    rng = np.random.default_rng(0)
    priors = rng.uniform(0.05, 1.0, size=(16, 6))
    ns = rng.uniform(2.5, 5.0, size=16)
    f = jax.vmap(lambda n, q: entropy.minxent_particles(n, q, throw=False))
    sols = f(jnp.asarray(ns), jnp.asarray(priors))
    assert bool(jnp.all(sols.converged))
    for i in (0, 7, 15):
        single = entropy.minxent_particles(float(ns[i]), priors[i])
        np.testing.assert_allclose(sols.marginal[i], single.marginal, rtol=1e-11, atol=1e-15)


def test_compiled_once_per_support_size():
    entropy.maxent_voids(3.1, l_max=11)
    before = _solver._solve_core._cache_size()
    for n in (2.7, 3.3, 4.4, 5.1):
        entropy.maxent_voids(n, l_max=11)
    assert _solver._solve_core._cache_size() == before
    entropy.maxent_voids(3.1, l_max=12)
    assert _solver._solve_core._cache_size() == before + 1


# Central differences with h = 1e-5: truncation O(h²) ≈ 1e-10, rounding eps/h ≈ 1e-11, and
# each solve is converged to ≤ 1e-12 relative (quadratic Newton: usually ~1e-16), so
# the FD estimate is good to ~1e-7 relative.
FD_H = 1e-5
FD_RTOL = 1e-6


def _fd(f, x, h=FD_H):
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("nbar", [2.8, 3.23, 4.2])
def test_grad_voids_wrt_mean_coordination(nbar):
    def ent(n):
        return entropy.maxent_voids(n).entropy

    g = jax.grad(ent)(nbar)
    assert float(g) == pytest.approx(float(_fd(ent, nbar)), rel=FD_RTOL)
    jac = jax.jacfwd(lambda n: entropy.maxent_voids(n).marginal)(nbar)
    fd = _fd(lambda n: np.asarray(entropy.maxent_voids(n).marginal), nbar)
    np.testing.assert_allclose(jac, fd, rtol=FD_RTOL, atol=1e-9)


def test_grad_wrt_prior_is_implicit_and_exact():
    q = np.array([0.2, 0.35, 0.25, 0.12, 0.06, 0.02])

    def p3(prior):
        return entropy.minxent_particles(3.23, prior).marginal

    jac = np.asarray(jax.jit(jax.jacrev(p3))(jnp.asarray(q)))
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = FD_H
        fd = (np.asarray(p3(q + e)) - np.asarray(p3(q - e))) / (2 * FD_H)
        np.testing.assert_allclose(jac[:, i], fd, rtol=FD_RTOL, atol=1e-9)


def test_gradient_is_not_unrolled():
    """The derivative comes from custom_root: it does not depend on the iteration path."""
    f_default = jax.grad(lambda n: entropy.maxent_voids(n).entropy)
    f_far = jax.grad(lambda n: entropy.maxent_voids(n, initial=jnp.array([3.0, -2.0])).entropy)
    assert float(f_default(3.23)) == pytest.approx(float(f_far(3.23)), rel=1e-10)


# ---------------------------------------------------------------- bad input and failure


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: entropy.maxent_voids(2.0), "mean_coordination must be > 2"),
        (lambda: entropy.maxent_voids(1.5), "mean_coordination must be > 2"),
        (lambda: entropy.maxent_voids(2.2), r"outside \(3, l_max=14\)"),
        (lambda: entropy.maxent_voids(6.0), r"outside \(3, l_max=14\)"),
        (lambda: entropy.maxent_voids(float("nan")), "mean_coordination must be finite"),
        (lambda: entropy.maxent_voids(float("inf")), "mean_coordination must be finite"),
        (lambda: entropy.maxent_particles(7.0), r"\(2, n_max=7\)"),
        (lambda: entropy.maxent_particles(2.0), r"\(2, n_max=7\)"),
        (lambda: entropy.maxent_particles(3.0, n_max=2), "n_max must be an integer >= 3"),
        (lambda: entropy.maxent_voids(3.0, l_max=3), "l_max must be an integer >= 4"),
        (lambda: entropy.minxent_particles(3.0, np.zeros(6)), "prior has no mass"),
        (lambda: entropy.minxent_particles(3.0, np.array([1, -1, 1.0])), "prior must be finite"),
        (lambda: entropy.minxent_particles(3.0, np.array([1, np.nan])), "prior must be finite"),
        (
            lambda: entropy.minxent_particles(3.5, np.array([0.5, 0.5, 0, 0, 0])),
            r"\(2, n_max=3\)",
        ),
        (lambda: entropy.minxent_particles(3.0, np.ones(6), reading="x"), "reading must be"),
        (
            lambda: entropy.solve_exponential_family(np.ones(5), [3.5, 2.6], k_min=2, k_max=6),
            r"target <dM> = 2.6 is outside",
        ),
        (
            lambda: entropy.solve_exponential_family(
                np.ones(5), [3.5, 1.5], k_min=2, k_max=6, method="bisection"
            ),
            "method must be one of",
        ),
    ],
)
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_prior_zeros_restrict_support():
    q = np.array([0.0, 0.3, 0.4, 0.3, 0.0, 0.0])  # n = 3, 4, 5 only
    s = entropy.minxent_particles(4.2, q)
    assert np.all(np.asarray(s.marginal)[[0, 4, 5]] == 0)
    assert float(s.max_value) == 5
    assert float(s.mean) == pytest.approx(4.2, rel=CONSTRAINT_RTOL)


def test_traced_infeasible_is_flagged_with_finite_outputs():
    ns = jnp.array([1.5, 3.23, 7.5, jnp.nan])
    sols = jax.vmap(lambda n: entropy.maxent_particles(n, throw=False))(ns)
    np.testing.assert_array_equal(sols.converged, [False, True, False, False])
    np.testing.assert_array_equal(sols.feasible, [False, True, False, False])
    for leaf in (sols.joint, sols.marginal, sols.entropy, sols.multipliers, sols.residual):
        assert bool(jnp.all(jnp.isfinite(leaf)))


def test_traced_throw_raises_at_run_time():
    f = jax.jit(lambda n: entropy.maxent_particles(n, throw=True).marginal)
    assert bool(jnp.all(jnp.isfinite(f(3.23))))
    with pytest.raises(Exception, match="did not converge"):
        jax.block_until_ready(f(7.5))


def test_not_converged_raises_with_targets_named():
    # gradient descent is linear: 3 iterations cannot reach 1e-12
    with pytest.raises(RuntimeError, match=r"targets \(<k>, <dM>\) = \(5\.25"):
        entropy.maxent_voids(3.23, method="gradient", max_iter=3)
    s = entropy.maxent_voids(3.23, method="gradient", max_iter=3, throw=False)
    assert not bool(s.converged) and int(s.iterations) == 3


@pytest.mark.parametrize("method", ["newton", "newton-undamped", "gradient"])
def test_every_method_reaches_the_same_solution(method):
    # gradient descent is linear and needs thousands of iterations; the Newton methods
    # converge within the default bound (max_iter is static: each value compiles anew)
    s = entropy.maxent_particles(3.23, method=method,
                                 max_iter=20000 if method == "gradient" else 100)
    ref = entropy.maxent_particles(3.23)
    assert bool(s.converged)
    np.testing.assert_allclose(s.marginal, ref.marginal, rtol=1e-10)


def test_damped_newton_from_far_starts():
    for start in ([10.0, 10.0], [-10.0, 5.0], [0.0, -30.0]):
        s = entropy.maxent_voids(3.23, initial=jnp.array(start))
        assert bool(s.converged)
        assert float(s.entropy) == pytest.approx(
            float(entropy.maxent_voids(3.23).entropy), rel=1e-12
        )


def test_float32_meets_its_stated_tolerance():
    with jax.enable_x64(False):
        s = entropy.maxent_voids(3.23)
        assert s.marginal.dtype == jnp.float32
        assert bool(s.converged)
        assert float(s.residual) <= entropy.default_tol(jnp.float32)
    ref = entropy.maxent_voids(3.23)
    # float32 carries ~7 digits; the distributions agree to the stated 1e-5 tolerance.
    np.testing.assert_allclose(
        np.asarray(s.marginal), np.asarray(ref.marginal), rtol=1e-4, atol=1e-6
    )


def test_uniform_prior_divergence_is_log_cells_minus_entropy():
    s = entropy.maxent_voids(3.5)
    n_cells = sum(l - 1 for l in range(3, 15))
    assert float(s.divergence) == pytest.approx(math.log(n_cells) - float(s.entropy), rel=1e-12)


@pytest.mark.parametrize("k_min, k_max", [(2, 7), (3, 14), (3, 20)])
def test_column_sums_equal_the_cell_sum(k_min, k_max):
    """The Newton loop's column-by-column dual is the same function as the per-cell one,
    with the same first and second derivatives — also at λ2 = 0 (a branch point of its
    stable evaluation) and far out, where a naive prefix sum would underflow."""
    ks, dms, cells = _solver._support(k_min, k_max, jnp.float64)
    rng = np.random.default_rng(k_max)
    log_w = jnp.asarray(np.log(rng.uniform(0.1, 1.0, k_max - k_min + 1)))
    t = jnp.asarray([(k_min + k_max) / 2, (k_min + k_max) / 4])
    lams = [(0.3, 0.0), (-1.0, 0.0), (2.0, -3.0), (-10.0, 5.0), (192658.3, -232.1), (5.0, 300.0)]
    args = (log_w, t, ks, dms, cells)

    def value_and_derivatives(f):
        # f, its gradient and its Hessian in λ, compiled once for the six λ below
        return jax.jit(lambda lam: (f(lam, *args), jax.jacfwd(f)(lam, *args),
                                    jax.jacfwd(jax.jacfwd(f))(lam, *args)))

    # the per-cell reference: f(λ) = log Σ_cells w exp(−λ·(x − t)), one exponential per cell
    by_cells = value_and_derivatives(
        lambda lam, *a: jax.nn.logsumexp(_solver._logits(lam, *a)))
    by_columns = value_and_derivatives(_solver._dual_by_columns)
    for lam in map(jnp.asarray, lams):
        (a, *da), (b, *db) = by_cells(lam), by_columns(lam)
        # both are a logsumexp of O(|λ|·k) terms: agreement to a few ulps of |f|
        assert float(b) == pytest.approx(float(a), rel=1e-14, abs=1e-14)
        for x, y in zip(da, db, strict=True):
            # moments of k ≤ 20: sums of ≤ 210 terms of size ≤ 400, ~1e-13 absolute
            np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12)
