"""The contact law of one pair: analytic stick-slip, the Coulomb cap, damping, history reset."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granjax.dem import neighbors
from granjax.dem.contact import ContactLaw, pair_force

R = 0.5
MASS = np.pi * R**2


def _law(mu=0.5, kn=1.0, kt=1.0, zn=0.0, zt=0.0, dtype=jnp.float64):
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return ContactLaw(f(mu), f(kn), f(kt), f(zn), f(zt))


@jax.jit
def _pair(branch, rate, wi, wj, xi, law, dt):
    r = jnp.asarray(R, branch.dtype)
    m = jnp.asarray(MASS, branch.dtype)
    return pair_force(branch, rate, wi, wj, r, r, m, m, xi, jnp.asarray(True), law, dt)


@pytest.mark.parametrize("drive", ["translation", "rotation"])
def test_stick_then_slip_analytic(drive):
    """Loaded pair (overlap 0.01, fn = kn delta), constant relative tangential speed V:
    ft = -kt V dt k while |ft| < mu fn (stick), then ft = -mu fn (slip), spring = mu fn / kt."""
    delta, v, dt, mu = 0.01, 1e-3, 0.05, 0.5
    law = _law(mu=mu)
    branch = jnp.array([2 * R - delta, 0.0])
    if drive == "translation":
        rate, wi, wj = jnp.array([0.0, v]), 0.0, 0.0  # t = (0, 1): v_t = V
    else:
        rate, wi, wj = jnp.zeros(2), -v / (2 * R), -v / (2 * R)  # v_t = -(r wi + r wj) = V
    xi = jnp.zeros(())
    fn_exact = delta
    for k in range(1, 200):
        res = _pair(branch, rate, jnp.asarray(wi), jnp.asarray(wj), xi, law, jnp.asarray(dt))
        xi = res.history
        stick = -k * v * dt
        expected = stick if abs(stick) < mu * fn_exact else -mu * fn_exact
        # exact arithmetic up to the accumulated sum of k increments (k ulps)
        assert float(res.normal_force) == pytest.approx(fn_exact, rel=1e-14)
        assert float(res.tangential_force) == pytest.approx(expected, rel=1e-12, abs=1e-18)
        # torque on each disk is -r ft
        assert float(res.torque_i) == pytest.approx(-R * expected, rel=1e-12, abs=1e-18)
    assert float(xi) == pytest.approx(mu * fn_exact, rel=1e-12)  # spring rescaled on slip


def test_history_reset_when_contact_opens():
    law = _law()
    res = _pair(jnp.array([2 * R + 1e-6, 0.0]), jnp.array([0.0, 1.0]), jnp.zeros(()),
                jnp.zeros(()), jnp.asarray(0.003), law, jnp.asarray(0.05))
    assert float(res.history) == 0.0 and float(res.tangential_force) == 0.0
    assert not bool(res.touching)


def test_damping_never_makes_fn_negative():
    """A fast-opening contact: kn delta - c vn < 0 is clamped at zero (limit_damping)."""
    law = _law(zn=0.9, zt=0.45)
    res = _pair(jnp.array([2 * R - 1e-4, 0.0]), jnp.array([1.0, 0.0]), jnp.zeros(()),
                jnp.zeros(()), jnp.asarray(0.0), law, jnp.asarray(0.05))
    assert bool(res.touching)
    assert float(res.normal_force) == 0.0
    assert float(res.tangential_force) == 0.0  # the cap mu fn = 0


@settings(max_examples=60, deadline=None)
@given(
    dx=st.floats(-1.2, 1.2), dy=st.floats(-1.2, 1.2),
    vx=st.floats(-1, 1), vy=st.floats(-1, 1), wi=st.floats(-2, 2), wj=st.floats(-2, 2),
    xi=st.floats(-0.05, 0.05), mu=st.floats(0, 2), zn=st.floats(0, 1),
)
def test_coulomb_cap_property(dx, dy, vx, vy, wi, wj, xi, mu, zn):
    """|ft| <= mu fn and fn >= 0 for any kinematics, spring and damping."""
    law = _law(mu=mu, zn=zn, zt=zn / 2)
    res = _pair(jnp.array([dx, dy]), jnp.array([vx, vy]), jnp.asarray(wi), jnp.asarray(wj),
                jnp.asarray(xi), law, jnp.asarray(0.05))
    fn, ft = float(res.normal_force), float(res.tangential_force)
    assert fn >= 0
    # the cap is applied as mu fn * sign: equality up to one rounding of the product
    assert abs(ft) <= mu * fn * (1 + 1e-15) + 1e-300
    assert np.all(np.isfinite(np.asarray(res.force)))


def test_gradient_safe_at_zero_distance():
    law = _law()

    def fx(x):
        res = pair_force(x, jnp.zeros(2), 0.0, 0.0, R, R, MASS, MASS, jnp.asarray(0.0),
                         jnp.asarray(True), law, 0.05)
        return jnp.sum(res.force)

    g = jax.grad(fx)(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(g)))


def test_vmap_and_float32():
    law = _law(dtype=jnp.float32)
    b = jnp.asarray([[0.99, 0.0], [0.0, 0.98]], jnp.float32)
    res = jax.vmap(
        lambda x: pair_force(x, jnp.zeros(2, jnp.float32), jnp.float32(0), jnp.float32(0),
                             jnp.float32(R), jnp.float32(R), jnp.float32(MASS),
                             jnp.float32(MASS), jnp.float32(0), jnp.asarray(True), law,
                             jnp.float32(0.05)))(b)
    assert res.force.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(res.normal_force), [0.01, 0.02], rtol=1e-5)


def test_carry_history_matches_ids():
    n = 5
    old = jnp.array([[0, 1, 2, 5, 5], [3, 2, 4, 5, 5]])
    vals = jnp.array([1.0, 2.0, 3.0, 9.0, 9.0])
    new = jnp.array([[1, 0, 3, 5, 5, 5], [2, 1, 4, 5, 5, 5]])
    out = np.asarray(neighbors.carry_history(old, vals, new, n))
    np.testing.assert_array_equal(out, [2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    order = neighbors.canonical_order(jnp.array([[3, 0, 5, 1], [4, 2, 5, 2]]), n)
    np.testing.assert_array_equal(np.asarray(order), [[0, 1, 3, 5], [2, 2, 4, 5]])
