"""Any size distribution in the DEM: the Scene's size distribution form (discrete sizes with
number fractions, continuous distributions), the default scene unchanged, and tri-disperse and
continuous assemblies that compact and shear under the bidisperse scene's physics checks."""

import dataclasses
import json

import numpy as np
import pytest
from dem_support import assert_servo_holds

from granjax.dem import Scene, compact, driver, random_mixture, shear

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

# The fast settings of tests/test_dem_protocol.py (dense start, quicker servo, looser stopping
# test, increment 10x the paper's: I ~ 9e-3), 40 disks with d_max = 1.5 in both scenes, so
# that they share the cutoff and the compiled programs; 2000 steps of shearing.
FAST = dict(initial_packing_fraction=0.5, compaction_gain=3e-4, compaction_max_rate=1e-4,
            kinetic_tolerance=1e-9, pressure_tolerance=1e-2, compaction_max_steps=100_000,
            increment=1e-5, strain=0.02, snapshot_strains=(0.0, 0.01, 0.02))
TRI = Scene(diameters=(1.5, 1.0, 1.25), fractions=(0.2, 0.5, 0.3), disks=40, **FAST)
UNIFORM = Scene(diameters=(0.8, 1.5), size_distribution="uniform", disks=40, **FAST)
SEEDS = (5, 6)
FRICTION = (0.3, 0.6)


def test_default_scene_is_unchanged():
    """The paper's scene: the same radii, JSON and random mixtures as before the size
    distribution form (the positions are literals from the bidisperse-only code)."""
    scene = Scene()
    assert (scene.n_small, scene.n_large, scene.n_disks) == (468, 208, 676)
    np.testing.assert_array_equal(scene.radii(), np.r_[np.full(468, 0.5), np.full(208, 0.75)])
    keys = set(json.loads(scene.to_json()))
    assert keys.isdisjoint({"diameters", "fractions", "disks", "size_distribution",
                            "size_spread", "size_seed"})
    assert Scene.from_json(scene.to_json()) == scene
    old = json.loads(scene.to_json())  # a checkpoint's JSON from before: the same keys
    assert Scene.from_json(json.dumps(old)) == Scene()
    x, side = random_mixture(scene.with_disks(40), 7)
    assert side == 9.797607302790214
    assert x[0].tolist() == [0.3695363106022067, 0.003734242052075954]
    assert x[-1].tolist() == [0.01179402554250586, 0.19240214398531064]
    # the same mixture written as a size distribution: the same radii, bit for bit
    same = Scene(diameters=(1.0, 1.5), fractions=(468 / 676, 208 / 676))
    np.testing.assert_array_equal(same.radii(), scene.radii())
    assert (same.cutoff, same.min_mass, same.mean_diameter) == (
        scene.cutoff, scene.min_mass, pytest.approx(scene.mean_diameter, rel=1e-15))
    np.testing.assert_array_equal(random_mixture(same, 3)[0], random_mixture(scene, 3)[0])


def test_discrete_sizes():
    assert TRI.n_disks == 40
    d, f = TRI.size_classes()
    np.testing.assert_array_equal(d, [1.0, 1.25, 1.5])  # ascending, whatever the order given
    np.testing.assert_array_equal(f, [0.5, 0.3, 0.2])
    r = TRI.radii()
    assert np.all(np.diff(r) >= 0) and np.bincount(np.searchsorted([0.5, 0.625, 0.75], r)
                                                   ).tolist() == [20, 12, 8]
    assert (TRI.n_small, TRI.n_large, TRI.d_small, TRI.d_large, TRI.cutoff) == (
        20, 20, 1.0, 1.5, 1.5)
    assert TRI.mean_diameter == pytest.approx((20 + 12 * 1.25 + 8 * 1.5) / 40, rel=1e-15)
    # any count >= 1; largest remainders: 100 * (1/3, 1/3, 1/3) -> 34, 33, 33
    thirds = Scene(diameters=(1, 2, 3), fractions=(1 / 3, 1 / 3, 1 / 3), disks=100)
    np.testing.assert_array_equal(thirds.size_classes()[1], [0.34, 0.33, 0.33])
    mono = Scene(diameters=(1.2,), fractions=(1.0,), disks=10)
    np.testing.assert_array_equal(mono.radii(), np.full(10, 0.6))
    assert mono.cutoff == 1.2
    # the JSON round trip; the derived bidisperse fields follow diameters through replace
    assert Scene.from_json(TRI.to_json()) == TRI
    assert dataclasses.replace(TRI, friction=0.3).radii().tolist() == r.tolist()
    assert TRI.with_disks(80).size_classes()[1].tolist() == [0.5, 0.3, 0.2]


@pytest.mark.parametrize("kind", ["uniform", "lognormal"])
def test_continuous_sizes(kind):
    spread = 0.3 if kind == "lognormal" else 0.0
    scene = Scene(diameters=(0.7, 1.6), size_distribution=kind, size_spread=spread, disks=500)
    d = 2 * scene.radii()
    assert d.size == 500 and np.all(np.diff(d) >= 0) and 0.7 <= d[0] and d[-1] <= 1.6
    np.testing.assert_array_equal(d, 2 * scene.radii())  # one nominal sample per size_seed
    assert not np.array_equal(d, 2 * dataclasses.replace(scene, size_seed=1).radii())
    # per assembly: a sample per seed, the same seed the same sample; size_seed mixed in
    r5 = scene.radii(5)
    np.testing.assert_array_equal(r5, scene.radii(np.int64(5)))
    assert not np.array_equal(r5, scene.radii(6)) and not np.array_equal(r5, d / 2)
    assert not np.array_equal(r5, dataclasses.replace(scene, size_seed=1).radii(5))
    np.testing.assert_array_equal(scene.batch_radii([5, 6]), [r5, scene.radii(6)])
    with pytest.raises(ValueError, match=r"^Scene: seed = -1 is out of range"):
        scene.radii(-1)
    with pytest.raises(ValueError, match=r"^make_params: seeds = None is out of range"):
        driver.make_params(scene, friction=np.ones(2), normal_stiffness=np.ones(2),
                           stiffness_ratio=np.ones(2), stage="shear")
    # the sample follows the distribution: mean within 4 standard errors of the exact one
    if kind == "uniform":
        mean, sd = 1.15, 0.9 / np.sqrt(12)
    else:  # the truncated lognormal: its exact mean by quadrature
        x = np.linspace(0.7, 1.6, 20001)
        w = np.exp(-np.log(x / np.sqrt(0.7 * 1.6)) ** 2 / (2 * 0.3**2)) / x
        mean = np.sum(w * x) / np.sum(w)
        sd = np.sqrt(np.sum(w * x * x) / np.sum(w) - mean**2)
    assert abs(d.mean() - mean) < 4 * sd / np.sqrt(500)
    # the range bounds every sample: d_max the cutoff, d_min the time unit
    assert (scene.cutoff, scene.d_small, scene.d_large, scene.n_small) == (1.6, 0.7, 1.6, 0)
    assert scene.min_mass == pytest.approx(np.pi * 0.7**2 / 4, rel=1e-15)
    # the exact mean (closed form) against the trapezoid rule on 20001 points (error ~1e-9)
    x = np.linspace(0.7, 1.6, 20001)
    w = np.ones_like(x) if kind == "uniform" else np.exp(
        -np.log(x / np.sqrt(0.7 * 1.6)) ** 2 / (2 * 0.3**2)) / x
    assert scene.mean_diameter == pytest.approx(np.trapezoid(w * x, x) / np.trapezoid(w, x),
                                                rel=1e-8)
    sizes, f = scene.size_classes(bins=6)
    assert sizes.size == 6 and f.sum() == pytest.approx(1, rel=1e-15)
    assert np.sum(sizes * f) == pytest.approx(d.mean(), rel=1e-12)  # class means
    pooled, g = scene.size_classes(bins=6, seed=[5, 6])  # a batch's disks pooled
    assert np.sum(pooled * g) == pytest.approx(np.mean(2 * scene.batch_radii([5, 6])),
                                               rel=1e-12)
    assert Scene.from_json(scene.to_json()) == scene


@pytest.mark.parametrize("kwargs, name", [
    (dict(diameters=(1, 2), fractions=(0.5, 0.4)), "fractions"),         # sum != 1
    (dict(diameters=(1, 2), fractions=(0.5,)), "fractions"),             # one per diameter
    (dict(diameters=(1, 2)), "fractions"),                               # missing
    (dict(diameters=(1, 2), fractions=(1.2, -0.2)), "fractions"),        # each in (0, 1]
    (dict(diameters=(1, 2), fractions=(0.999, 0.001), disks=50), "fractions"),  # no disk
    (dict(diameters=(1, 0), fractions=(0.5, 0.5)), "diameters"),         # size <= 0
    (dict(diameters=(1, 1), fractions=(0.5, 0.5)), "diameters"),         # not distinct
    (dict(diameters=(), fractions=()), "diameters"),
    (dict(diameters=(1, 2), fractions=(0.5, 0.5), disks=1), "disks"),    # < 2 disks
    (dict(diameters=(2, 1), size_distribution="uniform"), "diameters"),  # d_min < d_max
    (dict(diameters=(1, 2, 3), size_distribution="uniform"), "diameters"),
    (dict(diameters=(1, 2), size_distribution="uniform", fractions=(0.5, 0.5)), "fractions"),
    (dict(diameters=(1, 2), size_distribution="lognormal"), "size_spread"),
    (dict(diameters=(1, 2), size_distribution="gamma"), "size_distribution"),
    (dict(disks=100), "disks"),                                          # bidisperse form
    (dict(fractions=(1.0,)), "fractions"),
])
def test_bad_sizes_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=rf"^Scene: {name} = .* \(allowed: "):
        Scene(**kwargs)
    with pytest.raises(ValueError, match="^Scene: bins = 0"):
        TRI.size_classes(bins=0)


@pytest.fixture(scope="module", params=["tri", "uniform"])
def run(request):
    scene = {"tri": TRI, "uniform": UNIFORM}[request.param]
    packed = compact(scene, SEEDS, friction=FRICTION, progress=False)
    return scene, packed, shear(scene, packed, progress=False)


def test_time_step_from_the_smallest_disk(run):
    scene, packed, _ = run
    params = driver.make_params(scene, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear",
                                seeds=packed.seeds)
    radius = packed.radii()
    assert np.all(2 * radius >= scene.d_small)  # the tri-disperse one's d_small, or d_min
    m_min = np.pi * scene.d_small**2 / 4  # density 1
    np.testing.assert_allclose(np.asarray(params.dt), scene.dt_ratio * np.sqrt(m_min),
                               rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(params.radius), radius)
    np.testing.assert_array_equal(radius, [scene.radii(s) for s in SEEDS])


def test_compaction_reaches_the_target_stress_at_rest(run):
    scene, packed, _ = run
    for row in packed.summary():
        assert abs(row["pressure_over_target"] - 1) < scene.pressure_tolerance
        assert 0.78 < row["packing_fraction"] < 0.9
        assert row["contacts_per_disk"] > 3.0  # frictionless, near isostatic (4 at jamming)
    ke = np.asarray(packed.state.kinetic) / scene.n_disks
    assert np.all(ke < scene.kinetic_tolerance * scene.normal_stiffness)


def test_shear_obeys_the_coulomb_cap_and_carries_the_radii(run):
    """|ft| <= mu fn on every contact of every snapshot and of the final state (round-off
    1e-12), some contacts sliding at the cap; the snapshots carry each assembly's radii
    (a continuous distribution: a sample per assembly)."""
    scene, _, res = run
    sliding = 0
    for (a, strain), snap in res.snapshots.items():
        np.testing.assert_array_equal(snap["radii"], scene.radii(SEEDS[a]))
        other = res.snapshots[(1 - a, strain)]["radii"]
        assert np.array_equal(snap["radii"], other) == (scene.size_distribution == "discrete")
        fn, ft = snap["normal_force"], np.abs(snap["tangential_force"])
        assert fn.size >= scene.n_disks // 2 and np.all(fn >= 0)
        assert np.all(ft <= FRICTION[a] * fn * (1 + 1e-12))
        if strain > 0:
            sliding += int(np.sum(ft >= FRICTION[a] * fn * (1 - 1e-12)))
    state = res.assemblies.state
    fn, ft = np.asarray(state.normal_force), np.abs(np.asarray(state.tangential_force))
    assert np.all(fn >= 0) and np.all(ft <= np.asarray(FRICTION)[:, None] * fn * (1 + 1e-12))
    assert sliding > 0
    assert not np.any(np.asarray(state.error))


def test_shear_conserves_momentum(run):
    """The assemblies start at rest and every contact force (spring and dashpot) is pairwise
    antisymmetric: sum m v stays zero up to round-off, ~ eps x steps x the disks' momenta."""
    scene, packed, res = run
    mass = np.pi * packed.radii()[:, :, None] ** 2
    v = np.asarray(res.assemblies.state.velocity)
    total = np.abs(np.sum(mass * v, axis=1))
    scale = np.sum(mass * np.abs(v), axis=1)
    assert np.all(scale > 0)
    assert np.all(total < 1e-9 * scale)


def test_servo_holds_the_mean_stress(run):
    """The bounds of the bidisperse scene's servo test at the same I ~ 9e-3 (its steady error
    ~ increment x dilatancy / (gain dt / t_c) ~ 2 %): mean error < 5 %, worst record < 20 %."""
    scene, _, res = run
    assert_servo_holds(scene, res.history, 0.005)


def test_resume_keeps_each_assembly_s_radii(run, tmp_path):
    """A continuous scene's run cut at step 300 and resumed: the checkpoint carries each
    assembly's radii, so the snapshot at 1 % strain is bit for bit the uninterrupted run's
    (radii, positions, forces). The bidisperse resume: tests/test_dem_protocol.py."""
    scene, packed, res = run
    if scene.size_distribution == "discrete":
        pytest.skip("every assembly holds the same disks")
    shear(scene, packed, out=tmp_path, progress=False, stop_after_steps=300)
    resumed = shear(scene, None, out=tmp_path, strain=0.01, snapshots=(0.01,), resume=True,
                    progress=False)
    assert sorted(resumed.snapshots) == [(0, 0.01), (1, 0.01)]
    for key, snap in resumed.snapshots.items():
        np.testing.assert_array_equal(snap["radii"], scene.radii(SEEDS[key[0]]))
        for name, value in snap.items():
            if name != "meta":
                np.testing.assert_array_equal(value, res.snapshots[key][name], err_msg=name)


class _Stop(Exception):
    pass


@pytest.mark.parametrize("argv, name", [
    (["--diameters", "1", "1.5", "--fractions", "0.6", "0.3"], "--fractions"),
    (["--diameters", "1", "1.5"], "--fractions"),
    (["--fractions", "1"], "--diameters"),
    (["--diameters", "1", "-1.5", "--fractions", "0.5", "0.5"], "--diameters"),
    (["--diameters", "1", "2", "--size-distribution", "lognormal"], "--size-spread"),
])
def test_cli_refuses_bad_sizes(argv, name, tmp_path, capsys):
    from granjax._commands import shear as shear_cmd

    assert shear_cmd.main(argv + ["--out", str(tmp_path / "x")]) == 2
    assert f"granjax shear: error: {name}:" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_cli_builds_the_size_distribution(monkeypatch, tmp_path):
    """``granjax shear --diameters ... --fractions ...`` compacts the scene of those sizes
    (stopped at the compaction: what runs after is the bidisperse run's code)."""
    import granjax.dem
    from granjax._commands import shear as shear_cmd

    seen = []

    def stop(scene, seeds, **kwargs):
        seen.append(scene)
        raise _Stop

    monkeypatch.setattr(granjax.dem, "compact", stop)
    base = ["--disks", "50", "--out", str(tmp_path / "x"), "--quiet"]
    for argv in (["--diameters", "1.5", "1", "1.25", "--fractions", "0.2", "0.5", "0.3"],
                 ["--diameters", "0.8", "1.6", "--size-distribution", "lognormal",
                  "--size-spread", "0.2"]):
        with pytest.raises(_Stop):
            shear_cmd.main(argv + base)
    tri, logn = seen
    assert tri == Scene(diameters=(1.5, 1.0, 1.25), fractions=(0.2, 0.5, 0.3), disks=50)
    assert tri.size_classes()[1].tolist() == [0.5, 0.3, 0.2]
    assert (logn.size_distribution, logn.size_spread, logn.n_disks) == ("lognormal", 0.2, 50)
