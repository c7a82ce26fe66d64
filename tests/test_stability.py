"""Where methods fail, and how the toolkit says so (the stability map of results/stability)."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from granjax import entropy, packings, topology
from granjax.dem import DEMError, Scene, driver

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

DATA = Path(__file__).parent / "data" / "packing40"
SCENE = Scene(increment=1e-5).with_disks(40)


# -- DEM time step -----------------------------------------------------------------------------

def test_time_step_above_the_stability_limit_is_refused_before_any_step():
    limit = SCENE.stability_limit()
    with pytest.raises(DEMError, match=r"step 0: time step dt = .* is above the stability "
                                       r"limit 0.5774 t_c") as e:
        driver.make_params(Scene(dt_ratio=1.01 * limit), friction=np.ones(1),
                           normal_stiffness=np.ones(1), stiffness_ratio=np.ones(1),
                           stage="shear")
    assert e.value.quantity == "dt"


def test_time_step_above_the_accuracy_limit_warns_and_runs():
    """Stable but biased: dt 0.4 t_c (n̄ +0.22 at I = 9.2e-4 in the speed-accuracy study) gets
    a TimeStepBiasWarning naming the limit; 0.2 t_c and below get none."""
    import warnings

    from granjax.dem import TimeStepBiasWarning
    from granjax.dem.scene import ACCURACY_LIMIT

    kw = dict(friction=np.ones(1), normal_stiffness=np.ones(1), stiffness_ratio=np.ones(1),
              stage="shear")
    with pytest.warns(TimeStepBiasWarning, match=r"dt = 0.4 t_c is stable but above 0.2 t_c"):
        params = driver.make_params(Scene(dt_ratio=0.4), **kw)
    assert np.allclose(params.dt, 0.4 * params.time_unit)  # warned, not refused
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeStepBiasWarning)
        driver.make_params(Scene(dt_ratio=ACCURACY_LIMIT), **kw)


def _shear(dt_ratio: float, steps: int):
    asm = packings.from_snapshots(SCENE, sorted(DATA.glob("*.npz")))
    eng = driver.engine_for(SCENE, "biaxial", chunk_length=64)
    params = driver.make_params(SCENE, friction=asm.friction,
                                normal_stiffness=asm.normal_stiffness,
                                stiffness_ratio=asm.stiffness_ratio, stage="shear")
    # past the make_params check: the run itself must catch the blow-up
    params = params._replace(dt=dt_ratio * params.time_unit)
    state = asm.state
    for _ in range(steps // 64):
        state = driver.advance(eng, state, params, 64, stage="shear")
    return state


def test_time_step_far_above_the_critical_one_blows_up_loudly():
    # dt = 2.5 t_c: above 2 / omega of the stiffest normal mode (two small disks, omega^2 =
    # 2 kn / m: dt_c = 1.41 t_c); the energy grows by orders per step until the overlap
    # check stops the run, naming the assembly, the step and the quantity
    with pytest.raises(DEMError, match=r"shear: assembly \d, step \d+: (overlap|non-finite)") as e:
        _shear(2.5, 640)
    assert e.value.quantity in ("overlap", "position", "velocity", "state", "force")
    assert e.value.step >= 1


def test_time_step_below_the_limit_runs():
    state = _shear(0.4, 128)
    assert np.all(np.asarray(state.error) == 0)
    assert float(np.max(np.asarray(state.kinetic))) / SCENE.n_disks < 1e-6


# -- Newton on the dual -------------------------------------------------------------------------

def test_undamped_newton_fails_from_a_far_start_and_says_so():
    far = jnp.array([30.0, 0.0])
    bad = entropy.maxent_voids(3.23, l_max=14, method="newton-undamped", initial=far,
                               throw=False)
    assert not bool(bad.converged)
    with pytest.raises(RuntimeError, match="did not converge .* method='newton-undamped'"):
        entropy.maxent_voids(3.23, l_max=14, method="newton-undamped", initial=far)
    good = entropy.maxent_voids(3.23, l_max=14, method="newton", initial=far)
    assert bool(good.converged)
    with pytest.raises(ValueError, match="outside \\(3, l_max=8\\)"):
        entropy.maxent_voids(2.5, l_max=8)  # n̄ = 2.5 needs <l> = 10 > l_max


# -- Model II, transfer operator against its resolution ----------------------------------------

def test_transfer_operator_error_falls_with_bins_but_not_at_an_exact_zero_gap():
    d, f = np.array([1.0, 1.5]), np.array([468, 208]) / 676
    exact = np.asarray(entropy.packing_prior(d, f, 0.5, method="exact").marginal)
    err = [float(np.max(np.abs(np.asarray(entropy.packing_prior(
        d, f, 0.5, method="transfer", bins=b).marginal) - exact))) for b in (64, 256, 1024)]
    assert err[0] > err[1] > err[2] > 0
    # first order in 1/bins: the six-small-around-a-small set has an exact zero gap
    assert 2.5 < err[1] / err[2] < 6
    one = np.asarray(entropy.packing_prior([1.0], [1.0], 0.5, method="exact").marginal)
    tr = np.asarray(entropy.packing_prior([1.0], [1.0], 0.5, method="transfer",
                                          bins=1024).marginal)
    assert one[6 - 2] == 0 and tr[6 - 2] > 1e-5  # spurious mass at n = 6
    with pytest.raises(ValueError, match="bins must be an integer >= 16"):
        entropy.packing_prior(d, f, 0.5, method="transfer", bins=8)


# -- the journal on wrapping faces and tiny cells ----------------------------------------------

def _square(n):
    box = np.diag([float(n), float(n)])
    pos = np.array([[i + 0.5, j + 0.5] for j in range(n) for i in range(n)])
    contacts, shifts = [], []
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            s = np.array([sx, sy])
            dist = np.linalg.norm(pos[None] + box @ s - pos[:, None], axis=-1)
            i, j = np.nonzero(dist < 1.05)
            keep = i < j
            contacts.append(np.stack([i[keep], j[keep]], 1))
            shifts.append(np.tile(s, (int(keep.sum()), 1)))
    c, s = np.concatenate(contacts), np.concatenate(shifts)
    return topology.read_snapshot({
        "box": box, "positions": pos, "radii": np.full(len(pos), 0.5), "contacts": c,
        "shifts": s, "normal_force": np.ones(len(c)), "tangential_force": np.zeros(len(c)),
        "meta": "{}"})


def test_journal_in_tiny_cells_and_on_wrapping_faces():
    # 2 x 2: every pair touches through two images; the map is still cellular and the
    # journal covers every face
    f2 = topology.faces(topology.load_bearing_graph(_square(2)))
    assert f2.cellular and f2.num_faces == 4
    j = topology.journal(f2, num_faces=4)
    assert len(j.entries) >= 4
    # 1 x 1: a disk touching its own images is not a contact i < j: no edges, no real face
    f1 = topology.faces(topology.load_bearing_graph(_square(1)))
    assert f1.num_faces - f1.wrapping_faces == 0
    with pytest.raises(ValueError, match="no real \\(non-wrapping\\) face"):
        topology.journal(f1, num_faces=1)
    # a ring of disks around the torus: both faces wrap, reported, and the journal refuses
    n = 8
    i = np.arange(n)
    ring = topology.read_snapshot({
        "box": np.diag([float(n), 5.0]),
        "positions": np.stack([i + 0.5, np.full(n, 2.5)], 1), "radii": np.full(n, 0.5),
        "contacts": np.stack([np.minimum(i, (i + 1) % n), np.maximum(i, (i + 1) % n)], 1),
        "shifts": np.array([[0, 0]] * (n - 1) + [[-1, 0]]), "normal_force": np.ones(n),
        "tangential_force": np.zeros(n), "meta": "{}"})
    fr = topology.faces(topology.load_bearing_graph(ring))
    assert fr.wrapping_faces == 2 and not fr.cellular
    with pytest.raises(ValueError, match="cellular map"):  # the torus reading (default)
        topology.journal(fr, num_faces=1)
    with pytest.raises(ValueError, match="no real \\(non-wrapping\\) face"):
        topology.journal(fr, num_faces=1, reading="lifted")
    with pytest.raises(ValueError, match="wrap the torus"):
        topology.dual_faces(fr)
