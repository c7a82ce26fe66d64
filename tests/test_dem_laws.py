"""Contact laws a scene chooses: the Hertz normal law, damping by restitution, the time step's
bound from the law; each against an analytic reference."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granjax.dem import DEMError, Scene, contact, driver

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

#: a Hertz modulus (kn / d_small) whose contact at the paper's p0 = 2e-4 kn overlaps about as
#: much as the linear law's: (2/3) E* delta^(3/2) = 2e-4 at delta = 2e-4 gives E* ~ 106
MODULUS = 200.0


def _pair_system(scene, speed, damping=None):
    """Two equal disks 0.01 apart approaching head on at relative speed ``speed``."""
    # fractional coordinates of a 10 x 10 cell: centres 1.01 apart, diameter 1, a gap of 0.01
    pos = np.array([[[0.40, 0.5], [0.40 + 0.101, 0.5]]])
    vel = np.array([[[0.5 * speed, 0.0], [-0.5 * speed, 0.0]]])
    b = 1
    params = driver.make_params(
        scene, friction=np.zeros(b), normal_stiffness=np.ones(b),
        stiffness_ratio=np.ones(b), stage="shear",
        damping=None if damping is None else np.full(b, damping))
    eng = driver.engine_for(scene, "fixed", chunk_length=64)
    state = driver.init_batch(eng, pos, vel, np.zeros((1, 2)), np.array([[10.0, 10.0]]),
                              params)
    return eng, state, params


def _collide(scene, speed, damping=None):
    """(exit relative speed / impact speed, steps in contact, largest overlap) of one
    head-on collision of two equal disks."""
    eng, state, params = _pair_system(scene, speed, damping)
    step = jax.jit(eng.simulator.step)
    touching, steps, worst = False, 0, 0.0
    for _ in range(20_000):
        state = step(state, params)
        assert int(state.error[0]) == 0, "the engine flagged an error"
        now = bool(state.contacts[0] > 0)
        steps += now
        worst = max(worst, float(state.max_overlap[0]))
        if touching and not now:
            break
        touching |= now
    assert touching and not now, "the disks did not separate"
    v = np.asarray(state.velocity[0])
    return (v[1, 0] - v[0, 0]) / speed, steps, worst


@pytest.fixture(scope="module")
def x64():
    jax.config.update("jax_enable_x64", True)


def test_restitution_table_is_the_clamped_oscillator():
    """The linear law's table against the closed form of the damped oscillator whose force
    k x + c x' first vanishes at tan(w_d t) = -2 zeta w_d / (1 - 2 zeta^2): there the contact
    ends (the clamp) and e = -x'(t*) / v0. The table's RK4 at step 2e-3 stops at the first
    step past the end, so it agrees to O(step^2 x'') ~ 1e-7 (measured 1.3e-7)."""
    z = contact._ZETA_GRID
    m = (z > 0) & (z < 0.99)
    zz = z[m]
    wd = np.sqrt(1 - zz**2)
    theta = np.arctan2(2 * zz * wd, -(1 - 2 * zz**2))
    t = theta / wd
    e = -np.exp(-zz * t) * (np.cos(theta) - zz / wd * np.sin(theta))
    np.testing.assert_allclose(contact._restitution_table("linear")[m], e, atol=3e-7)
    # and the table inverts: damping_for_restitution(e(zeta)) = zeta
    np.testing.assert_allclose(contact.damping_for_restitution(e[::40], "linear"), zz[::40],
                               rtol=1e-5)
    # the clamp raises e above the textbook exp(-pi zeta / sqrt(1 - zeta^2)) at every zeta
    assert np.all(e > np.exp(-np.pi * zz / wd))


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.2, float("nan")])
def test_restitution_out_of_range(bad):
    with pytest.raises(ValueError, match=r"restitution = .* out of range \(allowed: 0 < e"):
        contact.damping_for_restitution(bad)
    with pytest.raises(ValueError, match="law = 'hooke'"):
        contact.damping_for_restitution(0.5, "hooke")


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_head_on_collision_gives_the_requested_restitution(x64, law):
    """A head-on collision of two disks under damping_for_restitution(e) gives e, within the
    integrator's error. Velocity Verlet resolves the contact's start and end to a step, at
    an arbitrary phase: e = 0.5 measured at dt 0.02, 0.01, 0.005, 0.0025 t_c misses by
    1.0e-3, 2.6e-4, 8.8e-4, 3.0e-4 (linear) and 7.0e-4, 1.1e-3, 8.1e-4, 3.7e-4 (Hertz), with
    no clean order; the bound 2e-3 at dt 0.01 t_c is about twice the largest. The textbook
    conversion zeta = -ln e / sqrt(pi^2 + ln^2 e), which ignores the clamp at f_n = 0, misses
    by more than ten times the bound: the test tells the two apart."""
    kw = {"modulus": MODULUS} if law == "hertz" else {}
    scene = Scene(n_small=2, n_large=0, law=law, dt_ratio=0.01, **kw)
    for e in (0.5, 0.9):
        zeta = float(contact.damping_for_restitution(e, law))
        got, _, _ = _collide(scene, 0.02, damping=zeta)
        assert abs(got - e) < 2e-3, (e, got)
    textbook = -math.log(0.5) / math.sqrt(math.pi**2 + math.log(0.5) ** 2)
    got, _, _ = _collide(scene, 0.02, damping=textbook)
    assert abs(got - 0.5) > 10 * 2e-3, got


def test_hertz_contact_duration_and_overlap_scale_with_speed(x64):
    """Undamped Hertz contact of two spheres of R* and m_eff at impact speed v: duration
    T = 3.2145 (m_eff^2 / (K^2 v))^(1/5) and largest overlap (5 m_eff v^2 / (4 K))^(2/5),
    K = (4/3) E* sqrt(R*) (Johnson, Contact Mechanics, 11.2), so T ~ v^(-1/5): at 32 times
    the speed the contact lasts half as long. Counted in steps at dt 0.005 t_c (T is
    155-310 steps), the duration is within 1 step plus 1 % of the formula; the overlap is
    sampled at steps, within 0.1 % of its peak (the overlap is flat there to second order)."""
    scene = Scene(n_small=2, n_large=0, law="hertz", modulus=MODULUS, damping_ratio=0.0,
                  dt_ratio=0.005)
    m_eff = 0.5 * math.pi * 0.25
    k = scene.hertz_prefactor() * math.sqrt(0.25)
    dt = scene.dt()
    steps = {}
    for v in (0.002, 0.064):
        e, n, worst = _collide(scene, v)
        t = 3.2145 * (m_eff**2 / (k**2 * v)) ** 0.2
        assert abs(n * dt - t) <= dt + 0.01 * t, (v, n * dt, t)
        assert worst * 0.5 == pytest.approx((1.25 * m_eff * v**2 / k) ** 0.4, rel=1e-3)
        assert e == pytest.approx(1.0, abs=1e-3)  # no damping: elastic to the step's error
        steps[v] = n
    assert steps[0.064] / steps[0.002] == pytest.approx(0.5, abs=0.01)


def test_hertz_force_overlap_law():
    """The Hertz normal force of a static pair is K delta^(3/2) with K = (4/3) E* sqrt(R*),
    the linear law's kn delta; their damping is clamped at 0 alike (exact arithmetic of one
    pair: float64 round-off)."""
    scene = Scene(law="hertz", modulus=MODULUS)
    hertz = scene.hertz_prefactor()
    law = contact.ContactLaw(*(jnp.asarray(x) for x in (0.5, 1.0, 1.0, 0.2, 0.1, hertz)))
    ri, rj = jnp.asarray(0.5), jnp.asarray(0.75)
    k = contact.hertz_stiffness(ri, rj, law)
    assert float(k) == pytest.approx(hertz * math.sqrt(0.5 * 0.75 / 1.25), rel=1e-15)
    c_n, c_t = contact.pair_damping(jnp.asarray(1.0), jnp.asarray(2.0), law, k)
    for delta in (1e-4, 1e-3, 1e-2):
        bx = jnp.asarray(1.25 - delta)
        res = contact.pair_law(bx, jnp.asarray(0.0), jnp.asarray(0.0), jnp.asarray(0.0),
                               0.0, 0.0, ri, rj, None, None, jnp.asarray(0.0),
                               jnp.asarray(True), law, jnp.asarray(0.0), damping=(c_n, c_t),
                               hertz_k=k)
        assert float(res.normal_force) == pytest.approx(float(k) * delta**1.5, rel=1e-10)
        # separating fast: the dashpot would pull; the force is 0, not negative
        fast = contact.normal_law(bx, jnp.asarray(0.0), jnp.asarray(10.0), jnp.asarray(0.0),
                                  ri, rj, jnp.asarray(True), law, c_n, k)
        assert float(fast.normal_force) == 0.0
    lin = contact.pair_law(jnp.asarray(1.25 - 1e-3), jnp.asarray(0.0), jnp.asarray(0.0),
                           jnp.asarray(0.0), 0.0, 0.0, ri, rj, jnp.asarray(1.0),
                           jnp.asarray(2.0), jnp.asarray(0.0), jnp.asarray(True), law,
                           jnp.asarray(0.0))
    assert float(lin.normal_force) == pytest.approx(1e-3, rel=1e-10)


def test_mindlin_tangential_stiffness():
    """Mindlin's tangential spring of a static pair at overlap delta: after one step of
    tangential sliding v_t dt from rest (no dashpot) f_t = -8 G* sqrt(R* delta) v_t dt, so
    k_t grows as delta^(1/2) and k_t / k_n = 2 (1 - nu) / (2 - nu) at every overlap (k_n the
    Hertz law's tangent stiffness 2 E* sqrt(R* delta)) (one pair's arithmetic: float64
    round-off)."""
    nu = 0.25
    scene = Scene(law="hertz", modulus=MODULUS, poisson_ratio=nu, tangential_law="mindlin")
    # mu = 100: no slip (the cap mu f_n is far above the one step's f_t)
    law = contact.ContactLaw(*(jnp.asarray(x) for x in (100.0, 1.0, 1.0, 0.0, 0.0,
                                                        scene.hertz_prefactor())),
                             mindlin=jnp.asarray(scene.mindlin_prefactor()))
    ri, rj = jnp.asarray(0.5), jnp.asarray(0.75)
    r_star = 0.5 * 0.75 / 1.25
    k = contact.hertz_stiffness(ri, rj, law)
    kt = contact.mindlin_stiffness(ri, rj, law)
    g_star = MODULUS / (4 * (2 - nu) * (1 + nu))
    assert float(kt) == pytest.approx(8 * g_star * math.sqrt(r_star), rel=1e-14)
    damping = contact.pair_damping(jnp.asarray(1.0), jnp.asarray(2.0), law, k, kt)
    v_t, dt = 1e-3, 0.1
    for delta in (1e-4, 1e-3, 1e-2):
        # the branch along x, the relative velocity along t = (0, 1): v_t = rate_y
        res = contact.pair_law(jnp.asarray(1.25 - delta), jnp.asarray(0.0), jnp.asarray(0.0),
                               jnp.asarray(v_t), 0.0, 0.0, ri, rj, None, None,
                               jnp.asarray(0.0), jnp.asarray(True), law, jnp.asarray(dt),
                               damping=damping, hertz_k=k, mindlin_k=kt)
        k_t = -float(res.tangential_force) / (v_t * dt)
        assert k_t == pytest.approx(8 * g_star * math.sqrt(r_star * delta), rel=1e-10)
        k_n = 1.5 * float(k) * math.sqrt(delta)
        assert k_t / k_n == pytest.approx(scene.mindlin_ratio(), rel=1e-10)
    assert scene.mindlin_ratio() == pytest.approx(2 * (1 - nu) / (2 - nu), rel=1e-15)


def test_mindlin_time_step_bound():
    """Mindlin's k_t at the overlap limit enters the bound in place of kt: below the normal
    stiffness for nu >= 0 (no change), above it for an auxetic nu = -0.5 (k_t / k_n = 1.2):
    the bound falls by sqrt(1.2)."""
    hertz = Scene(law="hertz", modulus=MODULUS)
    assert Scene(law="hertz", modulus=MODULUS, tangential_law="mindlin").stability_limit() == (
        hertz.stability_limit())
    auxetic = dict(law="hertz", modulus=MODULUS, poisson_ratio=-0.5)
    mindlin = Scene(tangential_law="mindlin", **auxetic)
    assert mindlin.stability_limit() == pytest.approx(
        Scene(**auxetic).stability_limit() / math.sqrt(1.2), rel=1e-12)


def test_hertz_time_step_bound_from_the_largest_overlap():
    """The Hertz law's stability bound uses its tangent stiffness 2 E* sqrt(R* delta) at the
    largest overlap a run reaches (the overlap limit of the two largest disks): a stiff
    modulus lowers the limit as its square root, and make_params refuses a dt above it."""
    soft = Scene(law="hertz", modulus=MODULUS)
    r1 = 0.75
    e_star = MODULUS / (2 * (1 - 0.3**2))
    peak = 2 * e_star * math.sqrt(0.5 * r1 * soft.overlap_limit * r1)
    assert soft.peak_normal_stiffness() == pytest.approx(peak, rel=1e-12)
    assert soft.stability_limit() == pytest.approx(2 / math.sqrt(12) / math.sqrt(peak))
    stiff = Scene(law="hertz", modulus=100 * MODULUS)
    assert stiff.stability_limit() == pytest.approx(soft.stability_limit() / 10)
    with pytest.raises(DEMError, match="stability limit"):
        driver.make_params(stiff, friction=np.ones(1), normal_stiffness=np.ones(1),
                           stiffness_ratio=np.ones(1), stage="shear")
    assert Scene().peak_normal_stiffness() == 1.0  # the linear law: kn


@pytest.mark.parametrize(("kw", "name"), [
    ({"law": "hooke"}, "law"), ({"law": "hertz"}, "modulus"),
    ({"law": "hertz", "modulus": -1.0}, "modulus"), ({"modulus": 5.0}, "modulus"),
    ({"law": "hertz", "modulus": 1.0, "poisson_ratio": 0.5}, "poisson_ratio"),
    ({"poisson_ratio": -1.0}, "poisson_ratio"), ({"tangential_law": "mindlin"},
                                                  "tangential_law"),
    ({"tangential_law": "cattaneo"}, "tangential_law")])
def test_bad_law_fields(kw, name):
    with pytest.raises(ValueError, match=f"Scene: {name} = .* out of range"):
        Scene(**kw)


def test_compaction_step_capped_by_the_law():
    hertz = Scene(law="hertz", modulus=MODULUS)
    assert hertz.compaction_time_step() == pytest.approx(0.9 * hertz.stability_limit())
    assert Scene().compaction_time_step() == Scene.compaction_dt_ratio


def test_linear_scene_json_unchanged_and_hertz_round_trip():
    assert "law" not in Scene().to_json()  # the paper's scene reads as before the laws
    s = Scene(law="hertz", modulus=MODULUS, poisson_ratio=0.2)
    assert Scene.from_json(s.to_json()) == s
    assert "tangential_law" not in s.to_json()  # the Hertz scene's JSON as before Mindlin
    m = Scene(law="hertz", modulus=MODULUS, tangential_law="mindlin")
    assert Scene.from_json(m.to_json()) == m


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_force_overlap_relation_of_a_compacted_packing(x64, law):
    """A packing compacted to p0 under either law and read back as a snapshot: its contact
    forces follow the law, fn ∝ delta (linear) and fn ∝ delta^(3/2) (Hertz). At rest the
    dashpots' share of fn is c_n v_n / fn, measured below 3e-3 for the median contact; it
    grows as delta^-(5/4) (Hertz) or delta^-1 (linear) for the weakest contacts, so the slope
    of log(fn / prefactor) against log delta is fitted over the contacts above a tenth of
    the median overlap (their share below ~5e-2) and is the exponent to 1e-2; the median of
    fn / (the law's force at delta) is 1 to 1e-2."""
    from granjax import dem, io
    from granjax.dem import recorders

    # the Hertz law's bound at the overlap limit is 0.113 t_c at this modulus: the compaction
    # takes 0.9 of it, not its default 0.2
    # the Hertz case shears with Mindlin's tangential law (Hertz-Mindlin)
    kw = {"modulus": MODULUS, "tangential_law": "mindlin"} if law == "hertz" else {}
    scene = Scene(law=law, increment=1e-5, **kw).with_disks(40)
    asm = dem.compact(scene, [0], progress=False)
    snaps = recorders.Snapshots((0.0, 2e-5))
    dem.run(dem.Biaxial(strain=2e-5, increment=1e-5), asm, [snaps, recorders.Progress(False)])
    snap = snaps.taken[(0, 0.0)]
    branch, _, _ = io.snapshot_forces(snap)
    pairs = np.asarray(snap["contacts"]).reshape(-1, 2)
    r = np.asarray(snap["radii"], np.float64)
    ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
    delta = ri + rj - np.hypot(branch[:, 0], branch[:, 1])
    fn = np.asarray(snap["normal_force"], np.float64).reshape(-1)
    keep = (delta > 0) & (fn > 0)
    assert keep.sum() >= 30
    if law == "hertz":
        pref, exponent = scene.hertz_prefactor() * np.sqrt(ri * rj / (ri + rj)), 1.5
    else:
        pref, exponent = np.ones_like(ri), 1.0
    fit = keep & (delta > 0.1 * np.median(delta[keep]))
    slope = np.polyfit(np.log(delta[fit]), np.log(fn[fit] / pref[fit]), 1)[0]
    assert slope == pytest.approx(exponent, abs=1e-2)
    ratio = fn[keep] / (pref[keep] * delta[keep] ** exponent)
    assert np.median(ratio) == pytest.approx(1.0, abs=1e-2)
    assert (snap["meta"]["law"] if law == "hertz" else "linear") == law
    if law == "hertz":
        # two steps sheared: Mindlin's springs loaded, within the Coulomb cap
        end = snaps.taken[(0, 2e-5)]
        assert end["meta"]["tangential_law"] == "mindlin"
        ft = np.asarray(end["tangential_force"], np.float64)
        fn_end = np.asarray(end["normal_force"], np.float64)
        assert np.all(np.abs(ft) <= 0.5 * fn_end * (1 + 1e-12))
        assert np.any(ft != 0)
