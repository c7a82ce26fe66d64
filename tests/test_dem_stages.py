"""Stages as values, one loop with recorders, per-assembly parameters (issue: a toolkit, not
one protocol). Each stage against an analytic or reference case; the paper's path against
the files commit 3b71376 wrote."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import jax
import numpy as np
import pytest

from granjax import runs
from granjax.dem import (
    Biaxial,
    Callback,
    History,
    Isotropic,
    Segment,
    SimpleShear,
    Snapshots,
    StrainPath,
    compact,
    neighbors,
    run,
    stage_from_json,
)
from granjax.dem import checkpoint as checkpoints
from granjax.dem.scene import Scene

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path

DATA = Path(__file__).parent / "data" / "shear_3b71376"

# 100 disks (a cell of about 11 small diameters: wide enough for a tilted cell's nearest
# image, 2 (cutoff + skin) (1 + |t| / Ly) < Lx), the quick compaction of the protocol tests
SCENE = Scene(initial_packing_fraction=0.5, compaction_gain=3e-4, compaction_max_rate=1e-4,
              kinetic_tolerance=1e-9, pressure_tolerance=1e-2, compaction_max_steps=100_000,
              increment=1e-4, strain=0.02, snapshot_strains=(0.0,)).with_disks(100)
PRESSURES = (2e-4, 1e-4, 4e-4)


@pytest.fixture(scope="module")
def packed():
    """Three packings, each compacted to its own pressure (one batch)."""
    return compact(SCENE, (3, 4, 5), friction=0.5, pressure=PRESSURES, progress=False)


def test_paper_path_unchanged_since_3b71376(tmp_path):
    """``granjax shear`` with today's flags gives the snapshots and the history of commit
    3b71376 bit for bit (tests/data/shear_3b71376, 2,000 steps of 2 assemblies, made there
    with the same flags). One device: a batch sharded over two devices compiles another
    program whose round-off differs, and the chaotic compaction then ends elsewhere (so it
    did at 3b71376)."""
    import json

    from granjax.cli import main

    out = tmp_path / "run"
    assert main(["shear", "--assemblies", "2", "--disks", "100", "--friction", "0.3", "0.5",
                 "--increment", "1e-4", "--strain", "0.2", "--snapshots", "0", "0.1", "0.2",
                 "--devices", "1", "--out", str(out), "--quiet"]) == 0
    old = runs.read_history(DATA / runs.HISTORY, runs.PAPER_HISTORY_COLUMNS)
    new = runs.read_history(out / runs.HISTORY, runs.PAPER_HISTORY_COLUMNS)
    assert new.shape == old.shape == (402, 9)
    assert np.array_equal(new, old)
    names = sorted(p.name for p in (DATA / runs.SNAPSHOTS).iterdir())
    assert names == sorted(p.name for p in (out / runs.SNAPSHOTS).iterdir())
    for name in names:
        with np.load(DATA / runs.SNAPSHOTS / name) as a, np.load(out / runs.SNAPSHOTS / name) as b:
            # the snapshot format added its format_version since; every older key is kept
            assert set(b.files) - set(a.files) == {"format_version"}
            for key in a.files:
                if key == "meta":
                    ma, mb = json.loads(str(a[key])), json.loads(str(b[key]))
                    ma.pop("version"), mb.pop("version")
                    assert ma == mb, name
                else:
                    assert np.array_equal(a[key], b[key]), (name, key)


def test_simple_shear_tilt_is_the_strain_and_contacts_the_nearest_images(packed):
    """Simple shear at constant p to gamma = 2.2 (two flips of a square cell): the tilt
    equals the strain (t + flips Lx - t0 = gamma Ly0), |t| <= Lx / 2, and the engine's
    contacts are exactly the touching pairs a brute-force search over 25 images finds."""
    asm = packed.select([0])
    stage = SimpleShear(strain=2.2, increment=2e-4)
    seen = []

    def look(k, state, summary):
        seen.append((k, jax.device_get((state.tilt, state.flips, state.box, state.box0,
                                        state.tilt0, state.position, state.neighbors.idx,
                                        state.normal_force))))

    res = run(stage, asm, [Callback(lambda k, *a: k % 1375 == 0 and look(k, *a),
                                    every_steps=1375)])
    assert res.step == 11000
    flips = set()
    for k, (tilt, fl, box, box0, tilt0, pos, idx, fn) in seen:
        lx, ly = float(box[0, 0]), float(box[0, 1])
        gamma = (float(tilt[0]) + int(fl[0]) * lx - float(tilt0[0])) / float(box0[0, 1])
        # the tilt is computed from the step count: exact but for one rounding of each term
        assert gamma == pytest.approx(k * 2e-4, rel=1e-12, abs=1e-14)
        assert abs(float(tilt[0])) <= 0.5 * lx * (1 + 1e-12)
        flips.add(int(fl[0]))
        h = np.array([[lx, float(tilt[0])], [0.0, ly]])
        r = np.asarray(res.run.host_params.radius[0])
        n = r.size
        s = np.asarray(pos[0], np.float64)
        touching = set()
        for i in range(n):
            d = s[i + 1:] - s[i]
            best = np.full(n - i - 1, np.inf)
            for kx, ky in itertools.product(range(-2, 3), repeat=2):
                x = (d + np.array([kx, ky])) @ h.T
                best = np.minimum(best, np.hypot(x[:, 0], x[:, 1]))
            for j in np.nonzero(best < r[i] + r[i + 1:])[0]:
                touching.add((i, i + 1 + int(j)))
        # the engine's touching pairs: its list's pairs at the branch vectors of its minimum
        # image (what the force and the snapshot use); those with fn > 0 are among them (a
        # touching pair that separates fast has fn clipped to 0 by its dashpot)
        pairs = np.asarray(idx[0])
        branch, _ = neighbors.host_branches(s, np.asarray(box[0]), pairs, float(tilt[0]))
        valid = pairs[0] < n
        dist = np.hypot(branch[:, 0], branch[:, 1])
        near = valid & (dist < r[np.minimum(pairs[0], n - 1)] + r[np.minimum(pairs[1], n - 1)])
        engine = {(int(a), int(b)) for a, b in zip(pairs[0][near], pairs[1][near], strict=True)}
        assert engine == touching, k
        loaded = {(int(a), int(b)) for a, b, f in zip(pairs[0], pairs[1], fn[0], strict=True)
                  if f > 0}
        assert loaded and loaded <= touching
    assert max(flips) >= 2


def test_the_servo_holds_each_assemblys_own_pressure(packed):
    """Three targets in one batch, biaxial and simple shear: each assembly's mean p over the
    second half of the run is within 5 % x (2e-4 / p0 if p0 < 2e-4) of its own p0 and every
    row within 20 % (the protocol tests' servo bounds, tests/dem_support.py, at the paper's
    p0). The servo is proportional, so it lags the dilatancy it compensates by rate / gain,
    and its gain is in proportion to p0 (engine.SERVO_PRESSURE: against the period-2
    oscillation of a low-p0 servo): its relative error grows as 1 / p0 below 2e-4 (measured
    at this increment, 10x the paper's: 1-3 % at 2e-4 and 4e-4, 6.7 % mean at 1e-4).
    A servo on one shared target would miss two of them by 50 % and 100 %."""
    for stage in (Biaxial(strain=0.01, increment=1e-5), SimpleShear(strain=0.01, increment=1e-5)):
        hist = History(every_steps=50)
        res = run(stage, packed, [hist])
        rows = hist.table
        late = rows[rows[:, runs.column("path_strain")] >= 0.005]
        for a, p0 in enumerate(PRESSURES):
            err = late[late[:, 0] == a, runs.column("p")] / p0 - 1
            bound = 0.05 * max(1.0, 2e-4 / p0)
            assert abs(err.mean()) < bound and np.max(np.abs(err)) < 0.2, (stage.name, a)
        assert np.array_equal(res.assemblies.pressure, PRESSURES)


def test_cyclic_stress_reverses_at_each_reversal(packed):
    """Cyclic simple shear (tau/p) and cyclic biaxial loading (q/p), +-1 % for two cycles:
    the stress ratio has the sign of the strain at each reversal (biaxial: q > 0 in
    compression; simple shear: s12 < 0 for gamma > 0, compression positive), and the run
    ends after its cycles with the signed strain back at 0 and the path at 8 A."""
    asm = packed.select([0])
    for stage, col, sign in ((SimpleShear(cycles=2, amplitude=0.01, increment=1e-4),
                              "tau_over_p", -1),
                             (Biaxial(cycles=2, amplitude=0.01, increment=1e-4), "q_over_p", 1)):
        hist = History(every_steps=100)
        res = run(stage, asm, [hist])
        rows = hist.table
        assert res.step == 800
        strain, path = rows[:, runs.column("strain")], rows[:, runs.column("path_strain")]
        assert path[-1] == pytest.approx(0.08) and strain[-1] == pytest.approx(0, abs=1e-12)
        ratio = rows[:, runs.column(col)]
        for turn in (0.01, 0.03, 0.05, 0.07):  # +A, -A, +A, -A
            k = np.argmin(np.abs(path - turn))
            assert strain[k] != 0 and np.sign(ratio[k]) == sign * np.sign(strain[k]), (
                stage.name, turn, ratio[k])


def test_zero_rate_strain_path_is_nve_and_conserves_momentum(packed):
    """A strain path of zero rate on both axes (no servo) is NVE: with no damping and no
    friction the total momentum stays at its start to round-off and the total energy
    (kinetic + sum fn^2 / 2 kn) to the second-order error of velocity Verlet (relative
    fluctuation ~ (omega dt)^2 / 8 with omega dt = 0.14 at dt = 0.1 t_c: 3e-3; bound 1e-2)."""
    asm = dataclasses.replace(packed.select([0]), friction=np.zeros(1), damping=np.zeros(1))
    rng = np.random.default_rng(0)
    v = rng.normal(size=asm.state.velocity.shape) * 1e-3
    v -= v.mean(axis=1, keepdims=True)
    asm = dataclasses.replace(asm, state=asm.state.set(velocity=jax.numpy.asarray(v)))
    stage = StrainPath((Segment(steps=600, rates=(0.0, 0.0, 0.0)),))
    energies, momenta = [], []

    def look(k, state, summary):
        mass = np.asarray(res_params.mass[0])
        vel = np.asarray(state.velocity[0])
        momenta.append((mass[:, None] * vel).sum(axis=0))
        fn = np.asarray(state.normal_force[0])
        energies.append(float(state.kinetic[0]) + float(np.sum(fn**2)) / 2)

    from granjax.dem import make_params

    res_params = make_params(SCENE, **asm.loading(), stage="shear")
    res = run(stage, asm, [Callback(look, every_steps=50)])
    assert res.step == 600
    box = np.asarray(res.assemblies.state.box[0])
    assert np.array_equal(box, np.asarray(asm.state.box[0]))
    p = np.array(momenta)
    scale = np.abs(np.asarray(res_params.mass[0])[:, None] * v[0]).sum()
    assert np.max(np.abs(p - p[0])) < 1e-12 * scale
    e = np.array(energies)
    assert np.max(np.abs(e / e[0] - 1)) < 1e-2


def test_stress_controlled_strain_path_reaches_its_target_from_both_sides(packed):
    """A strain path of zero rates with both sides stress-controlled brings sigma_xx and
    sigma_yy to each assembly's p0, from 4 p0 (expanding) and from p0 / 4 (compressing):
    within 2 % after 2,500 steps (the servo's error at rest is below 0.1 %). The gain scales
    with p0 (engine.SERVO_PRESSURE): at a fixed relative gain the low-p0 servo oscillates
    with period two and stalls at 0.75 p0."""
    asm = dataclasses.replace(packed.select([0, 0]), pressure=np.array([5e-5, 8e-4]))
    res = run(StrainPath((Segment(steps=2500, stress=(True, True)),)), asm)
    stress = np.asarray(res.assemblies.state.stress, np.float64)
    for a, p0 in enumerate((5e-5, 8e-4)):
        np.testing.assert_allclose(np.diag(stress[a]) / p0, 1, atol=0.02)


def test_isotropic_stage_follows_its_strain_exactly(packed):
    """Isotropic compression at 1e-4 per step to 1 %: both sides are L0 (1 - e)^n at the
    end (no servo), and the history's strain is 1 - (1 - e)^n."""
    asm = packed.select([1])
    stage = Isotropic(strain=0.01, increment=1e-4)
    hist = History(every_steps=25)
    res = run(stage, asm, [hist])
    n = res.step
    assert n == round(np.log(0.99) / np.log(1 - 1e-4))
    box0 = np.asarray(asm.state.box[0], np.float64)
    box = np.asarray(res.assemblies.state.box[0], np.float64)
    np.testing.assert_allclose(box, box0 * (1 - 1e-4) ** n, rtol=1e-12)
    assert hist.table[-1, runs.column("strain")] == pytest.approx(1 - (1 - 1e-4) ** n)
    assert hist.table[-1, runs.column("p")] > hist.table[0, runs.column("p")]


def test_an_inertial_number_series_is_one_batch(packed):
    """Three increments in one batch: each assembly stops at its own final step (the same
    strain), its history rows and I are its own (I in proportion to the increment)."""
    asm = packed.select([0, 0, 0])
    incs = (1e-4, 2e-4, 4e-4)
    hist = History(every_strain=2e-3)
    res = run(Biaxial(strain=0.02, increment=incs), asm, [hist])
    np.testing.assert_array_equal(np.asarray(res.assemblies.state.step), [200, 100, 50])
    np.testing.assert_allclose(res.run.inertial / res.run.inertial[0], [1, 2, 4], rtol=1e-12)
    rows = hist.table
    for a in range(3):
        mine = rows[rows[:, 0] == a]
        np.testing.assert_allclose(mine[:, runs.column("strain")], np.arange(11) * 2e-3,
                                   atol=1e-15)


def test_resumed_simple_shear_is_bit_identical(packed, tmp_path):
    """A simple-shear run stopped after 150 steps and resumed from its checkpoint (read
    without an engine) writes the snapshots of the uninterrupted run, bit for bit."""
    from granjax import trajectory
    from granjax.dem import Checkpoints, Trajectory

    asm = packed.select([0, 2])
    stage = SimpleShear(strain=0.03, increment=1e-4)

    def recs():
        h, s = History(every_steps=50), Snapshots((0.0, 0.02, 0.03))
        return [h, s, Trajectory(0.005), Checkpoints(600, history=h, snapshots=s)]

    whole = run(stage, asm, recs(), out=tmp_path / "whole")
    run(stage, asm, recs(), out=tmp_path / "cut", stop_after_steps=150)
    ckpt = checkpoints.read(tmp_path / "cut" / runs.CHECKPOINT)
    assert int(np.asarray(ckpt.state.step)[0]) == 150
    assert stage_from_json(ckpt.info["stage"]) == stage
    again = run(None, None, recs(), out=tmp_path / "cut", resume=True)
    assert again.step == whole.step == 300
    for name in sorted(p.name for p in (tmp_path / "whole" / runs.SNAPSHOTS).iterdir()):
        with np.load(tmp_path / "whole" / runs.SNAPSHOTS / name) as a, \
                np.load(tmp_path / "cut" / runs.SNAPSHOTS / name) as b:
            for key in a.files:
                assert np.array_equal(a[key], b[key]), (name, key)
    a = runs.read_history(tmp_path / "whole" / runs.HISTORY)
    b = runs.read_history(tmp_path / "cut" / runs.HISTORY)
    assert np.array_equal(a, b)
    # the trajectory: a frame every 0.005 (7 per assembly), the resumed file cut at the
    # checkpoint and continued, frame for frame the uninterrupted one's; its frame at 0.02
    # is the snapshot at 0.02 (the same state, the same format)
    for k in range(2):
        name = trajectory.FOLDER + "/" + trajectory.trajectory_name(k)
        assert trajectory.frame_count(tmp_path / "whole" / name) == 7
        assert trajectory.frame_count(tmp_path / "cut" / name) == 7
        for i in range(7):
            fa = trajectory.frame_snapshot(tmp_path / "whole" / name, i)
            fb = trajectory.frame_snapshot(tmp_path / "cut" / name, i)
            for key in fa:
                assert np.array_equal(fa[key], fb[key]), (k, i, key)
        frame = trajectory.frame_snapshot(tmp_path / "whole" / name, 4)
        with np.load(tmp_path / "whole" / runs.SNAPSHOTS / runs.snapshot_name(k, 0.02)) as z:
            for key in ("box", "positions", "radii", "contacts", "shifts", "normal_force",
                        "tangential_force", "velocities"):
                assert np.array_equal(frame[key], z[key]), key


def test_a_callback_stops_the_run(packed):
    """A recorder returning True ends the run at that chunk."""
    calls = []
    res = run(Biaxial(strain=0.02), packed.select([0]),
              [Callback(lambda k, s, m: calls.append(k) or k >= 60, every_steps=30)])
    assert res.step == 60 and calls == [30, 60]


@pytest.mark.parametrize("make, message", [
    (lambda: Biaxial(), "strain = None"),
    (lambda: Biaxial(strain=0.1, cycles=2), "strain = 0.1 with cycles"),
    (lambda: SimpleShear(cycles=0, amplitude=0.01), "cycles = 0"),
    (lambda: SimpleShear(cycles=1), "amplitude = None"),
    (lambda: Biaxial(strain=0.1, increment=-1e-4), "increment"),
    (lambda: Isotropic(strain=0.1, increment=-1e-4), "sign of strain"),
    (lambda: Segment(steps=0), "steps = 0"),
    (lambda: Segment(steps=5, rates=(0.1, 0, 0)), "rates"),
    (lambda: StrainPath(()), "segments"),
])
def test_stages_refuse_bad_values(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_stages_round_trip_through_json():
    for stage in (Biaxial(strain=0.2), Biaxial(cycles=3, amplitude=0.01, increment=(1e-5, 2e-5)),
                  SimpleShear(strain=2.0, constant_volume=True), Isotropic(strain=-0.01,
                                                                           increment=-1e-4),
                  StrainPath((Segment(10, (1e-4, 0, 2e-4), (False, True)),
                              Segment(5, (0, 0, -2e-4))))):
        assert stage_from_json(stage.to_json()) == stage


def test_importing_the_engine_leaves_the_compile_cache_alone():
    """Only the commands (or an explicit granjax.compile_cache.configure()) turn JAX's
    persistent compilation cache on; importing granjax.dem does not."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    code = ("import jax, granjax.dem.driver, granjax.dem.loop; "
            "print(repr(jax.config.jax_compilation_cache_dir))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "None"


def test_shear_drag_damps_a_free_disk_as_exp_minus_gamma_t():
    """``Scene.shear_drag`` gamma: a disk with no contact keeps v0 exp(-gamma t) and
    omega0 exp(-gamma t) (the factor exp(-gamma dt) per step), to round-off; without it
    (the default) it keeps v0 and omega0 exactly."""
    from granjax.dem import assemble

    stage = StrainPath((Segment(steps=400, rates=(0.0, 0.0, 0.0)),))
    v0, w0 = np.array([3e-3, -1e-3]), 2e-3
    for gamma in (0.0, 0.05):
        scene = Scene(n_small=2, n_large=0, d_large=1.0, shear_drag=gamma)
        asm = assemble(scene, np.array([[[0.25, 0.25], [0.75, 0.75]]]), np.array([[20.0, 20.0]]),
                       velocity=np.array([[v0, -v0]]), spin=np.array([[w0, -w0]]))
        res = run(stage, asm)
        t = 400 * scene.dt()
        vel = np.asarray(res.assemblies.state.velocity[0])
        spin = np.asarray(res.assemblies.state.spin[0])
        want = np.exp(-gamma * t / scene.time_unit())
        np.testing.assert_allclose(vel, [v0 * want, -v0 * want], rtol=1e-12)
        np.testing.assert_allclose(spin, [w0 * want, -w0 * want], rtol=1e-12)
        if gamma == 0:
            assert np.array_equal(vel, [v0, -v0]) and np.array_equal(spin, [w0, -w0])


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf")])
def test_shear_drag_out_of_range_names_the_parameter(value):
    with pytest.raises(ValueError, match="shear_drag"):
        Scene(shear_drag=value)
