"""Rolling resistance (a spring-slider on the relative rolling, LAMMPS's ``rolling sds``): the
threshold torque against an analytic reference, a batch that sweeps mu_r in one call (mu_r = 0
in it is the law without the part, bit for bit), the cap on every contact's moment, the
snapshot's ``rolling_moment``, checkpoints, the time step's bound and bad input."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granjax import runs
from granjax.dem import DEMError, Scene, compact, contact, driver, shear

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

SCENE = Scene(n_small=28, n_large=12, increment=1e-4, strain=0.01, snapshot_strains=(0.01,))
MU_R = np.array([0.0, 0.3])


@pytest.fixture(scope="module")
def x64():
    jax.config.update("jax_enable_x64", True)


def _spin_under_torque(torque_over_cap, steps=6000, dt=0.05):
    """(spins (steps,), angles (steps,), moments (steps,), cap, I, k_r R*^2) of a disk of
    radius 0.5 whose centre is held at overlap 1e-3 against a fixed, non-spinning disk of the
    same size (mu = 0: no tangential force; f_n = kn delta = 1e-3) while a constant torque of
    ``torque_over_cap`` times the rolling cap mu_r R* f_n acts on it from rest; velocity
    Verlet on the spin, the contact's moment from the half-step spin as in the engine."""
    r, delta, mu_r, k_r = 0.5, 1e-3, 0.2, 1.0
    mass = math.pi * r * r
    inertia = 0.5 * mass * r * r
    law = contact.ContactLaw(*(jnp.asarray(x) for x in (0.0, 1.0, 1.0, 0.0, 0.0)),
                             rolling_friction=jnp.asarray(mu_r),
                             rolling_stiffness=jnp.asarray(k_r),
                             rolling_damping=jnp.asarray(1.4))
    r_star = r * r / (2 * r)
    c_r = contact.rolling_damping(jnp.asarray(mass), jnp.asarray(mass), law)
    cap = mu_r * r_star * delta  # f_n = kn delta, kn = 1
    tau = torque_over_cap * cap
    zero = jnp.zeros(())

    def moment(spin, history):
        res = contact.pair_law(jnp.asarray(2 * r - delta), zero, zero, zero, spin, zero,
                               jnp.asarray(r), jnp.asarray(r), jnp.asarray(mass),
                               jnp.asarray(mass), zero, jnp.asarray(True), law,
                               jnp.asarray(dt),
                               rolling=contact.RollingPair(spin, zero, jnp.asarray(r_star),
                                                           c_r, history))
        return res.rolling_moment, res.rolling_history

    def step(carry, _):
        spin, angle, m, hist = carry
        half = spin + 0.5 * dt * (tau + m) / inertia
        angle = angle + half * dt
        m, hist = moment(half, hist)
        spin = half + 0.5 * dt * (tau + m) / inertia
        return (spin, angle, m, hist), (spin, angle, m)

    _, (spins, angles, moments) = jax.lax.scan(jax.jit(step), (zero, zero, zero, zero), None,
                                               length=steps)
    return (np.asarray(spins), np.asarray(angles), np.asarray(moments), cap, inertia,
            k_r * r_star**2)


def test_a_torque_below_the_rolling_cap_does_not_roll_the_disk_away(x64):
    """Below the cap (0.8 of mu_r R* f_n) the disk turns to the static angle tau / (k_r R*^2)
    and stops: the rolling mode is damped at 0.7 of critical (zeta_r = 1.4), so it overshoots
    by 5 % and the spring never slips (|M| stays below the cap); after 6,000 steps (40 of the
    mode's damping times) the angle is the static one to 1e-9 and the spin is below 1e-12 of
    the speed tau / sqrt(k_r R*^2 I) of the undamped swing."""
    spins, angles, moments, cap, inertia, k_rot = _spin_under_torque(0.8)
    static = 0.8 * cap / k_rot
    assert np.max(np.abs(moments)) < cap
    assert angles[-1] == pytest.approx(static, rel=1e-9)
    assert abs(spins[-1]) < 1e-12 * 0.8 * cap / math.sqrt(k_rot * inertia)


def test_a_torque_above_the_rolling_cap_rolls_the_disk_away(x64):
    """Above the cap (1.2 of mu_r R* f_n) the contact slips and its moment is the cap itself:
    the spin grows at the constant rate (tau - mu_r R* f_n) / I, which velocity Verlet
    integrates exactly (to round-off, 1e-9 relative over the last half of the run)."""
    spins, angles, moments, cap, inertia, _ = _spin_under_torque(1.2)
    half = len(spins) // 2
    np.testing.assert_allclose(moments[half:], -cap, rtol=1e-12)
    rate = (spins[-1] - spins[half]) / ((len(spins) - 1 - half) * 0.05)
    assert rate == pytest.approx(0.2 * cap / inertia, rel=1e-9)
    assert angles[-1] > 100 * cap / (1.0 * 0.25**2)  # far past any elastic angle


@pytest.fixture(scope="module")
def packed(x64):
    return compact(SCENE, [3, 4], progress=False)


@pytest.fixture(scope="module")
def sweep(packed, tmp_path_factory):
    """The two packings sheared in one batch at mu_r = (0, 0.3), and again without a rolling
    part (every mu_r 0): (run folder, result, result without)."""
    out = tmp_path_factory.mktemp("rolling")
    rolled = shear(SCENE, dataclasses.replace(packed, rolling_friction=MU_R), out=out,
                   progress=False, trajectory=0.01)
    plain = shear(SCENE, packed, progress=False)
    return out, rolled, plain


def test_zero_rolling_friction_in_a_rolling_batch_is_the_law_without_it(sweep):
    """The assembly at mu_r = 0 of a batch that compiles the rolling part moves as it does
    without the part, bit for bit (its moments are exact zeros, which add nothing); the one
    at mu_r = 0.3 does not."""
    _, rolled, plain = sweep
    key = (0, 0.01)
    np.testing.assert_array_equal(rolled.snapshots[key]["positions"],
                                  plain.snapshots[key]["positions"])
    assert np.all(rolled.snapshots[key]["rolling_moment"] == 0)
    assert "rolling_moment" not in plain.snapshots[key]
    assert not np.array_equal(rolled.snapshots[(1, 0.01)]["positions"],
                              plain.snapshots[(1, 0.01)]["positions"])
    assert plain.assemblies.state.rolling_history is None  # no part, no history held


def test_every_rolling_moment_is_within_its_cap(sweep):
    """The snapshot's per-contact rolling moment (written beside the forces) satisfies
    |M| <= mu_r R* f_n on every contact (to 1e-12 relative: the cap is applied in floating
    point), some contacts sit at the cap (rolling is mobilised), and the meta records mu_r."""
    out, rolled, _ = sweep
    with np.load(out / runs.SNAPSHOTS / runs.snapshot_name(1, 0.01)) as z:
        snap = {k: z[k] for k in z.files}
    r = snap["radii"]
    i, j = snap["contacts"].T
    r_star = r[i] * r[j] / (r[i] + r[j])
    cap = MU_R[1] * r_star * snap["normal_force"]
    moment = snap["rolling_moment"]
    assert moment.shape == snap["normal_force"].shape
    assert np.all(np.abs(moment) <= cap * (1 + 1e-12))
    assert np.sum(np.abs(moment) >= cap * (1 - 1e-9)) >= 1
    assert '"rolling_friction": 0.3' in str(snap["meta"])
    # the run's trajectory (gsd) carries the moments too, as the snapshot holds them
    from granjax import trajectory

    frame = trajectory.frame_snapshot(out / trajectory.FOLDER / "a001.gsd", -1)
    np.testing.assert_array_equal(frame["rolling_moment"], moment)


def test_a_rolling_run_resumes_bit_for_bit(packed, sweep, tmp_path):
    """Interrupted after 30 steps and resumed from its checkpoint (which holds the rolling
    springs and the per-assembly mu_r), the run lands on the uninterrupted run's snapshot."""
    _, rolled, _ = sweep
    asm = dataclasses.replace(packed, rolling_friction=MU_R)
    shear(SCENE, asm, out=tmp_path, progress=False, stop_after_steps=30)
    assert "state.rolling_history" in runs.load_checkpoint(tmp_path / runs.CHECKPOINT)
    shear(SCENE, None, out=tmp_path, resume=True, progress=False)
    with np.load(tmp_path / runs.SNAPSHOTS / runs.snapshot_name(1, 0.01)) as z:
        for k in ("positions", "normal_force", "rolling_moment"):
            np.testing.assert_array_equal(z[k], rolled.snapshots[(1, 0.01)][k])


def test_the_time_step_bound_counts_the_rolling_spring():
    """With a rolling part the rotational stiffness of a contact is r^2 kt + R*^2 k_r; the
    bound takes the smallest disk touching the largest (R* / r = 0.75 / 1.25 in the paper's
    mixture), and a stiff rolling spring makes the default step unstable: refused."""
    s = Scene(rolling_friction=0.1, rolling_stiffness_ratio=4.0)
    lever = 0.75 / 1.25
    assert s.stability_limit() == pytest.approx(
        2 / math.sqrt(12) / math.sqrt(1 + 4.0 * lever**2), rel=1e-12)
    assert Scene().stability_limit() == pytest.approx(2 / math.sqrt(12), rel=1e-12)
    stiff = Scene(rolling_friction=0.1, rolling_stiffness_ratio=100.0).with_disks(20)
    b = 1
    with pytest.raises(DEMError, match="rolling k_r/kn = 100"):
        driver.make_params(stiff, friction=np.full(b, 0.5), normal_stiffness=np.ones(b),
                           stiffness_ratio=np.ones(b), stage="shear")
    # the same spring with every mu_r = 0 compiles no rolling part: no bound from it
    driver.make_params(stiff, friction=np.full(b, 0.5), normal_stiffness=np.ones(b),
                       stiffness_ratio=np.ones(b), stage="shear", rolling_friction=[0.0])


@pytest.mark.parametrize("kw, name", [({"rolling_friction": -0.1}, "rolling_friction"),
                                      ({"rolling_stiffness_ratio": 0.0},
                                       "rolling_stiffness_ratio"),
                                      ({"rolling_damping": -1.0}, "rolling_damping"),
                                      ({"rolling_friction": float("nan")}, "rolling_friction")])
def test_bad_rolling_fields(kw, name):
    with pytest.raises(ValueError, match=name):
        Scene(**kw)


def test_scene_json_without_rolling_unchanged_and_with_it_round_trips():
    assert "rolling" not in Scene().to_json()
    s = Scene(rolling_friction=0.2, rolling_damping=0.3)
    assert Scene.from_json(s.to_json()) == s


def test_law_constants_per_assembly_in_one_batch(x64):
    """The Hertz modulus, Poisson's ratio and the rolling stiffness may differ per assembly:
    each assembly's law constants are its own ((4/3) E* and 8 G* from its E and nu, k_r
    kn), each time step is checked against its own bound (the stiff one is refused, named),
    and a bad value is refused by the Scene's check, naming the field."""
    from granjax.dem.assemblies import Assemblies

    scene = Scene(law="hertz", modulus=200.0, tangential_law="mindlin",
                  rolling_friction=0.1).with_disks(20)
    b = 3
    one = dict(friction=np.full(b, 0.5), normal_stiffness=np.ones(b),
               stiffness_ratio=np.ones(b), stage="shear")
    params = driver.make_params(scene, **one, modulus=[200.0, 220.0, 200.0],
                                poisson_ratio=[0.3, 0.3, 0.1], rolling_stiffness=[1, 1, 2])
    law = params.law
    for a, (e, nu) in enumerate([(200.0, 0.3), (220.0, 0.3), (200.0, 0.1)]):
        own = dataclasses.replace(scene, modulus=e, poisson_ratio=nu)
        assert float(law.hertz[a]) == pytest.approx(own.hertz_prefactor(), rel=1e-15)
        assert float(law.mindlin[a]) == pytest.approx(own.mindlin_prefactor(), rel=1e-15)
    np.testing.assert_array_equal(np.asarray(law.rolling_stiffness), [1.0, 1.0, 2.0])
    with pytest.raises(DEMError, match="assembly 1, step 0: .*stability limit"):
        driver.make_params(scene, **one, modulus=[200.0, 2e5, 200.0])
    with pytest.raises(ValueError, match="Scene: poisson_ratio = 0.5"):
        driver.make_params(scene, **one, poisson_ratio=[0.3, 0.5, 0.3])
    with pytest.raises(ValueError, match="modulus: per-assembly values"):
        driver.make_params(Scene().with_disks(20), **one, modulus=[200.0] * 3)
    packed = compact(scene, [0], progress=False)
    asm = dataclasses.replace(packed.select([0, 0]), modulus=np.array([200.0, 220.0]))
    assert isinstance(asm, Assemblies) and asm.loading()["modulus"].tolist() == [200.0, 220.0]
    res = shear(dataclasses.replace(scene, strain=0.001, snapshot_strains=(0.001,)), asm,
                progress=False)
    m = [res.snapshots[(a, 0.001)]["meta"]["modulus"] for a in range(2)]
    assert m == [200.0, 220.0]
    assert not np.array_equal(res.snapshots[(0, 0.001)]["normal_force"],
                              res.snapshots[(1, 0.001)]["normal_force"])
