"""Compile once: the DEM's compiled chunk is built once per stage kind and list shape, and a
reallocation to a shape already seen reuses it (no hidden recompilation)."""

import dataclasses

import numpy as np
import pytest

from granjax.compile_cache import CompileLog
from granjax.dem import Scene, compact, driver, neighbors, shear

SCENE = Scene(n_small=28, n_large=12, increment=1e-4, strain=0.02, snapshot_strains=(0.02,))


def _chunks(log):
    # the compiled chunk: "local" on one device, "padded" when sharded
    return log.count("local") + log.count("padded")


@pytest.fixture(scope="module")
def counted():
    with CompileLog() as log:
        packed = compact(SCENE, [5, 6], progress=False)
        after_compaction = _chunks(log)
        result = shear(SCENE, packed, progress=False, strain=0.004, snapshots=())
        after_shear = _chunks(log)
    return packed, result, after_compaction, after_shear


def test_compaction_and_shear_compile_their_chunk_once(counted):
    _, _, after_compaction, after_shear = counted
    # one kernel per stage kind; at most one regrowth each on the ladder
    assert 1 <= after_compaction <= 2
    assert 1 <= after_shear - after_compaction <= 2


def test_forced_reallocations_compile_once_per_new_shape(counted):
    packed, result, _, _ = counted
    scene = SCENE
    eng = driver.engine_for(scene, "biaxial")
    params = driver.make_params(scene, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    state = result.assemblies.state
    good = driver.spec_of_batch(state)
    tight = good._replace(pair_capacity=16)  # far too few pair slots: overflows at once
    shapes = {tight}
    with CompileLog() as log:
        st = driver.reallocate(eng, state, spec=tight, radius=params.radius)
        st = driver.advance(eng, st, params, 16, stage="test")  # overflow -> regrow -> rerun
        regrown = driver.spec_of_batch(st)
        shapes.add(regrown)
        first = _chunks(log)
        for _ in range(3):  # forced again: each regrowth lands on a rung of the ladder
            st = driver.reallocate(eng, st, spec=tight, radius=params.radius)
            st = driver.advance(eng, st, params, 16, stage="test")
            shapes.add(driver.spec_of_batch(st))
        forced = _chunks(log)
        for _ in range(3):  # a shape already compiled: nothing compiles
            st = driver.reallocate(eng, st, spec=regrown, radius=params.radius)
            st = driver.advance(eng, st, params, 16, stage="test")
    assert regrown.slots > tight.slots
    assert all(s.slots == neighbors.rung(s.slots) for s in shapes)  # on the ladder
    assert first <= 2  # the tight shape and the regrown one, each once
    assert forced <= len(shapes)  # once per distinct shape, however often it recurs
    assert _chunks(log) == forced


def test_ladder_is_fixed_and_tight():
    xs = range(1, 1 << 14)
    sizes = [neighbors.rung(x) for x in xs]
    assert all(s >= x for x, s in zip(xs, sizes, strict=True))
    assert all(s <= max(16, 1.0625 * x) for x, s in zip(xs, sizes, strict=True))
    assert all(neighbors.rung(s) == s for s in sizes)  # a rung is its own rung
    # 16 rungs per doubling above 16: 16 .. 2^14 holds 10 doublings
    assert len(set(sizes)) <= 16 * 10 + 1


def test_frictionless_kernel_matches_the_full_law_at_zero_friction():
    """The normal-only kernel is the full law at mu = 0 (there the tangential force is zero):
    the same trajectory to round-off."""
    scene = dataclasses.replace(SCENE, friction=0.0)
    packed = compact(scene, [3], progress=False)
    params = driver.make_params(scene, friction=np.zeros(1), normal_stiffness=np.ones(1),
                                stiffness_ratio=np.ones(1), stage="shear")
    out = []
    for frictionless in (False, True):
        eng = driver.engine_for(scene, "biaxial", frictionless=frictionless)
        st = packed.state.set(box0=packed.state.box)
        for _ in range(4):
            st = driver.advance(eng, st, params, 64, stage="test")
        out.append(st)
    # the same arithmetic for the normal forces; only signed zeros (0 * n_y) may differ
    np.testing.assert_array_equal(np.asarray(out[0].position), np.asarray(out[1].position))
    np.testing.assert_array_equal(np.asarray(out[0].stress), np.asarray(out[1].stress))
    assert not np.any(np.asarray(out[1].spin))


def test_run_until_ends_chunks_at_events_and_stops_on_request(counted):
    """The shared host loop: every event step is a chunk end seen by ``on_chunk``, chunks
    never exceed the chunk length, a true return value stops the loop there, and the state
    equals that of plain ``advance`` calls over the same stretches (bit for bit)."""
    packed, result, _, _ = counted
    eng = driver.engine_for(SCENE, "biaxial", chunk_length=64)
    params = driver.make_params(SCENE, friction=packed.friction,
                                normal_stiffness=packed.normal_stiffness,
                                stiffness_ratio=packed.stiffness_ratio, stage="shear")
    st0 = result.assemblies.state
    seen = []
    st, k = driver.run_until(eng, st0, params, 300, stage="test", start=0, events=[10, 150],
                             on_chunk=lambda k, s, summary: seen.append(
                                 (k, int(summary.step[0]))))
    ends = [e for e, _ in seen]
    assert k == 300 and ends[-1] == 300 and 10 in ends and 150 in ends
    assert all(b - a <= 64 for a, b in zip([0] + ends, ends, strict=False))
    step0 = int(np.asarray(st0.step)[0])
    assert all(s == step0 + e for e, s in seen)  # the summary is that chunk's state
    ref = st0
    for a, b in zip([0] + ends, ends, strict=False):
        ref = driver.advance(eng, ref, params, b - a, stage="test")
    np.testing.assert_array_equal(np.asarray(st.position), np.asarray(ref.position))
    stopped, k = driver.run_until(eng, st0, params, 300, stage="test",
                                  on_chunk=lambda k, s, summary: k >= 100)
    assert k == 128  # the first chunk end at or past 100


def test_fast_compaction_protocol_and_the_peer_one_are_selectable():
    from granjax.dem.scene import COMPACTION_PROTOCOLS

    peer = SCENE.with_compaction("peer")
    assert peer.compaction_time_step() == peer.dt_ratio and peer.compaction_preload == 1.0
    assert SCENE.with_compaction("fast") == SCENE  # the default
    assert set(COMPACTION_PROTOCOLS) == {"fast", "peer"}
    with pytest.raises(ValueError, match="compaction protocol"):
        SCENE.with_compaction("slow")
    packed = compact(peer, [5], progress=False)
    summary = packed.summary()[0]
    # at rest at p0 (the stopping test's tolerance), indentation measured geometrically
    assert abs(summary["pressure_over_target"] - 1) < peer.pressure_tolerance
    assert 0 < summary["mean_indentation_over_mean_radius"] < 0.01


def test_pressure_for_indentation_reaches_the_papers_measure():
    """The paper's compaction target (mean contact indentation 2e-4 of the mean radius) is
    met by the pressure found, within the requested tolerance, and the packings are at rest
    at that pressure."""
    from granjax.dem import pressure_for_indentation

    scene, packed = pressure_for_indentation(SCENE, [5, 6], 2e-4, tolerance=0.05,
                                             progress=False)
    rows = packed.summary()
    measured = np.mean([r["mean_indentation_over_mean_radius"] for r in rows])
    assert abs(measured / 2e-4 - 1) <= 0.05
    assert scene.pressure < SCENE.pressure  # at p0 = 2e-4 kn the overlaps are larger
    assert all(abs(r["pressure_over_target"] - 1) < scene.pressure_tolerance for r in rows)
    with pytest.raises(ValueError, match="indentation"):
        pressure_for_indentation(SCENE, [5], 0.0)
