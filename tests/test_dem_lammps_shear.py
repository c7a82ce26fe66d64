"""granjax against LAMMPS in simple shear from one LAMMPS-compacted state (issue 23).

The files in tests/data/lammps_xcheck/shear_* were made by
``experiments/dem_crosscheck_shear.py`` (LAMMPS ``xcheck_shear.in``: ``fix deform 1 xy erate
R remap x flip yes``, R = increment / dt, at constant volume, or with ``fix deform/pressure
... y pressure/mean p0 ks`` holding the mean stress; the law and the start of the biaxial
check, ``tests/test_dem_lammps.py``). granjax starts from the same state and runs
``SimpleShear(increment=..., constant_volume=...)`` through :func:`granjax.dem.run`; compared
are the stress every 100 steps (LAMMPS's Pxx, Pyy, Pxy against granjax's stress[0, 0],
stress[1, 1], stress[1, 0], both compression positive), the height and tilt of the cell, and
at the last step every disk and every contact between owned atoms.

Measured by the script (2000 steps; stress: max over every 10th step, / p0; forces at step
2000, / the mean normal force <fn>; the ``measured`` record of each case's run.json):

================================  =========  ==========  =========  ==============
case                              granjax-   LAMMPS 1    granjax    granjax, origin
                                  LAMMPS     vs 2 ranks  +1 ulp     moved L/4
================================  =========  ==========  =========  ==============
mu 0, inc 1e-5: stress            6.7e-11    5.2e-12     1.2e-11    2.0e-11
mu 0, inc 1e-5: contact fn        6.4e-9     --          --         2.4e-9
mu 0.5, inc 1e-6: stress          6.2e-11    5.6e-12     1.4e-11    3.0e-11
mu 0.5, inc 1e-6: contact fn, fs  3.4e-9     --          --         3.6e-9
servo, mu 0.5, inc 1e-6: stress   7.5e-11    4.1e-11     8.5e-12    2.3e-11
servo: Ly (relative)              1.3e-14    --          6.4e-14    --
================================  =========  ==========  =========  ==============

The bounds are about ten times the measured granjax-LAMMPS maximum, as in the biaxial test.
At mu 0.5 and increment 1e-5 (not tested here) the codes differ by 2e-8 p0 after 2000 steps:
the spring projection of ``tests/test_dem_lammps.py``'s ``test_spring_rotation_difference``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "lammps_xcheck"
RECORD = 100


@pytest.fixture(scope="module")
def xs():
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import dem_crosscheck_shear
    finally:
        sys.path.remove(str(ROOT / "experiments"))
    return dem_crosscheck_shear


@pytest.fixture(scope="module")
def start(xs):
    return xs.glmp.read_state(DATA / "start.dump.gz")


def _against_lammps(xs, start, name):
    v = json.loads((DATA / name / "run.json").read_text())["lammps_vars"]
    scene = xs.shear_scene(start, v["inc"], v["mu"], v["ks"])
    assert scene.dt() == v["dt"]  # the very double LAMMPS used
    steps = int(v["nsteps"])
    ks, stress, boxes, tilts, states = xs.run_granjax(scene, start, v, steps, RECORD,
                                                      keep_steps=(0, steps))
    rows = xs.load_stress(DATA / name / "stress.txt.gz")
    d = xs.stress_differences(ks, stress, boxes, tilts, rows, v["p0"])
    fn0 = states[0]["normal_force"]
    mean_fn = float(np.mean(fn0[fn0 > 0]))
    ref = xs.read_atoms(DATA / name / "atoms.dump.gz", start.ids)[steps]
    disks = xs.particle_differences(states[steps], ref, mean_fn)
    theirs = xs.glmp.read_pair_local(DATA / name / "pairs.dump.gz", start.ids, steps,
                                     columns=xs.glmp.PEER_PAIR_COLUMNS)
    mine = xs.granjax_pair_local(scene, states[steps], v, ref["H"])
    contacts = xs.contact_differences(mine, theirs, ref["x"], mean_fn)
    return d, disks, contacts, states[steps], v


def test_frictionless_simple_shear_agrees_with_lammps_to_round_off(xs, start):
    d, disks, c, final, v = _against_lammps(xs, start, "shear_mu0_inc1e-05")
    assert d["stress"].max() < 1e-9, d["stress"]  # measured 6.7e-11
    assert d["ly"].max() == 0 and d["tilt"].max() < 1e-15  # Lx, Ly fixed; t = t0 + n inc Ly0
    assert abs(final["tilt"] - 2000 * v["inc"] * v["ly0"]) < 1e-13
    assert disks["position_over_d"] < 1e-9
    assert disks["force_over_mean_fn"] < 1e-7 and c["normal_over_mean_fn"] < 1e-7, (disks, c)
    assert c["shear_over_mean_fn"] == 0 and disks["torque_over_mean_fn_r"] == 0
    assert c["only_one"] <= 2 and c["compared"] > 900


def test_frictional_simple_shear_agrees_with_lammps_to_round_off(xs, start):
    d, disks, c, final, _ = _against_lammps(xs, start, "shear_mu0.5_inc1e-06")
    assert d["stress"].max() < 1e-9, d["stress"]  # measured 6.2e-11
    assert d["ly"].max() == 0 and d["tilt"].max() < 1e-15
    assert disks["position_over_d"] < 1e-8
    for key in ("force_over_mean_fn", "torque_over_mean_fn_r"):
        assert disks[key] < 2e-7, disks
    assert c["normal_over_mean_fn"] < 2e-7 and c["shear_over_mean_fn"] < 2e-7, c
    assert c["only_one"] <= 2 and c["compared"] > 900
    assert np.any(final["history"] != 0)  # the springs were loaded


def test_simple_shear_height_servo_agrees_with_lammps(xs, start):
    """fix deform/pressure y pressure/mean (Ly_{n+1} = Ly_n (1 + dt ks (P_n - p0))) against
    granjax's servo with no filter (servo_time = dt_ratio), no cap reached and gain
    ks t_c p0: the same controller, so the servo loop agrees to round-off too."""
    d, disks, c, final, v = _against_lammps(xs, start, "shear_mu0.5_inc1e-06_servo")
    assert d["stress"].max() < 1e-9, d["stress"]  # measured 7.5e-11
    assert d["ly"].max() < 2e-13, d["ly"]  # measured 1.3e-14
    assert final["box"][1] != v["ly0"]  # the servo moved the height
    assert disks["position_over_d"] < 1e-8
    assert c["normal_over_mean_fn"] < 2e-7 and c["shear_over_mean_fn"] < 2e-7, c
