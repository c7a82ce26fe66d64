"""A check shared by the DEM protocol tests (test_dem_protocol.py, test_dem_sizes.py)."""

from __future__ import annotations

import numpy as np

from granjax import runs


def assert_servo_holds(scene, history: np.ndarray, from_strain: float) -> None:
    """The stress servo over the (R, 9) history rows at strain >= ``from_strain``: the mean
    relative error of p against the scene's target is below 5 %, every row's below 20 %, and
    the compression in x keeps s11 above s22 (q/p > 0)."""
    later = history[history[:, runs.column("strain")] >= from_strain]
    err = later[:, runs.column("p")] / (scene.pressure * scene.normal_stiffness) - 1
    assert abs(err.mean()) < 0.05
    assert np.max(np.abs(err)) < 0.2
    assert np.all(later[:, runs.column("q_over_p")] > 0)
