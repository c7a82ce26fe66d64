"""Dynamics of small scenes: impact energy, momentum, rolling, neighbor-list rebuilds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granjax.dem import DEMError, Scene, driver, integrator, random_mixture

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path


def _system(scene, position, box, velocity=None, spin=None, control="fixed", friction=None,
            force_rebuild=False, chunk_length=64):
    position = np.asarray(position, np.float64)
    b = position.shape[0]
    mu = np.full(b, scene.friction if friction is None else friction)
    params = driver.make_params(scene, friction=mu, normal_stiffness=np.ones(b),
                                stiffness_ratio=np.full(b, scene.stiffness_ratio), stage="shear")
    eng = driver.engine_for(scene, control, force_rebuild=force_rebuild,
                            chunk_length=chunk_length)
    velocity = np.zeros_like(position) if velocity is None else velocity
    spin = np.zeros(position.shape[:2]) if spin is None else spin
    state = driver.init_batch(eng, position, velocity, spin, np.asarray(box, np.float64), params)
    return eng, state, params


def _energy(state, params, a=0):
    """Kinetic + normal spring + tangential spring energy of assembly a (no damping)."""
    kn = float(params.law.normal_stiffness[a])
    kt = float(params.law.tangential_stiffness[a])
    fn = np.asarray(state.normal_force[a])
    xi = np.asarray(state.history[a])
    return float(state.kinetic[a]) + 0.5 * np.sum(fn**2) / kn + 0.5 * kt * np.sum(xi**2)


TWO = Scene(n_small=2, n_large=0, damping_ratio=0.0)


def test_two_disk_impact_energy():
    """Head-on impact without damping: the energy is conserved to second order in dt
    (velocity Verlet). Measured max |dE|/E over the run: 2.7e-3, 1.1e-3, 2.9e-4 at
    dt_ratio 0.1, 0.05, 0.025, i.e. C dt_ratio^2 with C = 0.27-0.46 (the kink of the force
    at contact onset makes the constant depend on where the onset falls in a step); the
    bound 0.6 dt_ratio^2 keeps 30 % above the largest constant."""
    errors = []
    for dt_ratio in (0.1, 0.05, 0.025):
        scene = Scene(n_small=2, n_large=0, damping_ratio=0.0, dt_ratio=dt_ratio)
        pos = np.array([[[0.40, 0.5], [0.52, 0.5]]])  # gap 0.2
        vel = np.array([[[0.01, 0.0], [-0.01, 0.0]]])
        eng, state, params = _system(scene, pos, np.array([[10.0, 10.0]]), vel)
        e0 = _energy(state, params)
        step = jax.jit(eng.simulator.step)
        touched, worst = False, 0.0
        for _ in range(int(30 / (dt_ratio * scene.time_unit()))):
            state = step(state, params)
            touched |= bool(state.contacts[0] > 0)
            worst = max(worst, abs(_energy(state, params) - e0) / e0)
        assert touched and int(state.contacts[0]) == 0
        v = np.asarray(state.velocity[0])
        assert v[0, 0] < 0 < v[1, 0]  # they bounced
        assert worst < 0.6 * dt_ratio**2
        errors.append(worst)
    assert errors[2] < errors[1] / 3  # second order: a factor ~4 per halving of dt


@pytest.mark.parametrize("control", ["fixed", "biaxial"])
def test_momentum_conserved_in_periodic_cell(control):
    """Pairwise-antisymmetric contact forces: sum m v is constant up to round-off
    (steps * eps * |f| dt ~ 1e-17 here), also while the cell deforms."""
    scene = Scene(increment=1e-4, initial_packing_fraction=0.5).with_disks(40)
    pos, side = random_mixture(scene, 3)
    rng = np.random.default_rng(0)
    vel = rng.normal(scale=0.05, size=(1, 40, 2))
    eng, state, params = _system(scene, pos[None], np.array([[side, side]]), vel,
                                 rng.normal(scale=0.1, size=(1, 40)), control=control)
    mass = np.asarray(params.mass[0])[:, None]
    p0 = np.sum(mass * np.asarray(state.velocity[0]), axis=0)
    step = jax.jit(eng.simulator.step)
    collisions = 0
    for _ in range(200):
        state = step(state, params)
        collisions += int(state.contacts[0])
    assert collisions > 20
    p1 = np.sum(mass * np.asarray(state.velocity[0]), axis=0)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-15)


def _chain(spin_pattern, mu=0.5):
    """Four equal disks in a periodic row, each overlapping its neighbours by 0.002."""
    scene = Scene(n_small=4, n_large=0, friction=mu, damping_ratio=0.0)
    lx, ly = 4 * (1.0 - 0.002), 4.0
    pos = np.array([[[(k + 0.5) / 4, 0.5] for k in range(4)]])
    spin = np.array([spin_pattern], dtype=np.float64)
    return scene, _system(scene, pos, np.array([[lx, ly]]), spin=spin, chunk_length=8)


def test_rolling_disks_without_slip():
    """Counter-rotating disks in contact roll on each other: v_t = -(r w_i + r w_j) = 0,
    so no tangential force builds up and the spins stay constant."""
    scene, (eng, state, params) = _chain([0.1, -0.1, 0.1, -0.1])
    step = jax.jit(eng.simulator.step)
    for _ in range(100):
        state = step(state, params)
    assert int(state.contacts[0]) == 4  # the three inner contacts and the periodic one
    np.testing.assert_allclose(np.asarray(state.spin[0]), [0.1, -0.1, 0.1, -0.1], atol=1e-15)
    assert np.max(np.abs(np.asarray(state.tangential_force[0]))) < 1e-15


def test_sliding_disks_decelerate_at_the_coulomb_rate():
    """Co-rotating disks slip at both contacts: each spin decays at
    dw/dt = -2 r mu fn / I = -4 mu fn / (m r), fn = kn * 0.002 (analytic, exact per step)."""
    scene, (eng, state, params) = _chain([0.1, 0.1, 0.1, 0.1])
    step = jax.jit(eng.simulator.step)
    spins = []
    for _ in range(60):
        state = step(state, params)
        spins.append(np.asarray(state.spin[0]))
    spins = np.array(spins)
    dt = float(params.dt[0])
    m = np.pi * 0.25
    fn = np.asarray(state.normal_force[0])
    fn = fn[fn > 0]
    np.testing.assert_allclose(fn, 0.002, rtol=1e-9)
    rate = -4 * 0.5 * 0.002 / (m * 0.5)
    slope = (spins[50] - spins[20]) / (30 * dt)
    np.testing.assert_allclose(slope, rate, rtol=1e-9)  # constant force: exact up to rounding
    assert np.all(np.abs(np.asarray(state.velocity[0])) < 1e-15)  # no net tangential push


def test_overlap_beyond_limit_is_loud():
    """A violent impact: the overlap passes 5 % of the radius; the error names it."""
    scene = Scene(n_small=2, n_large=0)
    eng, state, params = _system(scene, np.array([[[0.40, 0.5], [0.52, 0.5]]]),
                                 np.array([[10.0, 10.0]]),
                                 np.array([[[0.5, 0.0], [-0.5, 0.0]]]), chunk_length=64)
    with pytest.raises(DEMError, match=r"assembly 0, step \d+: overlap") as e:
        driver.advance(eng, state, params, 64, stage="test")
    assert e.value.quantity == "overlap" and e.value.value > 0.05


def test_non_finite_state_is_loud():
    scene = Scene(n_small=2, n_large=0)
    pos = np.array([[[0.2, 0.5], [0.7, 0.5]], [[0.2, 0.5], [0.7, 0.5]]])
    eng, state, params = _system(scene, pos, np.array([[10.0, 10.0]] * 2), chunk_length=64)
    state = state.set(velocity=state.velocity.at[1, 0, 0].set(jnp.nan))
    with pytest.raises(DEMError, match="assembly 1, step 1: non-finite") as e:
        driver.advance(eng, state, params, 64, stage="test")
    assert e.value.assembly == 1 and e.value.step == 1


def test_time_step_above_stability_limit_is_loud():
    scene = Scene(dt_ratio=0.7)
    with pytest.raises(DEMError, match="assembly 0, step 0: time step") as e:
        driver.make_params(scene, friction=np.ones(1), normal_stiffness=np.ones(1),
                           stiffness_ratio=np.ones(1), stage="shear")
    assert e.value.quantity == "dt"
    # kt/kn = 4 halves the limit: an otherwise safe dt fails for that assembly only
    with pytest.raises(DEMError, match="assembly 1, step 0"):
        driver.make_params(Scene(dt_ratio=0.4), friction=np.ones(2),
                           normal_stiffness=np.ones(2), stiffness_ratio=np.array([1.0, 4.0]),
                           stage="shear")


def test_affine_velocity_of_the_image():
    """A contact across the periodic boundary in a cell deforming at rate dL/dt, disks at
    rest: the spring grows by dt (dL/L) l . t, the affine velocity of the image."""
    scene = Scene(n_small=2, n_large=0, damping_ratio=0.0)
    box = np.array([[10.0, 10.0]])
    pos = np.array([[[0.005, 0.50], [0.910, 0.53]]])  # j's image at x = -0.9: across x = 0
    eng, state, params = _system(scene, pos, box)
    rate = jnp.asarray([[-0.01, 0.02]])
    state = state.set(box_rate=rate)
    dt = params.dt
    st1 = state
    res = integrator._forces(jax.tree_util.tree_map(lambda x: x[0], st1),
                             jax.tree_util.tree_map(lambda x: x[0], params), dt[0])
    geom = integrator.pair_geometry(st1.position[0], st1.box[0], st1.neighbors.idx[0])
    k = int(np.nonzero(np.asarray(res[0].touching))[0][0])
    branch = np.asarray(geom.branch[k])
    assert np.asarray(geom.shift[k]).tolist() == [-1, 0]
    n = branch / np.linalg.norm(branch)
    t = np.array([-n[1], n[0]])
    expected = float(dt[0]) * np.dot(np.asarray(rate[0]) / box[0] * branch, t)
    assert abs(expected) > 1e-6
    assert float(res[0].history[k]) == pytest.approx(expected, rel=1e-12)
    # without the affine velocity (the LAMMPS peer's remap x) the spring does not move
    lammps_like = jax.tree_util.tree_map(lambda x: x[0], params)._replace(affine=0.0)
    res = integrator._forces(jax.tree_util.tree_map(lambda x: x[0], st1), lammps_like, dt[0])
    assert float(res[0].history[k]) == 0.0


def test_float32_state_keeps_its_dtype():
    """Constants follow the input dtype: a float32 scene stays float32 through steps and
    rebuilds (no silent promotion to float64 under x64)."""
    scene = Scene(increment=1e-4, initial_packing_fraction=0.5, dtype="float32").with_disks(40)
    pos, side = random_mixture(scene, 3)
    vel = np.random.default_rng(0).normal(scale=0.01, size=(1, 40, 2))
    eng, state, params = _system(scene, pos[None], np.array([[side, side]]), vel,
                                 control="biaxial", force_rebuild=True)
    state = driver.advance(eng, state, params, 64, stage="test")
    kinds = {leaf.dtype for leaf in jax.tree_util.tree_leaves(state)
             if jnp.issubdtype(leaf.dtype, jnp.floating)}
    assert kinds == {jnp.dtype(jnp.float32)}
    assert int(state.rebuilds[0]) >= 64 and not int(state.error[0])
