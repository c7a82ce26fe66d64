"""How many XLA operations one shear step executes, of which kinds, and what each costs.

Usage::

    python benchmarks/ops.py [--disks 676] [--batch 8] [--steps 2000] [--dtype float64] \\
        [--law linear|hertz [--modulus 200] [--tangential-law linear|mindlin]] \\
        [--rolling-friction MU_R] [--json OUT.json]

The quick benchmark's setting (``benchmarks/dem.py``: one packing compacted to p = 2e-4 kn,
replicated over the batch, biaxial shear at increment 1e-6, dt = 0.05 sqrt(m_min/kn), the
engine's own chunks and layout, one device). How the operations are counted:

- executed: ``jax.profiler`` traces ``--steps`` steps after a compiled chunk; every event of
  XLA's CPU runtime that runs one operation (a fusion, a copy, a scatter, a library call) is
  counted, the wrappers of loops and conditionals and the runtime's own executor events
  left out, and divided by the assembly-steps (batch × steps). Their durations summed over
  the runtime's threads give the operations' time per assembly-step, against the wall time of
  the same steps traced (tracing slows every operation) and untraced (run first).
- compiled: the instructions of the optimized HLO of the engine's chunk in the body of its
  step loop (the ``while`` whose body holds the most fusions), by opcode.

Prints one table and, with ``--json``, writes the numbers (``io.atomic_write_json``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import importlib.util
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: Profiler events that are not one operation: the runtime's executor and loop wrappers.
_NOT_OPS = re.compile(r"^(ThunkExecutor|while|conditional|call|Pjit|PjRt|\$)")


def _dem_benchmark():
    """benchmarks/dem.py as a module (its packing and engine helpers)."""
    spec = importlib.util.spec_from_file_location("bench_dem", ROOT / "benchmarks" / "dem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def kind(name: str) -> str:
    """The kind of an operation from its HLO name (``add_multiply_fusion.3`` -> fusion)."""
    base = re.sub(r"\.\d+$", "", name)
    for k in ("scatter", "gather", "dynamic-update-slice", "dynamic_update_slice", "copy",
              "ynn", "sort", "reduce"):
        if k in base:
            return {"dynamic_update_slice": "dynamic-update-slice"}.get(k, k)
    return "fusion" if "fusion" in base else "other"


def executed(trace_dir: str) -> tuple[collections.Counter, collections.Counter]:
    """(count, nanoseconds) by kind of every operation event in a jax.profiler trace."""
    from jax._src.lib import _profile_data

    path = glob.glob(trace_dir + "/**/*.xplane.pb", recursive=True)[0]
    data = _profile_data.ProfileData.from_file(path)
    count, ns = collections.Counter(), collections.Counter()
    for plane in data.planes:
        if not plane.name.startswith("/host:CPU"):
            continue
        for line in plane.lines:
            if line.name.startswith("python") or "PjRtCpuClient" in line.name:
                continue
            for ev in line.events:
                if _NOT_OPS.match(ev.name):
                    continue
                k = kind(ev.name)
                count[k] += 1
                ns[k] += ev.duration_ns
    return count, ns


def compiled(hlo: str) -> collections.Counter:
    """Opcodes of the instructions in the body of the chunk's step loop (the while body with
    the most fusions)."""
    bodies = set(re.findall(r"body=%([\w.\-]+)", hlo))
    best = collections.Counter()
    for comp in re.split(r"\n(?=\S.*\{\n)", hlo):
        name = re.match(r"%?([\w.\-]+)", comp.strip())
        if not name or name.group(1) not in bodies:
            continue
        ops = collections.Counter()
        for line in comp.split("\n")[1:]:
            m = re.search(r"=\s*\S+\s+([\w\-]+)\(", line)
            if m and m.group(1) not in ("parameter", "get-tuple-element", "tuple", "constant",
                                        "bitcast"):
                ops[m.group(1)] += 1
        if ops["fusion"] > best["fusion"]:
            best = ops
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--law", default="linear", choices=("linear", "hertz"))
    p.add_argument("--modulus", type=float, default=200.0, help="the Hertz law's E")
    p.add_argument("--tangential-law", default="linear", choices=("linear", "mindlin"))
    p.add_argument("--rolling-friction", type=float, default=0.0,
                   help="> 0: with the rolling part")
    args = p.parse_args(argv)
    if args.steps < 1 or args.batch < 1:
        raise SystemExit("--steps and --batch must be >= 1")
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from granjax.dem import Scene, driver

    bench = _dem_benchmark()
    scene = Scene(increment=1e-6, dt_ratio=0.05).with_disks(args.disks)
    packed, _ = bench._packing(scene, args.seed)  # compacted under the linear law, as laws.py
    scene = dataclasses.replace(
        scene, law=args.law, modulus=args.modulus if args.law == "hertz" else None,
        tangential_law=args.tangential_law, rolling_friction=args.rolling_friction)
    sc, eng, params, state, _, _ = bench._engine_state(scene, packed, args.batch, args.dtype,
                                                        args.steps, devices=1)
    hlo = eng.chunk.lower(state, params, jnp.int32(eng.chunk_length)).compile().as_text()
    body = compiled(hlo)
    t0 = time.perf_counter()  # the wall time untraced (tracing slows every operation)
    end, _ = driver.run_until(eng, state, params, args.steps, stage="ops")
    jax.block_until_ready(end.position)
    wall = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        jax.profiler.start_trace(tmp)
        t0 = time.perf_counter()
        end, _ = driver.run_until(eng, state, params, args.steps, stage="ops")
        jax.block_until_ready(end.position)
        traced = time.perf_counter() - t0
        jax.profiler.stop_trace()
        ran = int(np.min(np.asarray(end.step) - np.asarray(state.step)))
        if ran != args.steps:
            raise SystemExit(f"the engine ran {ran} steps of {args.steps}")
        count, ns = executed(tmp)
    asm_steps = args.batch * args.steps
    total = sum(count.values())
    rows = {k: {"per_assembly_step": count[k] / asm_steps,
                "us_per_assembly_step": ns[k] / 1e3 / asm_steps,
                "us_each": ns[k] / 1e3 / count[k]} for k in sorted(count, key=count.get,
                                                                     reverse=True)}
    doc = {"disks": args.disks, "batch": args.batch, "steps": args.steps, "dtype": args.dtype,
           "law": args.law, "tangential_law": args.tangential_law,
           "rolling_friction": args.rolling_friction,
           "layout": eng.layout if hasattr(eng, "layout") else None,
           "executed_per_assembly_step": total / asm_steps,
           "op_us_per_assembly_step": sum(ns.values()) / 1e3 / asm_steps,
           "wall_us_per_assembly_step": wall * 1e6 / asm_steps,
           "traced_wall_us_per_assembly_step": traced * 1e6 / asm_steps,
           "by_kind": rows, "compiled_step_body": dict(body.most_common())}
    print(f"{args.disks} disks, batch {args.batch}, {args.dtype}, {args.steps} steps "
          f"(traced): {doc['executed_per_assembly_step']:.0f} operations executed per "
          f"assembly-step, {doc['op_us_per_assembly_step']:.1f} µs of operation time "
          f"(all threads) against {doc['traced_wall_us_per_assembly_step']:.1f} µs wall "
          f"traced, {doc['wall_us_per_assembly_step']:.1f} µs untraced")
    print("| kind | per assembly-step | µs each | µs per assembly-step |")
    print("|---|---|---|---|")
    for k, r in rows.items():
        print(f"| {k} | {r['per_assembly_step']:.1f} | {r['us_each']:.2f} | "
              f"{r['us_per_assembly_step']:.1f} |")
    print("compiled step loop body:", ", ".join(f"{k} {v}" for k, v in body.most_common()))
    if args.json is not None:
        from granjax import io

        io.atomic_write_json(args.json, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
