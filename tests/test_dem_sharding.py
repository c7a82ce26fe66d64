"""The batch sharded over devices: the layout changes no bit of the results or checkpoints.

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
SCRIPT = r"""
import json, shutil, sys
from pathlib import Path
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from granjax.dem import Scene, compact, shear
out = Path(sys.argv[1])
scene = Scene(initial_packing_fraction=0.5, compaction_gain=3e-4, compaction_max_rate=1e-4,
              kinetic_tolerance=1e-9, pressure_tolerance=1e-2, compaction_max_steps=100_000,
              increment=1e-5, strain=0.003, snapshot_strains=(0.002, 0.003)).with_disks(40)
packs = {d: compact(scene, (11, 12, 13), friction=(0.2, 0.5, 0.8), progress=False, devices=d)
         for d in (1, 2)}
same = all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(
    jax.tree_util.tree_leaves(packs[1].state), jax.tree_util.tree_leaves(packs[2].state)))
steps = [packs[d].compaction_steps.tolist() for d in (1, 2)]
shear(scene, packs[2], out=out / "base", progress=False, stop_after_steps=120, devices=2)
for d in (1, 2):
    shutil.copytree(out / "base", out / f"d{d}")
    shear(scene, None, out=out / f"d{d}", resume=True, progress=False, devices=d)
print(json.dumps({"devices": len(jax.devices()), "compaction_identical": bool(same),
                  "compaction_steps": steps}))
"""


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_sharded_and_unsharded_runs_are_identical(tmp_path):
    """Compaction on 1 and 2 devices, then one checkpoint (written by the sharded run at
    step 120) continued on 1 and on 2 devices: the compacted states, snapshots, history and
    final checkpoints are identical bit for bit. Each device runs its assemblies one after
    the other with the same compiled kernel of one assembly (the "map" layout of the CPU
    default), so XLA gives the same bits; no round-off tolerance is needed."""
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["devices"] == 2
    assert report["compaction_identical"], report
    assert report["compaction_steps"][0] == report["compaction_steps"][1]
    one, two = tmp_path / "d1", tmp_path / "d2"
    names = sorted(p.name for p in (one / "snapshots").iterdir())
    assert names == sorted(p.name for p in (two / "snapshots").iterdir())
    assert len(names) == 3 * 2  # 3 assemblies (no padding copy) x 2 strains
    for name in names:
        a, b = _arrays(one / "snapshots" / name), _arrays(two / "snapshots" / name)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}:{key}")
    assert (one / "history.csv").read_text() == (two / "history.csv").read_text()
    a, b = _arrays(one / "checkpoint.npz"), _arrays(two / "checkpoint.npz")
    assert a.keys() == b.keys()
    assert a["state.position"].shape[0] == 3
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
