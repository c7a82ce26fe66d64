"""Forward-mode derivatives through the DEM (jvp along μ) against central differences."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from granjax import packings, sensitivity
from granjax.dem import Scene, driver

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

DATA = Path(__file__).parent / "data" / "packing40"
# Two 40-disk packings compacted to p = 2e-4 kn (seeds 21, 22; their strain-0 snapshots),
# sheared at 10x the paper's increment so that contacts slip within a few steps.
SCENE = Scene(increment=1e-5).with_disks(40)


@pytest.fixture(scope="module")
def packed():
    return packings.from_snapshots(SCENE, sorted(DATA.glob("*.npz")))


def test_packings_from_snapshots_rebuild_the_compacted_state(packed):
    p = np.asarray(0.5 * (packed.state.stress[:, 0, 0] + packed.state.stress[:, 1, 1]))
    np.testing.assert_allclose(p / SCENE.pressure, 1.0, atol=SCENE.pressure_tolerance)
    assert packed.seeds == (21, 22)
    assert np.all(np.asarray(packed.state.velocity) == 0)
    with pytest.raises(ValueError, match="radii differ"):
        packings.from_snapshots(Scene(increment=1e-5).with_disks(41), sorted(DATA.glob("*.npz")))


def test_jvp_matches_central_differences_over_a_short_horizon(packed):
    eng = driver.engine_for(SCENE, "biaxial", chunk_length=64)
    params = driver.make_params(SCENE, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    h = 1e-6
    c = sensitivity.compare(eng, packed.state, params, [10, 30, 100], h)
    eps = float(jnp.finfo(jnp.float64).eps)
    for q in sensitivity.QUANTITIES:
        ad, fd, f = c.autodiff[q], c.finite_difference[q], c.values[q]
        assert np.all(np.isfinite(ad))
        assert np.max(np.abs(fd)) > 0  # friction matters within 10 steps (contacts slip)
        # rounding of the two runs (~100 ulp of f after 100 steps, over 2h) plus truncation
        # (h^2 f''' / 6, negligible at h = 1e-6) and events within ±h (none at this horizon)
        bound = 100 * eps * np.abs(f) / h + 1e-4 * np.abs(fd)
        assert np.all(np.abs(ad - fd) <= bound), (q, ad, fd)
        assert np.all(c.rel_error[q] < 1e-3)


def test_rel_error_and_meaningful_horizon():
    ad = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 5.0]])
    fd = np.array([[1.0, 2.001], [1.1, 2.0], [1.0, 1.0]])
    np.testing.assert_allclose(sensitivity.rel_error(ad, fd), [0.001 / 2.001, 0.1 / 2.0, 4.0])
    assert sensitivity.rel_error(np.zeros((1, 2)), np.zeros((1, 2)))[0] == 0
    errs = {"a": [1e-6, 1e-3, 0.5, 1e-4], "b": [1e-6, 1e-6, 1e-6, 1e-6]}
    assert sensitivity.meaningful_horizon([10, 30, 100, 300], errs, tolerance=0.01) == 30
    assert sensitivity.meaningful_horizon([10], {"a": [1.0]}) == 0
    with pytest.raises(ValueError, match="positive"):
        list(sensitivity._pieces([0, 5], 8))


# --- any parameter, any output: forward and reverse mode ------------------------------------

INPUTS = tuple(sensitivity.PARAMETERS) + ("position", "velocity")
OUTS = ("q_over_p", "solid_fraction", "s11")
HORIZONS = (10, 30)  # pieces of one chunk length (10): one compile of each kernel


@pytest.fixture(scope="module")
def prepared(packed):
    """The biaxial stage's engine, state and params (as granjax.sensitivity.derivatives and
    the command prepare them: the command's test below reuses the compiled kernels)."""
    from granjax.dem import Biaxial, loop

    eng, params, state, _, _ = loop.prepare(Biaxial(increment=1e-5, strain=0.5), packed,
                                            chunk_length=10, devices=1)
    import jax

    params = params._replace(final_step=jnp.full_like(params.final_step, -1))
    return (eng,) + tuple(jax.device_put((state, params), jax.devices()[0]))


@pytest.fixture(scope="module")
def forward(packed):
    from granjax.dem import Biaxial

    return sensitivity.derivatives(Biaxial(increment=1e-5, strain=0.25), packed,
                                   INPUTS + ("radius",), OUTS, horizons=HORIZONS, chunk=10)


@pytest.fixture(scope="module")
def reverse(prepared):
    return sensitivity.derivatives_of(*prepared, INPUTS + ("radius",), OUTS, HORIZONS,
                                      chunk=10, mode="reverse", check=False)


def test_forward_matches_central_differences_for_every_parameter(forward):
    eps = float(jnp.finfo(jnp.float64).eps)
    for out in OUTS:
        for w in INPUTS:
            s = forward[(out, w)]
            ad, fd, f, h = s.derivative, s.finite_difference, s.value, s.step
            if w in sensitivity.FIELDS:
                # a random displacement of every disk opens or closes some near-contact
                # within ±h (1e-6 d_small) by 30 steps: a closing contact's dashpot force
                # jumps, the difference sees the jump, the tangent the branch (the
                # difference 3e-3 apart at 30 steps, h = 1e-6; 7e-5 at h = 1e-9): the first
                # horizon only
                ad, fd, f = ad[:1], fd[:1], f[:1]
            assert np.all(np.isfinite(ad)), (out, w)
            assert np.max(np.abs(fd)) > 0, (out, w)  # every input moves every output
            # the rounding of the two runs (~100 ulp of f after 30 steps, over 2h; for the
            # per-disk inputs also the rounding of x + h u, eps |s| / (h / L) ~ 1e-9 of it),
            # truncation h^2 f''' / 6 (negligible at h = 1e-6 of the input) and no contact
            # event within ±h at these horizons (rel. errors 1e-8 .. 1e-4 measured)
            bound = 100 * eps * np.abs(f) / h[None, :] + 1e-3 * np.abs(fd)
            assert np.all(np.abs(ad - fd) <= bound), (out, w, ad, fd)
            if w in sensitivity.PARAMETERS:
                assert np.all(s.horizon == HORIZONS[-1]), (out, w, s.relative_error)


def test_reverse_is_the_transpose_of_forward(forward, reverse):
    # <v, J u> = <J^T v, u>: forward pushes u (1 for a parameter, a random unit field for
    # a per-disk input), reverse pulls v = 1 on each output; the same sums in another
    # order, so they agree to round-off (a few hundred ulp over 30 steps)
    for key, f in forward.items():
        r = reverse[key]
        # the same primal (linearized in forward mode: XLA may fuse it otherwise, round-off)
        np.testing.assert_allclose(r.value, f.value, rtol=1e-13)
        scale = np.max(np.abs(f.derivative))
        assert np.max(np.abs(r.derivative - f.derivative)) <= 1e-12 * scale, key
        if f.wrt in sensitivity.FIELDS:
            g = r.gradient  # (H, B, N, ...) the whole map
            inner = np.sum((g * f.direction[None]).reshape(g.shape[:2] + (-1,)), axis=-1)
            np.testing.assert_allclose(inner, r.derivative, rtol=1e-13)


def test_one_batch_and_single_assemblies_give_the_same_derivative(prepared, forward):
    import jax

    eng, state, params = prepared
    for a in range(state.position.shape[0]):
        def take(x, a=a):
            return x[a:a + 1]

        one = sensitivity.derivatives_of(eng, jax.tree_util.tree_map(take, state),
                                         jax.tree_util.tree_map(take, params),
                                         ("friction", "kn"), OUTS, HORIZONS, chunk=10,
                                         check=False)
        for key, s in one.items():
            # the same arithmetic per assembly (the batch runs them one after the other);
            # XLA may fuse a batch of one otherwise: round-off
            np.testing.assert_allclose(s.derivative[:, 0], forward[key].derivative[:, a],
                                       rtol=1e-12)


def test_a_stale_list_inside_a_chunk_stops_the_run(prepared):
    from granjax.dem import DEMError

    eng, state, params = prepared
    # every disk drifts 0.2 d_small in 10 steps (dt = 0.1 t_c): past half the skin (0.1)
    fast = state.set(velocity=state.velocity + 0.2)
    with pytest.raises(DEMError, match="assembly 0, step [0-9]+: neighbor list stale"):
        sensitivity.derivatives_of(eng, fast, params, INPUTS + ("radius",), OUTS, HORIZONS,
                                   chunk=10, check=False)


@pytest.mark.parametrize("wrt, outputs, mode, message", [
    (("mu",), ("q_over_p",), "forward", "'mu' is not a parameter"),
    (("friction",), ("q_over_p_ratio",), "forward", "is not an output"),
    (("friction",), ("contacts_per_disk",), "reverse", "piecewise constant"),
    (("friction",), ("q_over_p",), "backward", "is not one of"),
    ((), ("q_over_p",), "forward", "no parameter"),
])
def test_bad_names_are_refused(wrt, outputs, mode, message):
    with pytest.raises(ValueError, match=message):
        sensitivity.check_names(wrt, outputs, mode)


def test_default_horizons():
    assert sensitivity.default_horizons(2000, 100).tolist() == [100, 300, 1000, 2000]
    assert sensitivity.default_horizons(50, 100).tolist() == [50]
    with pytest.raises(ValueError, match="steps = 0"):
        sensitivity.default_horizons(0, 10)


def test_the_command_writes_every_key(tmp_path):
    import json

    from granjax import cli

    out = tmp_path / "sens"
    wrt = [w for w in INPUTS + ("radius",)]
    status = cli.main(["sensitivity", "--initial", *map(str, sorted(DATA.glob("*.npz"))),
                       "--assemblies", "2", "--increment", "1e-5", "--wrt", *wrt,
                       "--output", *OUTS, "--steps", "30", "--chunk", "10", "--quiet",
                       "--out", str(out), "--no-compile-cache"])
    assert status == 0
    from granjax.io._validate import validate_file

    assert validate_file(out / "sensitivity.json") == []  # its schema
    report = json.loads((out / "sensitivity.json").read_text())
    assert report["horizons"] == list(HORIZONS)
    for output in OUTS:
        for w in wrt:
            entry = report["derivatives"][output][w]
            assert {"value", "derivative", "finite_difference", "relative_error",
                    "horizon"} <= set(entry)
            assert len(entry["derivative"]) == 2
            if w in sensitivity.PARAMETERS:
                # as the API's test above: no event within ±h at 30 steps
                assert entry["relative_error"] < 1e-3, (output, w)
                assert entry["horizon"] == 30


# --- critical-state derivatives: common-random-number differences ---------------------------


def test_critical_state_differences_pair_the_packings(packed, tmp_path):
    from granjax import analysis, runs
    from granjax.dem import Biaxial

    stage = Biaxial(increment=1e-5, strain=0.004)
    out = tmp_path / "crit"
    d = sensitivity.critical_state(stage, packed, ["friction"], ["q_over_p", "porosity"],
                                   [0.1], out=out, snapshots=2, progress=False)
    # the batch: each packing at mu, then each at mu (1 + h), then each at mu (1 - h)
    info = runs.checkpoint_info(out)
    mu = np.asarray(packed.friction)
    np.testing.assert_array_equal(info["friction"], np.concatenate([mu, mu * 1.1, mu * 0.9]))
    assert info["seeds"] == list(packed.seeds) * 3
    stats = analysis.run_statistics(out, (0.64 * 0.004, 0.004))
    for name, v in (("q_over_p", stats.q_over_p), ("porosity", stats.porosity)):
        e = d[(name, "friction", 0.1)]
        np.testing.assert_array_equal(e.centre, v[:2])
        np.testing.assert_array_equal(e.plus, v[2:4])
        np.testing.assert_array_equal(e.minus, v[4:])
        # quotients of the same numbers: agreement to a few ulps of the divided difference
        np.testing.assert_allclose(e.per_packing, (v[2:4] - v[4:]) / (0.2 * mu), rtol=1e-15)
        assert e.derivative == pytest.approx(np.mean(e.per_packing), rel=1e-15)
        assert e.se == pytest.approx(np.std(e.per_packing, ddof=1) / np.sqrt(2), rel=1e-15)
        assert e.value == pytest.approx(np.mean(v[:2]), rel=1e-15)
        assert e.value_se == pytest.approx(np.std(v[:2], ddof=1) / np.sqrt(2), rel=1e-15)
        curv = np.mean((v[2:4] - 2 * v[:2] + v[4:]) / (0.1 * mu)**2)
        assert e.curvature == pytest.approx(curv, rel=1e-12)
    with pytest.raises(ValueError, match="'kn' is not varied"):
        sensitivity.check_critical(["kn"], ["porosity"], [0.1])


def test_chosen_step_stops_at_the_first_disagreement():
    def est(h, d, se):
        return sensitivity.CriticalDerivative("s", "friction", h, 0.0, d, se, None, None, None)

    tries = [est(0.05, 1.0, 0.1), est(0.1, 1.1, 0.05), est(0.2, 3.0, 0.01),
             est(0.4, 1.0, 0.01)]
    assert sensitivity.chosen_step(tries).step == 0.1  # 0.2 disagrees: 0.4 is not reached
