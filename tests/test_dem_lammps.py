"""granjax against LAMMPS from one LAMMPS-compacted state (issue 3, cross-check).

The files in tests/data/lammps_xcheck were made by ``experiments/dem_crosscheck.py`` (see its
README): the peer's frictionless compaction of the paper's scene (676 disks, seed 1, p = 2e-4
kn), put at rest, then sheared by LAMMPS (gran/hooke/history with granjax's damping ratio per
type pair, limit_damping, fix nve/sphere disc, dt = 0.05 t_c) in an isochoric biaxial cell that
granjax's "biaxial" control with servo gain 0 reproduces step for step. Here granjax starts
from the same state and the two are compared: the stress every 100 steps and, at the last step,
every disk (position, force, torque) and every contact between owned atoms (what LAMMPS's
``compute pair/local`` reports, evaluated on granjax's state).

Tolerances come from round-off growth, measured by the script on the same runs (max over the
steps, in units of p0 for the stress and of the mean normal force <fn> for forces):

============================  ==========  ===========  ===================================
case (2000 steps)             granjax-    granjax vs   granjax vs granjax with the cell's
                              LAMMPS      LAMMPS       origin moved by L/4 (same physics,
                                          1 vs 2 ranks every step's drift rounds differently)
============================  ==========  ===========  ===================================
mu 0, inc 1e-5: stress        6.2e-11     5.2e-12      1.7e-11
mu 0, inc 1e-5: contact fn    2.3e-8      --           7.9e-9
mu 0.5, inc 1e-6: stress      1.9e-10     1.4e-11      5.8e-11
mu 0.5, inc 1e-6: contacts    1.9e-8      --           8.2e-9
============================  ==========  ===========  ===================================

The packing is chaotic: a difference in the last bit grows by about 1e4 over these 2000 steps
whichever code or summation order makes it, so the two codes cannot agree better than the
round-off references above, and do agree within a few times of them. The bounds below are ten
times the measured granjax-LAMMPS maximum: above any re-rounding of granjax (another CPU,
another XLA) over this horizon, and still 1e4 or more below the physical scales (the stress
changes by about p0 over the run; contact forces by about <fn>).

At mu 0.5 and the larger increment 1e-5 the two codes do not agree to round-off: the
difference grows to 1e-7 p0 by step 2000 while the round-off references stay at 1e-10. That is
a real difference of the tangential springs: LAMMPS's gran/hooke/history projects the stored
spring vector onto the new tangent plane every step (its length shrinks by cos(dtheta)),
granjax keeps the spring as a signed length along the tangent, so it turns with the contact
(``granjax.dem.contact``). The difference is of second order in the contact's rotation per step,
dtheta ~ increment, so it is 1e2-1e3 smaller at the paper's increment 1e-6 (the case above);
the script shows its signature (LAMMPS's springs come out shorter on 60-70 % of the sticking
contacts, granjax against itself on 50 %). :func:`test_spring_rotation_difference` pins it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from granjax import lammps
from granjax.dem import Scene, driver
from granjax.dem import lammps as glmp
from granjax.lammps import read_dump

DATA = Path(__file__).parent / "data" / "lammps_xcheck"
CHUNK = 100  # steps per compiled chunk; the stress is compared every CHUNK steps


@pytest.fixture(scope="module")
def start():
    return glmp.read_state(DATA / "start.dump.gz")


def _case(name):
    info = json.loads((DATA / name / "run.json").read_text())
    return info["lammps_vars"]


def _scene(start, v):
    """The case's scene: the linear law, or (``modulus`` among the variables) LAMMPS's
    ``hertz/material E e nu ... damping tsuji`` with ``linear_history kt 0 mu`` (or ``mindlin
    NULL 0 mu``, and ``rolling sds k_r 0 mu_r``): granjax's Hertz law with zeta_n = alpha(e) /
    (2 sqrt(1.5)), no tangential or rolling dashpot, the tangential torque's lever arm to the
    contact point (``pair_style granular``'s)."""
    law = {} if "modulus" not in v else glmp.granular_law(
        v["modulus"], v["nu"], v["restitution"],
        "mindlin" if v.get("tangential") == "mindlin" else "linear", v.get("muroll", 0.0),
        v.get("kroll", 1.0))
    base = Scene(dt_ratio=0.05, increment=v["inc"], servo_gain=0.0, friction=v["mu"],
                 affine_contact_velocity=False, **law)
    return glmp.scene_for(start, base)


_LISTS = {}  # one neighbor-list allocation for the three runs: one compiled chunk


def _run(start, v, steps):
    """granjax from the start state: (steps, stress (R, 2, 2)), final host state, params."""
    scene = _scene(start, v)
    assert scene.dt() == v["dt"]  # the very double LAMMPS used
    asm = glmp.assemblies_from_lammps(scene, start, force_box=(v["lx1"], v["ly1"]),
                                      neighbors=_LISTS.get("start"))
    _LISTS.setdefault("start", asm.state.neighbors)
    prm = driver.make_params(scene, friction=asm.friction, normal_stiffness=asm.normal_stiffness,
                             stiffness_ratio=asm.stiffness_ratio, stage="shear")
    eng = driver.engine_for(scene, "biaxial", chunk_length=CHUNK,
                            rolling=scene.rolling_friction > 0)
    st, rec = asm.state, []
    for k in range(CHUNK, steps + 1, CHUNK):
        st = driver.advance(eng, st, prm, CHUNK, stage="crosscheck")
        rec.append((k, np.asarray(st.stress[0])))
    final = {f: np.asarray(getattr(st, f)[0]) for f in
             ("position", "velocity", "spin", "force", "torque", "box", "history",
              "normal_force", "rolling_history")
             if getattr(st, f) is not None}
    final["pairs"] = np.asarray(st.neighbors.idx[0]).T
    return scene, rec, final, prm


def _stress_error(rec, name, p0):
    rows = {int(r[0]): r[1:] for r in np.loadtxt(DATA / name / "stress.txt.gz", ndmin=2)}
    err = []
    for k, s in rec:
        pxx, pyy, pxy = rows[k][:3]  # LAMMPS Pxy = sum l_x f_y / A = granjax's stress[1, 0]
        err.append(max(abs(s[0, 0] - pxx), abs(s[1, 1] - pyy), abs(s[1, 0] - pxy)) / p0)
    return np.array(err)


def _compare_last_step(start, scene, v, final, prm, name, steps):
    lmp = glmp.read_states(DATA / name / "atoms.dump.gz", ids=start.ids)[0]
    assert lmp.timestep == steps
    fn = final["normal_force"]
    mean_fn = fn[fn > 0].mean()
    ds = final["position"] - lmp.position
    ds -= np.round(ds)
    # contacts as LAMMPS's pair/local reports them: output after fix deform's remap (next box)
    lx = v["lx0"] * (1.0 - (steps + 1) * v["inc"])
    out_box = np.array([lx, v["ly0"] * v["lx0"] / lx])
    n = scene.n_disks
    pairs = final["pairs"]
    valid = (pairs[:, 0] < n) & (pairs[:, 1] < n)
    mine = glmp.pair_local_forces(
        final["position"], final["box"], out_box, final["velocity"], final["spin"],
        np.asarray(prm.radius[0]), np.asarray(prm.mass[0]), pairs[valid],
        final["history"][valid], normal_stiffness=v["kn"], tangential_stiffness=v["kt"],
        friction=v["mu"], damping=glmp.matched_damping(scene),
        hertz=None if scene.law != "hertz" else (scene.hertz_prefactor() * v["kn"],
                                                 glmp.tsuji_alpha(v["restitution"])))
    theirs = glmp.read_pair_local(DATA / name / "pairs.dump.gz", start.ids, steps,
                                  columns=glmp.PEER_PAIR_COLUMNS)
    # pair/local mixes two boxes for pairs with a periodic image (ghost atoms are not remapped
    # until the next step): compare pairs whose direct vector in LAMMPS's positions is the
    # minimum image, i.e. between owned atoms (about 90 % of the contacts)
    x = read_dump(DATA / name / "atoms.dump.gz")[steps]
    col = {c: k for k, c in enumerate(x.columns)}
    where = {int(a): k for k, a in enumerate(x.data[:, col["id"]].astype(int))}
    xy = x.data[[where[int(a)] for a in start.ids]][:, [col["x"], col["y"]]]
    lbox = x.bounds[:2, 1] - x.bounds[:2, 0]

    def inside(pl):
        d = np.abs(xy[pl.pairs[:, 1]] - xy[pl.pairs[:, 0]])
        keep = np.all(d < 0.5 * lbox, axis=1)
        return {tuple(p): (a, b) for p, a, b in zip(pl.pairs[keep].tolist(), pl.normal[keep],
                                                   pl.shear[keep], strict=True)}

    a, b = inside(mine), inside(theirs)
    common = a.keys() & b.keys()
    # the same contacts (measured: identical sets; a contact could only flip if its overlap
    # were within round-off of zero, so allow one or two)
    assert len(a.keys() ^ b.keys()) <= 2 and len(common) > 900
    dn = max(np.abs(a[p][0] - b[p][0]).max() for p in common) / mean_fn
    dsh = max(np.abs(a[p][1] - b[p][1]).max() for p in common) / mean_fn
    return {
        "position": np.abs(ds * final["box"]).max(),
        "force": np.abs(final["force"] - lmp.force).max() / mean_fn,
        "torque": np.abs(final["torque"] - lmp.torque).max() / (0.5 * mean_fn),
        "contact_normal": dn, "contact_shear": dsh,
    }


def test_read_state_maps_lammps_to_granjax(start):
    assert start.ids.size == 676 and np.unique(start.ids).size == 676
    # granjax's order: the 468 small disks (by id), then the 208 large
    assert np.all(start.radius[:468] == 0.5) and np.all(start.radius[468:] == 0.75)
    assert np.all(np.diff(start.ids[:468]) > 0) and np.all(np.diff(start.ids[468:]) > 0)
    assert np.all((start.position >= 0) & (start.position < 1))
    assert np.all(start.velocity == 0) and np.all(start.spin == 0)  # put at rest
    scene = glmp.scene_for(start)
    assert (scene.n_small, scene.n_large, scene.d_small, scene.d_large) == (468, 208, 1.0, 1.5)
    # one damping ratio for every pair = one gamma per type pair: m_eff gamma = 2 zeta sqrt(m kn)
    for (i, j), (gn, gt) in glmp.matched_damping(scene).items():
        m = {1: np.pi / 4, 2: 9 * np.pi / 16}
        m_eff = m[i] * m[j] / (m[i] + m[j])
        np.testing.assert_allclose(m_eff * gn, 2 * 0.37 * np.sqrt(m_eff), rtol=1e-15)
        np.testing.assert_allclose(gt, 0.5 * gn, rtol=1e-15)
    with pytest.raises(ValueError, match="scene_for"):
        glmp.assemblies_from_lammps(Scene(n_small=10, n_large=10), start)


def _shear_against_lammps(start, name: str, steps: int):
    """(stress error per record, last-step differences, final state) of the LAMMPS case
    ``name`` rerun here for ``steps`` steps."""
    v = _case(name)
    scene, rec, final, prm = _run(start, v, steps)
    err = _stress_error(rec, name, scene.pressure)
    return err, _compare_last_step(start, scene, v, final, prm, name, steps), final


def test_frictionless_shear_agrees_with_lammps_to_round_off(start):
    err, d, _ = _shear_against_lammps(start, "mu0_inc1e-05", 2000)
    assert err.max() < 1e-9, err  # measured 6.2e-11 (round-off references 5e-12 .. 2e-11)
    assert d["position"] < 1e-9  # in d_small; measured 2.9e-11
    assert d["force"] < 1e-7 and d["contact_normal"] < 1e-7, d  # measured 9.5e-9, 8.9e-9
    assert d["contact_shear"] == 0 and d["torque"] == 0  # mu = 0: no tangential force at all


def test_frictional_shear_agrees_with_lammps_to_round_off(start):
    err, d, final = _shear_against_lammps(start, "mu0.5_inc1e-06", 2000)
    assert err.max() < 2e-9, err  # measured 1.9e-10 (round-off references 1.4e-11 .. 5.8e-11)
    assert d["position"] < 1e-8  # measured 1.4e-10
    for key in ("force", "torque", "contact_normal", "contact_shear"):
        assert d[key] < 2e-7, d  # measured 8.6e-9, 6.7e-9, 1.6e-8, 9.1e-9
    assert np.any(final["history"] != 0)  # the springs were loaded


def test_hertz_frictionless_shear_agrees_with_lammps_to_round_off(start):
    """The Hertz law (E = 200 kn / d_small, nu = 0.3, LAMMPS tsuji damping of e = 0.3: zeta_n =
    0.2310) against LAMMPS's ``pair_style granular hertz/material ... damping tsuji
    limit_damping`` (``xcheck_hertz.in``), frictionless, inc 1e-5, 2000 steps. Measured by the
    script (max over every 10th step): stress 7.6e-10 p0 (round-off references: LAMMPS 1 vs 2
    ranks 1.3e-10, granjax +1 ulp 1.1e-10, +origin shift 2.7e-10); at step 2000 position
    6.8e-11 d, disk force 7.2e-8 <fn> (LAMMPS 2 ranks 6.8e-8), contact fn 6.8e-8 (granjax
    +shift 1.2e-7), the same 1130 contacts."""
    name = "hertz_E200_nu0.3_e0.3_mu0_inc1e-05"
    v = _case(name)
    assert v["mu"] == 0 and v["modulus"] == 200.0
    err, d, _ = _shear_against_lammps(start, name, 2000)
    assert err.max() < 1e-8, err  # about ten times the measured maxima
    assert d["position"] < 1e-9, d
    assert d["force"] < 1e-6 and d["contact_normal"] < 1e-6, d
    assert d["contact_shear"] == 0 and d["torque"] == 0  # mu = 0


def test_hertz_mindlin_rolling_shear_agrees_with_lammps_to_round_off(start):
    """Every built-in part at once, with friction: the Hertz law, Mindlin's tangential spring
    (``tangential mindlin NULL 0 0.5``: kt = 8 G* a) and rolling resistance (``rolling sds 1 0
    0.1``), against LAMMPS's ``pair_style granular``, inc 1e-6, 2000 steps, LAMMPS's only dump
    at step 2000 (``compute pair/local`` with a frictional granular style perturbs the run it
    reports, results/dem_crosscheck/README.md). Measured by the script (max over every 10th
    step): stress 1.5e-10 p0 (round-off references: LAMMPS 1 vs 2 ranks 3.9e-11, granjax +1
    ulp 2.6e-11, +origin shift 5.5e-11); at step 2000 position 2.9e-11 d (granjax +shift
    6.9e-12), disk force 3.4e-9 <fn> (2.1e-9), torque 2.8e-9 <fn> r (1.8e-9).
    The rolling part moves the end state by far more (s11 at step 2000: 10.02 p0 with it, 9.06
    without), so the agreement is the law's."""
    name = "hertz_E200_nu0.3_e0.3_mindlin_roll0.1_mu0.5_inc1e-06"
    v = _case(name)
    assert v["tangential"] == "mindlin" and v["muroll"] == 0.1 and v["mu"] == 0.5
    scene, rec, final, _ = _run(start, v, 2000)
    assert scene.tangential_law == "mindlin" and scene.rolling_friction == 0.1
    err = _stress_error(rec, name, scene.pressure)
    assert err.max() < 2e-9, err  # about ten times the measured maximum
    lmp = glmp.read_states(DATA / name / "atoms.dump.gz", ids=start.ids)[0]
    assert lmp.timestep == 2000
    fn = final["normal_force"]
    mean_fn = fn[fn > 0].mean()
    ds = final["position"] - lmp.position
    ds -= np.round(ds)
    assert np.abs(ds * final["box"]).max() < 1e-9
    assert np.abs(final["force"] - lmp.force).max() / mean_fn < 1e-7
    assert np.abs(final["torque"] - lmp.torque).max() / (0.5 * mean_fn) < 1e-7
    assert np.any(final["rolling_history"] != 0)  # the rolling springs were loaded


def test_tsuji_damping_ratio():
    """LAMMPS's alpha(e) polynomial and the ratio that makes granjax's Hertz dashpot its own:
    alpha sqrt(m K delta^(1/2)) = 2 zeta sqrt(m 3/2 K) delta^(1/4)."""
    assert glmp.tsuji_alpha(1.0) == pytest.approx(1.2728 - 4.2783 + 11.087 - 22.348 + 27.467
                                                  - 18.022 + 4.8218, abs=1e-12)
    np.testing.assert_allclose(glmp.tsuji_alpha(0.3), 0.5659483322, rtol=1e-10)
    zeta = glmp.tsuji_damping_ratio(0.3)
    np.testing.assert_allclose(2 * zeta * np.sqrt(1.5), glmp.tsuji_alpha(0.3), rtol=1e-15)


def test_spring_rotation_difference(start):
    """mu 0.5 at increment 1e-5: identical to round-off over the first steps, then LAMMPS's
    spring projection (second order in the rotation per step) shows. Measured: 1.7e-12 p0 at
    step 10 (round-off), 3.8e-10 at 100, 7.8e-9 at 500 (round-off references below 2e-12):
    the bound at 500 steps is this model difference, not round-off."""
    name = "mu0.5_inc1e-05"
    v = _case(name)
    scene, rec, _, _ = _run(start, v, 500)
    err = _stress_error(rec, name, scene.pressure)
    assert err.max() < 1e-7, err


def _lammps_state(scene, seed):
    """A state of ``scene``'s disks (those of ``seed``) in granjax's order, LAMMPS ids
    interleaved over the sizes (increasing within a size, as read_states orders them)."""
    from granjax.dem.lammps import LammpsState

    rng = np.random.default_rng(seed)
    radius = scene.radii(seed)
    ids = rng.permutation(radius.size) + 1
    order = np.lexsort((ids, radius))
    n = radius.size
    return LammpsState(ids=ids[order], radius=radius[order], box=np.array([7.3, 6.1]),
                       position=rng.random((n, 2)), velocity=rng.normal(size=(n, 2)),
                       spin=rng.normal(size=n), force=np.full((n, 2), np.nan),
                       torque=np.full(n, np.nan), timestep=0)


@pytest.mark.parametrize("kind", ["tri", "uniform"])
def test_data_file_round_trip_of_any_sizes(kind, tmp_path):
    """A tri-disperse state and one of a continuous distribution (20 distinct sizes)
    through a LAMMPS data file and back: the same ids, radii, box, velocities and spins bit
    for bit (17 digits), positions to the rounding of x = s L then x / L (<= 2 ulp of 1);
    a type per size up to MAX_SIZE_TYPES; scene_for gives the discrete distribution of the
    disks, whose radii are the state's."""
    from granjax.lammps import read_data_file

    scene = {"tri": Scene(diameters=(1.0, 1.25, 1.5), fractions=(0.5, 0.3, 0.2), disks=20),
             "uniform": Scene(diameters=(0.8, 1.5), size_distribution="uniform",
                              disks=20)}[kind]
    state = _lammps_state(scene, 7)
    path = lammps.write_state_data_file(tmp_path / "state.data", state)
    back = lammps.read_state_data_file(path)
    for field in ("ids", "radius", "box", "velocity", "spin"):
        np.testing.assert_array_equal(getattr(back, field), getattr(state, field))
    np.testing.assert_allclose(back.position, state.position, rtol=0, atol=5e-16)
    raw = read_data_file(path)
    sizes = np.unique(state.radius)
    expected = np.searchsorted(sizes, raw.diameters / 2) + 1 if kind == "tri" else 1
    np.testing.assert_array_equal(raw.types, expected)
    found = glmp.scene_for(back)
    assert (found.size_distribution, found.n_disks) == ("discrete", 20)
    np.testing.assert_array_equal(found.radii(), state.radius)
    if kind == "tri":
        assert glmp.scene_for(back, scene) == scene
        gamma = glmp.matched_damping(scene)
        assert sorted(gamma) == [(1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3)]
        m1, m3 = np.pi / 4, np.pi * 1.5**2 / 4  # density 1
        m_eff = m1 * m3 / (m1 + m3)
        np.testing.assert_allclose(m_eff * gamma[(1, 3)][0], 2 * 0.37 * np.sqrt(m_eff),
                                   rtol=1e-15)
    else:
        with pytest.raises(ValueError, match="^matched_damping: scene.size_distribution"):
            glmp.matched_damping(scene)


def test_read_data_file_of_lammps_write_data(tmp_path):
    """The layout of LAMMPS's own ``write_data``: a box origin off zero, image flags, a
    section the reader skips, velocities in another order than the atoms."""
    text = """LAMMPS data file via write_data, timestep = 100

3 atoms
2 atom types

-1.0 3.0 xlo xhi
0.5 2.5 ylo yhi
-0.5 0.5 zlo zhi

Pair Coeffs # gran/hooke/history

1
2

Atoms # sphere

3 2 1.5 1.0 2.0 1.5 0.0 0 1 0
1 1 1.0 1.0 -0.5 1.0 0.0 -1 0 0
2 1 1.0 1.0 1.0 2.0 0.0 0 0 0

Velocities

2 0.2 0.0 0.0 0.0 0.0 0.5
1 0.1 0.0 0.0 0.0 0.0 0.25
3 0.3 0.0 0.0 0.0 0.0 0.75
"""
    path = tmp_path / "lammps.data"
    path.write_text(text)
    state = lammps.read_state_data_file(path)
    np.testing.assert_array_equal(state.ids, [1, 2, 3])  # small first, by id
    np.testing.assert_array_equal(state.radius, [0.5, 0.5, 0.75])
    np.testing.assert_array_equal(state.box, [4.0, 2.0])
    np.testing.assert_array_equal(state.position, [[0.125, 0.25], [0.5, 0.75], [0.75, 0.5]])
    np.testing.assert_array_equal(state.velocity[:, 0], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(state.spin, [0.25, 0.5, 0.75])
    path.write_text(text.replace("Atoms # sphere", "Atoms # atomic"))
    with pytest.raises(ValueError, match="only atom_style sphere"):
        lammps.read_state_data_file(path)
    path.write_text(text.replace("3 atoms", "4 atoms"))
    with pytest.raises(ValueError, match="header says 4 atoms"):
        lammps.read_state_data_file(path)
