"""Compilation: what a small job compiles, and what one DEM kernel costs to compile.

1. The small job ``granjax shear --assemblies 2 --disks 676 --increment 1e-5 --strain 0.002
   --snapshots 0.002 --quiet`` (compaction, then 200 shear steps) as a user runs it, in a
   subprocess with an empty persistent compilation cache, then again with the cache it left:
   wall seconds, XLA compilations (``JAX_LOG_COMPILES``) and seconds spent compiling.
2. The compiled chunk of each stage kind (compaction, shear) at batch 8 on the host devices,
   ``jax.jit(f).lower(...).compile()`` timed with the persistent cache off (median of
   ``--repeats``).

Usage::

    python benchmarks/compile.py [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

JOB = ["shear", "--assemblies", "2", "--disks", "676", "--increment", "1e-5", "--strain",
       "0.002", "--snapshots", "0.002", "--quiet"]
COMPILED = re.compile(r"Finished XLA compilation of (.+) in ([0-9.eE+-]+) sec")


def small_job(cache: Path, out: Path) -> dict:
    env = dict(os.environ, JAX_LOG_COMPILES="1", XDG_CACHE_HOME=str(cache))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "granjax.cli", *JOB, "--out", str(out)],
                          env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    found = COMPILED.findall(proc.stderr + proc.stdout)
    chunk = [float(s) for name, s in found if name in ("jit(padded)", "jit(local)")]
    return {"wall_s": wall, "compilations": len(found),
            "compile_s": sum(float(s) for _, s in found), "chunk_compiles": len(chunk),
            "chunk_compile_s": chunk}


def kernel_compile(repeats: int) -> list[dict]:
    os.environ["GRANJAX_COMPILE_CACHE"] = "0"
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from granjax.dem import Scene, compact, driver

    scene = Scene()
    packed = compact(scene, range(8), progress=False)
    rows = []
    for stage, control in (("compaction", "isotropic"), ("shear", "biaxial")):
        eng = driver.engine_for(scene, control, compaction=stage == "compaction",
                                frictionless=stage == "compaction")
        params = driver.make_params(scene, friction=packed.friction,
                                    normal_stiffness=packed.normal_stiffness,
                                    stiffness_ratio=packed.stiffness_ratio, stage=stage)
        times = []
        for _ in range(repeats):
            jax.clear_caches()  # else the in-memory cache returns the executable at once
            # placed as run_chunk places them (the batch split over the devices)
            state, prm = jax.device_put((packed.state, params), eng.sharding)
            lowered = eng.chunk.lower(state, prm, jnp.int32(1))
            t0 = time.perf_counter()
            lowered.compile()
            times.append(time.perf_counter() - t0)
        rows.append({"stage": stage, "batch": 8, "devices": len(eng.devices),
                     "compile_s": statistics.median(times), "all_s": times})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", action="store_true", help="print one JSON line at the end")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cold = small_job(Path(tmp) / "cache", Path(tmp) / "cold")
        warm = small_job(Path(tmp) / "cache", Path(tmp) / "warm")
    print(f"small job, empty cache: {cold['wall_s']:.1f} s wall, {cold['compilations']} "
          f"compilations, {cold['compile_s']:.1f} s compiling, the chunk "
          f"{cold['chunk_compiles']}x ({', '.join(f'{s:.2f}' for s in cold['chunk_compile_s'])}"
          f" s); warm cache: {warm['wall_s']:.1f} s wall", file=sys.stderr)
    kernels = kernel_compile(a.repeats)
    for k in kernels:
        print(f"{k['stage']} chunk (batch 8, {k['devices']} devices): "
              f"{k['compile_s']:.2f} s to compile", file=sys.stderr)
    doc = {"small_job_cold": cold, "small_job_warm": warm, "kernels": kernels,
           "load_average": os.getloadavg()}
    print(json.dumps(doc) if a.json else json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
