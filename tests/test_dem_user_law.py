"""A user's own law parts (:func:`granjax.dem.register_law`): one written as the built-in linear
law runs bit for bit as the built-in does (normal and tangential, through the compiled step); a
new one (a power-law spring) has its force-overlap relation, its time-step bound and its
derivatives; bad registrations are refused."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granjax.dem import DEMError, LawPart, Scene, contact, driver, register_law

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path


def _linear_normal(pair, law):
    # the built-in linear law's arithmetic, term for term: kn delta - c_n v_n
    return law.normal_stiffness * pair.overlap - pair.damping_n * pair.normal_velocity


def _cundall_strack(pair, fn, history, law, dt):
    # the built-in tangential spring with its Coulomb cap and rescaling on slip
    xi = history + pair.tangential_velocity * dt
    ft = -law.tangential_stiffness * xi - pair.damping_t * pair.tangential_velocity
    cap = law.friction * fn
    slip = jnp.abs(ft) > cap
    capped = jnp.where(slip, cap * jnp.sign(ft), ft)
    xi = jnp.where(slip, -(capped + pair.damping_t * pair.tangential_velocity)
                   / law.tangential_stiffness, xi)
    return capped, xi


EXPONENT, PREFACTOR = 1.25, 100.0


def _power_normal(pair, law):
    # f_n = 100 kn delta^1.25 (no dashpot), its constants compiled into the step
    return PREFACTOR * law.normal_stiffness * jnp.maximum(pair.overlap, 0.0) ** EXPONENT


def _power_peak(scene):
    # d f / d delta = 125 kn delta^0.25 at the overlap limit of the largest disk
    delta = scene.overlap_limit * 0.5 * scene.d_large
    return PREFACTOR * EXPONENT * delta ** (EXPONENT - 1)


def _register(part):
    return contact.user_part(part.name, part.kind) or register_law(part)


@pytest.fixture(scope="module")
def parts():
    jax.config.update("jax_enable_x64", True)
    return (_register(LawPart("test-linear", "normal", _linear_normal, lambda scene: 1.0)),
            _register(LawPart("test-cundall-strack", "tangential", _cundall_strack)),
            _register(LawPart("test-power", "normal", _power_normal, _power_peak)))


def _oblique_collision(scene, steps=400):
    """Two equal disks 0.01 apart meeting obliquely and spinning (the tangential spring loads,
    sticks and slips): the batched state after each of ``steps`` steps, stacked."""
    pos = np.array([[[0.40, 0.5], [0.40 + 0.101, 0.502]]])
    vel = np.array([[[0.01, 0.003], [-0.01, -0.003]]])
    spin = np.array([[0.02, -0.01]])
    params = driver.make_params(scene, friction=np.full(1, 0.3), normal_stiffness=np.ones(1),
                                stiffness_ratio=np.ones(1), stage="shear")
    eng = driver.engine_for(scene, "fixed", chunk_length=64)
    state = driver.init_batch(eng, pos, vel, spin, np.array([[10.0, 10.0]]), params)
    step = jax.jit(eng.simulator.step)
    out = []
    for _ in range(steps):
        state = step(state, params)
        out.append((np.asarray(state.position), np.asarray(state.velocity),
                    np.asarray(state.spin), np.asarray(state.tangential_force)))
    return [np.stack(x) for x in zip(*out, strict=True)]


def test_a_user_law_written_as_the_built_in_one_runs_bit_for_bit(parts):
    """The built-in law and the same law registered as a user's normal and tangential part
    give the same positions, velocities, spins and tangential forces at every step of an
    oblique collision, to the last bit (the same arithmetic, compiled into the same step)."""
    builtin = _oblique_collision(Scene(n_small=2, n_large=0, dt_ratio=0.02))
    user = _oblique_collision(Scene(n_small=2, n_large=0, dt_ratio=0.02, law="test-linear",
                                    tangential_law="test-cundall-strack"))
    assert np.any(builtin[3] != 0)  # the spring was loaded
    for a, b in zip(builtin, user, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_new_normal_law_follows_its_force_and_bounds_the_time_step(parts):
    """The power-law part: f_n = 100 kn delta^1.25 on a static pair (float64 round-off), its
    derivative in delta by jax.jvp through pair_law equal to 125 kn delta^0.25, and the time
    step's bound from its peak_stiffness (55 kn at the overlap limit: 0.078 t_c): the default
    step 0.1 t_c is refused, one below the bound is not."""
    power = parts[2]
    law = contact.ContactLaw(*(jnp.asarray(x) for x in (0.5, 1.0, 1.0, 0.0, 0.0)))
    r = jnp.asarray(0.5)

    def fn_of(delta):
        res = contact.pair_law(1.0 - delta, jnp.asarray(0.0), jnp.asarray(0.0),
                               jnp.asarray(0.0), 0.0, 0.0, r, r, jnp.asarray(1.0),
                               jnp.asarray(1.0), jnp.asarray(0.0), jnp.asarray(True), law,
                               jnp.asarray(0.0), normal_part=power)
        return res.normal_force

    for delta in (1e-4, 1e-3, 1e-2):
        value, slope = jax.jvp(fn_of, (jnp.asarray(delta),), (jnp.asarray(1.0),))
        assert float(value) == pytest.approx(PREFACTOR * delta**EXPONENT, rel=1e-12)
        assert float(slope) == pytest.approx(PREFACTOR * EXPONENT * delta ** (EXPONENT - 1),
                                             rel=1e-10)
    scene = Scene(law="test-power").with_disks(10)
    peak = _power_peak(scene)
    assert peak > 50
    assert scene.peak_normal_stiffness() == pytest.approx(peak, rel=1e-15)
    limit = 2 / math.sqrt(12) / math.sqrt(peak)
    assert scene.stability_limit() == pytest.approx(limit, rel=1e-12)
    one = dict(friction=np.ones(1), normal_stiffness=np.ones(1), stiffness_ratio=np.ones(1),
               stage="shear")
    with pytest.raises(DEMError, match="stability limit"):
        driver.make_params(scene, **one)
    driver.make_params(Scene(law="test-power", dt_ratio=0.9 * limit).with_disks(10), **one)


def test_bad_registrations_and_unknown_names_are_refused(parts):
    with pytest.raises(ValueError, match="name = 'linear'"):
        register_law(LawPart("linear", "normal", _linear_normal, lambda s: 1.0))
    with pytest.raises(ValueError, match="name = 'test-linear'"):
        register_law(LawPart("test-linear", "normal", _linear_normal, lambda s: 1.0))
    with pytest.raises(ValueError, match="kind = 'rolling'"):
        register_law(LawPart("test-x", "rolling", _linear_normal))
    with pytest.raises(ValueError, match="peak_stiffness = None"):
        register_law(LawPart("test-y", "normal", _linear_normal))
    with pytest.raises(ValueError, match="Scene: law = 'never-registered'"):
        Scene(law="never-registered")
    # a normal part is no tangential law
    with pytest.raises(ValueError, match="Scene: tangential_law = 'test-power'"):
        Scene(tangential_law="test-power")
