"""Compaction and biaxial shearing of small batches: servo, batches, rebuilds, resume, files."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from dem_support import assert_servo_holds

from granjax import io
from granjax.dem import (
    HISTORY_COLUMNS,
    DEMError,
    Scene,
    biaxial,
    cell,
    compact,
    driver,
    neighbors,
    read_history,
    shear,
)

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

# 40 disks, a fast compaction (dense start, quicker servo, looser stopping test) and a
# shearing increment 10x the paper's, so that every test runs in seconds.
SCENE = Scene(initial_packing_fraction=0.5, compaction_gain=3e-4, compaction_max_rate=1e-4,
              kinetic_tolerance=1e-9, pressure_tolerance=1e-2, compaction_max_steps=100_000,
              increment=1e-5, strain=0.004,
              snapshot_strains=(0.0, 0.002, 0.004)).with_disks(40)
SEEDS = (11, 12, 13)
FRICTION = (0.2, 0.5, 0.8)


@pytest.fixture(scope="module")
def packed():
    return compact(SCENE, SEEDS, friction=FRICTION, progress=False)


def test_compaction_reaches_the_target_stress_at_rest(packed):
    for row in packed.summary():
        assert abs(row["pressure_over_target"] - 1) < SCENE.pressure_tolerance
        assert 0.78 < row["packing_fraction"] < 0.88
        assert row["contacts_per_disk"] > 3.0  # frictionless, isostatic-ish (4 at jamming)
    ke = np.asarray(packed.state.kinetic) / SCENE.n_disks
    assert np.all(ke < SCENE.kinetic_tolerance * SCENE.normal_stiffness)
    assert np.all(packed.compaction_steps > 1000)
    assert len(set(packed.compaction_steps.tolist())) == 3  # each stopped on its own step


def test_frictional_compaction_comes_to_rest(packed):
    """With friction the rest test counts the spins, and a rattler's spin has no damping but
    the compaction drag: with it the mixture comes to rest (seed 11: 5,791 steps; without
    the drag on the spins it still spins, 5.9e-9 kn d^2 per disk, after 100,000 steps), a
    frictional packing with fewer contacts than the frictionless one of the same mixture."""
    scene = dataclasses.replace(SCENE, compaction_friction=0.5, compaction_max_steps=20_000)
    row = compact(scene, SEEDS[:1], friction=FRICTION[:1], progress=False)
    (got,), (frictionless,) = row.summary(), packed.select([0]).summary()
    assert abs(got["pressure_over_target"] - 1) < SCENE.pressure_tolerance
    assert float(row.state.kinetic[0]) / SCENE.n_disks < SCENE.kinetic_tolerance
    assert np.any(np.asarray(row.state.tangential_force) != 0)  # the frictional law ran
    assert got["contacts_per_disk"] < frictionless["contacts_per_disk"]
    assert got["packing_fraction"] < frictionless["packing_fraction"]


def test_compaction_not_converged_is_loud():
    scene = dataclasses.replace(SCENE, compaction_max_steps=300)
    with pytest.raises(DEMError, match="assembly 0, step 300: not converged"):
        compact(scene, SEEDS[:1], progress=False, chunk_length=256)


@pytest.fixture(scope="module")
def sheared(packed, tmp_path_factory):
    out = tmp_path_factory.mktemp("shear")
    return out, shear(SCENE, packed, out=out, progress=False)


def test_files_follow_the_snapshot_format(sheared, packed):
    out, res = sheared
    files = sorted(p.name for p in (out / "snapshots").iterdir())
    assert files == sorted(biaxial.snapshot_name(a, s) for a in range(3)
                           for s in SCENE.snapshot_strains)
    with np.load(out / "snapshots" / biaxial.snapshot_name(1, 0.002)) as z:
        # the DEM adds the velocities, the format its version
        assert set(z.files) == set(io.SNAPSHOT_KEYS) | {"velocities", "format_version"}
        meta = json.loads(str(z["meta"]))
        x, r, c, k = z["positions"], z["radii"], z["contacts"], z["shifts"]
        h, fn, ft = z["box"], z["normal_force"], z["tangential_force"]
    for key in ("assembly", "seed", "step", "strain", "friction", "normal_stiffness",
                "tangential_stiffness", "stress", "pressure_target", "dt", "inertial_number",
                "version"):
        assert key in meta, key
    assert meta["assembly"] == 1 and meta["seed"] == SEEDS[1] and meta["step"] == 200
    assert meta["friction"] == FRICTION[1]
    # every overlapping pair is listed, i < j, with the image shift of its branch vector
    assert np.all(c[:, 0] < c[:, 1]) and np.all(fn >= 0)
    branch = x[c[:, 1]] + k @ h.T - x[c[:, 0]]
    dist = np.linalg.norm(branch, axis=1)
    assert np.all(dist < r[c[:, 0]] + r[c[:, 1]])
    d = x[None] - x[:, None]
    d -= np.round(d / np.diag(h)) * np.diag(h)
    overl = np.linalg.norm(d, axis=-1) < r[None] + r[:, None]
    assert np.triu(overl, 1).sum() == len(c)
    assert np.all(np.abs(ft) <= meta["friction"] * fn * (1 + 1e-12))
    # the stress of the meta is sum f (x) l / A of the listed contacts
    n = branch / dist[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    f = fn[:, None] * n + ft[:, None] * t
    stress = np.einsum("ca,cb->ab", f, branch) / np.prod(np.diag(h))
    np.testing.assert_allclose(stress, meta["stress"], rtol=1e-10, atol=1e-18)
    hist = read_history(out / "history.csv")
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == HISTORY_COLUMNS
    assert hist.shape == (3 * 5, len(HISTORY_COLUMNS))  # strains 0, 0.001, ..., 0.004
    np.testing.assert_allclose(hist, res.history, rtol=1e-15)
    assert np.allclose(hist[:, 8], SCENE.inertial_number())


def test_servo_holds_the_mean_stress(sheared):
    """At I = 9e-3 (increment 1e-5, dt 0.1 t_c) in 40-disk assemblies. The servo is
    proportional (as the LAMMPS peer's): its steady error is the volume rate the packing
    needs beyond the isochoric feed-forward over the gain, ~ increment * dilatancy /
    (gain dt / t_c) = 1e-5 * 0.3 / 1.8e-4 ~ 2 %, 10x smaller at the paper's increment.
    Measured here: mean +3.1 %, worst record 4.4 %; bounds 5 % and 20 %."""
    _, res = sheared
    assert_servo_holds(SCENE, res.history, 0.001)


def test_batch_equals_assemblies_one_by_one(packed):
    """A batch and its assemblies run alone differ at most by the summation order of
    vmapped reductions: compared after 300 steps against a round-off bound (1e-13 of the
    cell, eps * steps * growth)."""
    scene = dataclasses.replace(SCENE, strain=0.003, snapshot_strains=())
    batch = shear(scene, packed, snapshots=(), progress=False).assemblies.state
    for a in (0, 2):
        alone = shear(scene, packed.select([a]), snapshots=(), progress=False).assemblies.state
        np.testing.assert_allclose(np.asarray(alone.position[0]), np.asarray(batch.position[a]),
                                   rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.asarray(alone.stress[0]), np.asarray(batch.stress[a]),
                                   rtol=1e-9, atol=1e-16)


def test_friction_sweep_batch(packed):
    """One batch, one mu per assembly: each contact obeys its own assembly's cap, and the
    low-friction assembly slides at its cap."""
    mus = (0.1, 0.4, 1.0)
    sweep = packed.with_friction(mus)
    scene = dataclasses.replace(SCENE, increment=5e-5, strain=0.01)
    res = shear(scene, sweep, snapshots=(0.01,), progress=False)
    ratios = []
    for a, mu in enumerate(mus):
        snap = res.snapshots[(a, 0.01)]
        fn, ft = snap["normal_force"], snap["tangential_force"]
        assert snap["meta"]["friction"] == mu
        on = fn > 0
        ratio = np.abs(ft[on]) / fn[on]
        assert np.all(ratio <= mu * (1 + 1e-12))
        ratios.append(ratio.max())
    assert ratios[0] == pytest.approx(0.1, rel=1e-9)  # sliding contacts at mu = 0.1


def test_coulomb_cap_on_every_contact_every_step(packed):
    """Property over a random run: |ft| <= mu fn on every contact at every step."""
    scene = dataclasses.replace(SCENE, increment=5e-5)
    params = driver.make_params(scene, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    eng = driver.engine_for(scene, "biaxial")
    step = jax.jit(eng.simulator.step)
    state = packed.state
    mu = np.asarray(FRICTION)[:, None]
    slipping = 0
    for _ in range(150):
        state = step(state, params)
        fn = np.asarray(state.normal_force)
        ft = np.abs(np.asarray(state.tangential_force))
        assert np.all(fn >= 0)
        assert np.all(ft <= mu * fn * (1 + 1e-12))
        slipping += int(np.sum((fn > 0) & (ft >= mu * fn * (1 - 1e-12))))
    assert slipping > 0
    assert not np.any(np.asarray(state.error))


def _contacts(state, a):
    idx = np.asarray(state.neighbors.idx[a])
    fn = np.asarray(state.normal_force[a])
    ft = np.asarray(state.tangential_force[a])
    xi = np.asarray(state.history[a])
    on = fn > 0
    return {(int(i), int(j)): (p, q, s) for i, j, p, q, s in
            zip(idx[0][on], idx[1][on], fn[on], ft[on], xi[on], strict=True)}


@pytest.fixture(scope="module")
def rebuild_runs(packed):
    """One assembly sheared 600 steps at 1e-4 per step: lists rebuilt every step / as needed."""
    scene = dataclasses.replace(SCENE, increment=1e-4, strain=0.06)
    one = packed.select([1])
    return {forced: shear(scene, one, snapshots=(), progress=False,
                          force_rebuild=forced).assemblies.state
            for forced in (True, False)}, scene, one


def test_history_same_with_rebuilds_every_step_and_rare(rebuild_runs):
    """History carried across rebuilds by (i, j) ids. The lists are kept in canonical (i, j)
    order, so the two runs differ only by zero-force pairs: identical results are expected;
    the tolerance (1e-12 relative) would allow for round-off should XLA reorder a sum."""
    runs, _, _ = rebuild_runs
    forced, rare = runs[True], runs[False]
    assert int(forced.rebuilds[0]) >= 600
    assert 1 <= int(rare.rebuilds[0]) < 60
    a, b = _contacts(forced, 0), _contacts(rare, 0)
    assert len(a) > 20 and set(a) == set(b)
    loaded = 0
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-18)
        loaded += abs(a[key][2]) > 0
    assert loaded > 10  # the springs are loaded: a lost history would show
    np.testing.assert_allclose(np.asarray(forced.position), np.asarray(rare.position),
                               rtol=0, atol=1e-13)


def test_overflow_is_reallocated(rebuild_runs):
    """A list allocated exactly full: it overflows at a later rebuild, the host reallocates
    from the chunk's start (whose list is still complete) and runs the chunk again; the run
    equals the one with a roomy list (only zero-force pairs differ)."""
    runs, scene, one = rebuild_runs
    eng = driver.engine_for(scene, "biaxial", force_rebuild=True)
    good = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0], one.state.neighbors))
    occupied = int(np.sum(np.asarray(one.state.neighbors.idx[0, 0]) < scene.n_disks))
    tight = good._replace(pair_capacity=occupied)
    state = driver.reallocate(eng, one.state, 1.0, spec=tight, radius=scene.radii()[None])
    assert int(neighbors.overflow_code(state.neighbors)[0]) == 0
    res = shear(scene, dataclasses.replace(one, state=state), snapshots=(), progress=False,
                force_rebuild=True)
    new = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0],
                                                   res.assemblies.state.neighbors))
    assert new.slots > tight.slots  # it did overflow and was reallocated
    a, b = _contacts(res.assemblies.state, 0), _contacts(runs[True], 0)
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-18)


def test_cell_size_too_small_is_reallocated():
    """Cells per side are fixed at allocation: a cell shrunk past them sets
    CELL_SIZE_TOO_SMALL at the next build; reallocation gives a complete list again."""
    rng = np.random.default_rng(2)
    scene = Scene().with_disks(200)
    eng = driver.engine_for(scene, "biaxial")
    pos = rng.random((1, 200, 2))
    box = np.array([[14.0, 14.0]])
    nbrs, spec = neighbors.allocate_batch(eng.neighbor_fns, pos, box, eng.list_radius,
                                          margin=0.0)
    assert spec.cell_size > 0 and int(neighbors.overflow_code(nbrs)[0]) == 0
    small = jnp.asarray(box * 0.8)
    rebuilt = jax.vmap(lambda nb, s, L: neighbors.rebuild(eng.neighbor_fns, nb, s, L, 200))(
        nbrs, jnp.asarray(pos), small)
    assert int(neighbors.overflow_code(rebuilt)[0]) & 4  # CELL_SIZE_TOO_SMALL
    fixed, spec2 = neighbors.allocate_batch(eng.neighbor_fns, pos, np.asarray(small),
                                            eng.list_radius, margin=0.0)
    assert int(neighbors.overflow_code(fixed)[0]) == 0 and spec2.cell_size > spec.cell_size
    side = np.asarray(small[0])
    d = pos[0][None] - pos[0][:, None]
    d -= np.round(d)
    dist = np.linalg.norm(d * side, axis=-1)
    i, j = np.nonzero(np.triu(dist < eng.list_radius, 1))
    idx = np.asarray(fixed.idx[0])
    v = idx[0] < 200
    pairs = set(zip(idx[0][v].tolist(), idx[1][v].tolist(), strict=True))
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == pairs


def test_unfixable_overflow_is_loud(packed):
    eng = driver.engine_for(SCENE, "biaxial")
    params = driver.make_params(SCENE, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    spec = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0], packed.state.neighbors))
    state = driver.reallocate(eng, packed.state, 1.0, spec=spec._replace(capacity=10))
    with pytest.raises(DEMError, match="assembly 0, step 1: neighbor-list overflow") as e:
        driver.advance(eng, state, params, 10, stage="shear", max_reallocations=0)
    assert e.value.quantity == "neighbor list"


def _snapshot_arrays(folder):
    out = {}
    for p in sorted((folder / "snapshots").iterdir()):
        with np.load(p) as z:
            out[p.name] = {k: z[k] for k in z.files}
    return out


def _assert_identical(a, b):
    assert a.keys() == b.keys()
    for name in a:
        for key in a[name]:
            assert a[name][key].dtype == b[name][key].dtype
            np.testing.assert_array_equal(a[name][key], b[name][key], err_msg=f"{name}:{key}")


def test_resume_is_bit_identical(packed, sheared, tmp_path):
    """Interrupted mid-chunk (step 150), and a run ended early (strain 0.002) then extended:
    both resumed runs write snapshots identical bit for bit to the uninterrupted run's."""
    full_dir, _ = sheared
    full = _snapshot_arrays(full_dir)
    cut = tmp_path / "cut"
    shear(SCENE, packed, out=cut, progress=False, stop_after_steps=150)
    assert (cut / "checkpoint.npz").exists()
    shear(SCENE, None, out=cut, resume=True, progress=False)
    _assert_identical(full, _snapshot_arrays(cut))
    short = tmp_path / "short"
    shear(SCENE, packed, out=short, strain=0.002, snapshots=(0.0, 0.002), progress=False)
    shear(SCENE, None, out=short, strain=0.004, snapshots=SCENE.snapshot_strains,
          resume=True, progress=False)
    _assert_identical(full, _snapshot_arrays(short))
    np.testing.assert_array_equal(read_history(short / "history.csv"),
                                  read_history(full_dir / "history.csv"))


def test_shear_rejects_bad_arguments(packed, tmp_path):
    # refused before the output folder is touched (no folder, no lock file)
    with pytest.raises(ValueError, match="snapshot strain 0.5"):
        shear(SCENE, packed, snapshots=(0.5,), progress=False, out=tmp_path / "a")
    with pytest.raises(ValueError, match="strain"):
        shear(SCENE, packed, strain=-1.0, progress=False, out=tmp_path / "b")
    with pytest.raises(ValueError, match="record_strain"):
        shear(SCENE, packed, record_strain=0.0, progress=False, out=tmp_path / "c")
    with pytest.raises(ValueError, match="state is None"):
        shear(SCENE, None, progress=False, out=tmp_path / "d")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="friction"):
        packed.with_friction([-0.1, 0.2, 0.3])


def test_stress_helpers():
    s = jnp.array([[3.0, 0.1], [0.1, 1.0]])
    assert float(cell.mean_stress(s)) == 2.0
    assert float(cell.stress_ratio(s)) == 0.5
    assert float(cell.stress_ratio(jnp.zeros((2, 2)))) == 0.0


def test_cell_shrinking_past_its_cells_is_reallocated_mid_run():
    """A real run: 100 disks (a cell list of 6 x 6 cells) sheared to 12 % strain. The cells
    were sized for a 10 % smaller cell; past that the host reallocates (CELL_SIZE_TOO_SMALL)
    and the run goes on with complete lists (no error, every overlap in the snapshot)."""
    scene = dataclasses.replace(SCENE, increment=1e-4, strain=0.12,
                                snapshot_strains=(0.12,)).with_disks(100)
    one = compact(scene, [3], progress=False)
    before = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0], one.state.neighbors))
    res = shear(scene, one, progress=False)
    after = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0],
                                                     res.assemblies.state.neighbors))
    assert before.cell_size > 0 and after.cell_size > before.cell_size
    snap = res.snapshots[(0, 0.12)]
    x, r, h = snap["positions"], snap["radii"], np.diag(snap["box"])
    d = x[None] - x[:, None]
    d -= np.round(d / h) * h
    overl = np.linalg.norm(d, axis=-1) < r[None] + r[:, None]
    assert np.triu(overl, 1).sum() == len(snap["contacts"]) > 20


def test_a_failure_leaves_what_was_written_valid(packed, tmp_path):
    """An increment far too large for the scene: the overlap bound trips mid-run; the error
    names assembly, step and quantity, and the files written before (snapshot at 0, history,
    checkpoint) are complete, with no temporary files left."""
    scene = dataclasses.replace(SCENE, increment=2e-3, strain=0.5, snapshot_strains=(0.0,))
    with pytest.raises(DEMError, match=r"biaxial: assembly \d, step \d+: overlap") as e:
        shear(scene, packed, out=tmp_path, progress=False)
    assert e.value.quantity == "overlap" and e.value.step > 0
    for a in range(3):
        with np.load(tmp_path / "snapshots" / biaxial.snapshot_name(a, 0.0)) as z:
            assert set(z.files) == set(io.SNAPSHOT_KEYS) | {"velocities", "format_version"}
    with np.load(tmp_path / "checkpoint.npz") as z:
        assert "state.position" in z.files
    assert read_history(tmp_path / "history.csv").shape[1] == len(HISTORY_COLUMNS)
    leftovers = [p.name for p in tmp_path.rglob(".*")]
    assert leftovers == []


def test_short_horizon_gradients_match_finite_differences(packed):
    """d(s11 - s22)/d(mu) and d(s11)/d(kn) through 3 steps of shearing, against central
    differences (h = 1e-4, converged to 1e-9 relative between h = 1e-3 and 1e-6): the contact
    geometry uses jax-md's raw transforms, whose derivatives are exact (see pair_geometry).

    Reverse mode (``jax.jacrev``) through a ``fori_loop`` of steps: the step is compiled once
    (not unrolled), and one compiled function gives both outputs (its aux) and their
    Jacobian in (mu, kn), so the finite differences reuse it."""
    scene = dataclasses.replace(SCENE, increment=1e-4)
    params = driver.make_params(scene, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    eng = driver.engine_for(scene, "biaxial")

    def outputs(x):
        law = params.law._replace(friction=jnp.full((3,), x[0]),
                                  normal_stiffness=jnp.full((3,), x[1]))
        p = params._replace(law=law)
        state = jax.lax.fori_loop(0, 3, lambda k, s: eng.simulator.step(s, p), packed.state)
        out = jnp.stack([state.stress[0, 0, 0] - state.stress[0, 1, 1], state.stress[0, 0, 0]])
        return out, out

    jac_and_value = jax.jit(jax.jacrev(outputs, has_aux=True))
    x = jnp.array([0.5, 1.0])  # (mu, kn)
    jac, _ = jac_and_value(x)
    h = 1e-4
    fd_mu = (jac_and_value(x.at[0].add(h))[1][0] - jac_and_value(x.at[0].add(-h))[1][0]) / (2 * h)
    fd_kn = (jac_and_value(x.at[1].add(h))[1][1] - jac_and_value(x.at[1].add(-h))[1][1]) / (2 * h)
    d_mu, d_kn = jac[0, 0], jac[1, 1]
    assert abs(float(d_mu)) > 0
    np.testing.assert_allclose(float(d_mu), float(fd_mu), rtol=1e-6)
    np.testing.assert_allclose(float(d_kn), float(fd_kn), rtol=1e-6)
