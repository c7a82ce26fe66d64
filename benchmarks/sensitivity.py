"""What a derivative through the DEM costs: a jvp and a vjp against the plain run, wall time
and peak memory, each in its own process.

Usage::

    python benchmarks/sensitivity.py [--disks 676] [--batch 8] [--steps 1000 2000] \\
        [--chunk 100] [--repeats 3] [--json OUT.json]

One compaction of ``--batch`` mixtures (``granjax shear``'s, written to a scratch folder),
then for each horizon in ``--steps``: the wall times in one process (every mode compiled by an
untimed run of two chunks, then ``--repeats`` rounds timing each mode once, the order rotated;
each mode's ratio to the plain run of its round, the median over the rounds), and the peak
resident memory (``ru_maxrss``) of one fresh process per mode (its mode compiled and run
once at the horizon):

- ``plain``: the shear stage as ``granjax shear`` runs it (the engine's chunks, lists rebuilt
  where needed);
- ``fixed``: the same steps in the derivatives' chunks (lists fixed inside a chunk, rebuilt
  between chunks), no tangent;
- ``jvp``: forward mode along the friction coefficient (one tangent), q/p;
- ``jvp7``: forward mode along all seven parameters at once;
- ``vjp``: reverse mode, q/p with respect to the seven parameters, the positions and the
  radii (one backward sweep).

Float64, biaxial, increment 1e-6, friction 0.5, on one device (``--devices 1``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODES = ("plain", "fixed", "jvp", "jvp7", "vjp")
PARAMETERS = ("friction", "kn", "kt_ratio", "damping", "tangential-damping", "pressure",
              "increment")


def _child(args) -> dict:
    import resource
    import time

    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from granjax import packings, sensitivity
    from granjax.dem import Biaxial, Scene, loop

    scene = Scene(increment=1e-6).with_disks(args.disks)
    files = [p for _, p in packings.strain_zero_files(Path(args.packings))]
    asm = packings.from_snapshots(scene, files)
    stage = Biaxial(increment=1e-6, strain=0.5)
    eng, params, state, _, _ = loop.prepare(stage, asm, chunk_length=args.chunk, devices=1)
    params = params._replace(final_step=jnp.full_like(params.final_step, -1))
    state, params = jax.device_put((state, params), jax.devices()[0])
    mode, steps, chunk = args.mode, args.steps, args.chunk

    def once(mode, n):
        if mode == "plain":
            s = state
            for _ in range(n // chunk):
                s = loop.advance(eng, s, params, chunk, stage="plain")
            jax.block_until_ready(s.position)
            return
        if mode == "fixed":
            x0 = sensitivity.base_inputs(state, params, ("friction",))
            sensitivity._primal(eng, state, params, x0, x0, [n], chunk, ("q_over_p",),
                                sensitivity._float_fields(state), "bench")
            return
        wrt = {"jvp": ("friction",), "jvp7": PARAMETERS,
               "vjp": PARAMETERS + ("position", "radius")}[mode]
        sensitivity.derivatives_of(eng, state, params, wrt, ("q_over_p",), [n],
                                   mode="reverse" if mode == "vjp" else "forward",
                                   chunk=chunk, check=False)

    modes = MODES if mode == "all" else (mode,)
    for m in modes:
        once(m, 2 * chunk)  # the compiles (a chunk, the rebuild between two)
    if mode != "all":  # the memory of one mode
        once(mode, steps)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        return {"mode": mode, "steps": steps, "peak_rss_bytes": rss}
    walls = {m: [] for m in modes}
    for r in range(args.repeats):
        for m in modes[r % len(modes):] + modes[:r % len(modes)]:
            t0 = time.perf_counter()
            once(m, steps)
            walls[m].append(time.perf_counter() - t0)
    ratios = {m: statistics.median(np.asarray(walls[m]) / np.asarray(walls["plain"]))
              for m in modes}
    return {"steps": steps, "walls": walls, "wall": {m: statistics.median(walls[m])
                                                     for m in modes},
            "wall_ratio": ratios}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, nargs="+", default=[1000, 2000])
    p.add_argument("--chunk", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--packings", type=str, default=None, help=argparse.SUPPRESS)
    p.add_argument("--mode", type=str, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.mode is not None:  # a child: one mode, one horizon
        args.steps = args.steps[0]
        print(json.dumps(_child(args)))
        return 0
    if any(s % args.chunk for s in args.steps):
        raise SystemExit("--steps must be multiples of --chunk")
    env = {**os.environ, "GRANJAX_COMPILE_CACHE": "0"}
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "granjax", "shear", "--disks", str(args.disks),
                        "--assemblies", str(args.batch), "--strain", "1e-5", "--snapshots",
                        "0", "--devices", "1", "--quiet", "--no-compile-cache", "--out", tmp],
                       check=True, cwd=ROOT, env=env)
        def child(mode, steps):
            out = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), "--mode", mode,
                 "--packings", tmp, "--steps", str(steps), "--chunk", str(args.chunk),
                 "--disks", str(args.disks), "--repeats", str(args.repeats)],
                check=True, capture_output=True, text=True, cwd=ROOT, env=env)
            return json.loads(out.stdout.strip().splitlines()[-1])

        for steps in args.steps:
            timing = child("all", steps)
            memory = {m: child(m, steps)["peak_rss_bytes"] for m in MODES}
            for m in MODES:
                row = {"mode": m, "steps": steps, "wall": timing["wall"][m],
                       "walls": timing["walls"][m], "wall_ratio": timing["wall_ratio"][m],
                       "peak_rss_bytes": memory[m],
                       "memory_ratio": memory[m] / memory["plain"]}
                results.append(row)
                print(f"{steps:6d} steps  {m:6s} wall {row['wall']:8.2f} s (x"
                      f"{row['wall_ratio']:.2f})  peak RSS {memory[m] / 2**20:6.0f} MiB (x"
                      f"{row['memory_ratio']:.2f})", flush=True)
    if args.json is not None:
        sys.path.insert(0, str(ROOT))
        from granjax import io

        io.atomic_write_json(args.json, {"disks": args.disks, "batch": args.batch,
                                         "chunk": args.chunk, "repeats": args.repeats,
                                         "dtype": "float64", "devices": 1,
                                         "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
