"""The batch sharded over devices: same results as unsharded, layout-free checkpoints.

JAX fixes its device count when it starts, so the runs with two CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``) are made in a subprocess.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# 3 assemblies over 2 devices: the batch is padded with a frozen copy (never in the outputs).
# The compaction and the first 120 steps of shearing run sharded and write the checkpoint;
# it is continued for 180 steps on 1 and on 2 devices.
SCRIPT = r"""
import json, shutil, sys
from pathlib import Path
import jax
jax.config.update("jax_enable_x64", True)
from granjax.dem import Scene, compact, shear
out = Path(sys.argv[1])
scene = Scene(initial_packing_fraction=0.5, compaction_gain=3e-4, compaction_max_rate=1e-4,
              kinetic_tolerance=1e-9, pressure_tolerance=1e-2, compaction_max_steps=100_000,
              increment=1e-5, strain=0.003, snapshot_strains=(0.002, 0.003)).with_disks(40)
packed = compact(scene, (11, 12, 13), friction=(0.2, 0.5, 0.8), progress=False, devices=2)
shear(scene, packed, out=out / "base", progress=False, stop_after_steps=120, devices=2)
for d in (1, 2):
    shutil.copytree(out / "base", out / f"d{d}")
    res = shear(scene, None, out=out / f"d{d}", resume=True, progress=False, devices=d)
print(json.dumps({"devices": len(jax.devices()), "batch": int(res.assemblies.size)}))
"""


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_sharded_and_unsharded_continuations_agree(tmp_path):
    """One checkpoint (written by the sharded run), continued on 1 and on 2 devices.

    Not bit for bit: each device runs its assemblies one after the other with a kernel of
    one assembly, but XLA compiles the sharded program's neighbor-list rebuild branch with
    different fusions (FMA contraction), so the first rebuild differs in the last bit
    (measured: identical over 256 steps without a rebuild; 4e-15 of the cell after 1024 steps
    with 5 rebuilds at increment 1e-4, 40 disks). Compared within round-off growth over this
    short horizon (180 steps, 1-2 rebuilds): positions to 1e-12 of the cell side, forces to
    1e-8 relative, the contact sets and the history's strains exactly. The checkpoints hold
    the 3 real assemblies only (no padding) and the same arrays (names, shapes, dtypes)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report == {"devices": 2, "batch": 3}
    one, two = tmp_path / "d1", tmp_path / "d2"
    names = sorted(p.name for p in (one / "snapshots").iterdir())
    assert names == sorted(p.name for p in (two / "snapshots").iterdir())
    assert len(names) == 3 * 2  # 3 assemblies (the padding copy is not written) x 2 strains
    for name in names:
        a, b = _arrays(one / "snapshots" / name), _arrays(two / "snapshots" / name)
        assert a.keys() == b.keys()
        np.testing.assert_array_equal(a["contacts"], b["contacts"], err_msg=name)
        np.testing.assert_array_equal(a["shifts"], b["shifts"], err_msg=name)
        np.testing.assert_allclose(a["positions"], b["positions"], rtol=0, atol=1e-12 * 8)
        fmax = np.max(np.abs(a["normal_force"]))
        for key in ("normal_force", "tangential_force"):
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-8 * fmax, err_msg=name)
    h1 = np.loadtxt(one / "history.csv", delimiter=",", skiprows=1)
    h2 = np.loadtxt(two / "history.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(h1[:, :2], h2[:, :2])
    np.testing.assert_allclose(h1, h2, rtol=1e-8, atol=1e-14)
    a, b = _arrays(one / "checkpoint.npz"), _arrays(two / "checkpoint.npz")
    assert a.keys() == b.keys()
    assert a["state.position"].shape[0] == 3
    for key in a:
        assert a[key].shape == b[key].shape and a[key].dtype == b[key].dtype, key
    np.testing.assert_array_equal(a["state.step"], b["state.step"])
    np.testing.assert_allclose(a["state.position"], b["state.position"], rtol=0, atol=1e-12)


@pytest.mark.filterwarnings("ignore::FutureWarning")
def _assembly(state, a: int) -> dict:
    """Host copies of assembly ``a``: every per-disk and per-cell field, and the per-pair
    fields keyed by the (i, j) pairs of its list (independent of the list's padding)."""
    import jax

    out = {f: np.asarray(getattr(state, f)[a]) for f in
           ("position", "velocity", "spin", "force", "torque", "box", "stress", "step")}
    idx, n = np.asarray(state.neighbors.idx[a]), state.position.shape[1]
    valid = (idx[0] < n) & (idx[1] < n)
    out["pairs"] = idx[:, valid]
    for f in ("history", "normal_force", "tangential_force"):
        out[f] = np.asarray(getattr(state, f)[a])[valid]
    jax.block_until_ready(state.position)
    return out


def test_vmap_layout_matches_map_layout():
    """The accelerator layout (all assemblies step together, vmap) and the CPU layout (one
    after the other) run the same physics: over 300 steps with rebuilds and a frozen
    assembly (an error set by hand), positions agree to 1e-12 of the cell (the vmapped
    reductions sum in another order), the frozen one is left exactly as it was (its pairs
    and their springs; a regrown list may pad them into more slots). In the vmap layout
    every active assembly adopts the lists rebuilt when any one asks, so it rebuilds at
    least as often."""
    from granjax.dem import Scene, driver, random_mixture

    scene = Scene(increment=1e-4, initial_packing_fraction=0.5).with_disks(40)
    mixes = [random_mixture(scene, s) for s in (1, 2, 3)]
    pos = np.stack([m[0] for m in mixes])
    box = np.array([[m[1], m[1]] for m in mixes])
    vel = np.random.default_rng(0).normal(scale=0.01, size=(3, 40, 2))
    params = driver.make_params(scene, friction=np.full(3, 0.5), normal_stiffness=np.ones(3),
                                stiffness_ratio=np.ones(3), stage="compaction")
    out = {}
    for layout in ("map", "vmap"):
        eng = driver.engine_for(scene, "isotropic", devices=1, layout=layout, chunk_length=100)
        assert eng.layout == layout
        state = driver.init_batch(eng, pos, vel, np.zeros((3, 40)), box, params)
        state = state.set(done=state.done.at[1].set(True))
        start = _assembly(state, 1)
        for _ in range(3):
            state = driver.advance(eng, state, params, 100, stage="test")
        frozen = _assembly(state, 1)
        assert start.keys() == frozen.keys()
        for k in start:
            np.testing.assert_array_equal(start[k], frozen[k], err_msg=k)
        out[layout] = state
    assert np.all(np.asarray(out["map"].rebuilds)[[0, 2]] > 1)
    assert np.all(np.asarray(out["vmap"].rebuilds)[[0, 2]]
                  >= np.asarray(out["map"].rebuilds)[[0, 2]])
    np.testing.assert_allclose(np.asarray(out["map"].position),
                               np.asarray(out["vmap"].position), rtol=0, atol=1e-12)
