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
