"""DEM throughput: granjax (batch sizes, dtypes, neighbor format) beside LAMMPS, same scene.

Usage::

    python benchmarks/dem.py --quick --json              # a few minutes
    python benchmarks/dem.py --lmp /path/to/venv/bin/lmp  # with the LAMMPS peer
    python benchmarks/dem.py --scaling --plot scaling.png # cost against size and batch
    python benchmarks/dem.py --quick --baseline OLD_TREE --dtypes float64 --batches 8 \
        --steps 8192 --repeats 9 --json                   # this tree against another, paired

The batch is sharded over every JAX device, as in ``granjax shear`` (on CPU the script,
like the CLI, makes one host device per core before JAX starts, unless ``XLA_FLAGS``
already sets ``--xla_force_host_platform_device_count``; ``--devices N`` limits them).

What is measured (both sides the shear stage only, the same packing, increment and steps):

- granjax: one packing compacted to p = 2e-4 kn (frictionless, the scene's servo) is
  replicated over the batch; ``granjax.dem`` advances it with the library's own batch driver
  (the path ``granjax shear`` uses) for ``--steps`` steps of biaxial compression at
  ``--increment``. Compilation is timed separately (first chunk) and excluded.
  particle-steps/s = batch x disks x steps / wall seconds.
- LAMMPS (when ``--lmp`` is given): the same packing is written as a data file and run
  through ``gran/hooke/history`` with the peer's settings (``../shared/peers/lammps``:
  kt = kn, gamma_n = 1, gamma_t = 0.5, ``limit_damping``, ``fix deform/pressure`` with the
  x strain rate and the y servo) for the same steps; particle-steps/s = disks x steps /
  LAMMPS "Loop time". Serial (1 rank), ``mpirun -np 2``, and k serial runs at once
  (``--lammps-concurrent``, default one per core: the peer's best on k independent
  assemblies, their rates summed); every ratio is against the fastest of them. Contact
  history starts empty (a data file stores none), which changes the first steps only.

The last line of ``--json`` output is one JSON object: {"granjax": [...], "lammps": [...],
"ratio_batch8_float64", "ratio_batch8_float32"} (granjax's best at batch >= 8 in that dtype
over LAMMPS's best, the fastest of its configurations; null without LAMMPS), plus "ratios"
(every batch and dtype over LAMMPS's best), "memory" (bytes of state per assembly, the
compiled chunk's peak per assembly, the largest batch that fits 24 GiB) and, with
``--scaling``, "scaling" (time per step against disks and batch). The machine is shared: run
it on an idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _tree_from_argv(argv) -> Path:
    """The source tree granjax is imported from: ``--tree PATH`` (default: this one)."""
    for k, a in enumerate(argv):
        if a == "--tree" and k + 1 < len(argv):
            return Path(argv[k + 1]).resolve()
        if a.startswith("--tree="):
            return Path(a.split("=", 1)[1]).resolve()
    return ROOT


TREE = _tree_from_argv(sys.argv)
sys.path.insert(0, str(TREE))

from granjax import lammps  # noqa: E402  (numpy only: JAX is configured in main)

PEER = ROOT.parent / "shared" / "peers" / "lammps"


def _parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="1000 steps per setting")
    p.add_argument("--json", action="store_true", help="print one JSON line at the end")
    p.add_argument("--repeats", type=int, default=1,
                   help="time every setting and LAMMPS this many times, alternating; the "
                        "medians are reported (and the median of the per-repeat ratios)")
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--batches", type=int, nargs="+", default=None)
    p.add_argument("--dtypes", nargs="+", default=["float64", "float32"])
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--increment", type=float, default=1e-6)
    p.add_argument("--dt-ratio", type=float, default=0.05,
                   help="dt in sqrt(m_min/kn); 0.05 = the LAMMPS peer's")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--lmp", type=str, default=None, help="LAMMPS binary (peer's wheel)")
    p.add_argument("--mpirun", type=str, default=None, help="mpirun for the 2-rank run")
    p.add_argument("--lammps-concurrent", type=int, default=None,
                   help="also k serial LAMMPS runs at once (their rates summed: what a user "
                   "with k independent assemblies and k cores runs; default: the CPU count, "
                   "0 leaves it out)")
    p.add_argument("--devices", type=int, default=None,
                   help="shard over the first N JAX devices (default: all)")
    p.add_argument("--layout", default="auto", choices=("auto", "map", "vmap"),
                   help="the engine's batch layout (auto: map on CPU, vmap on accelerators)")
    p.add_argument("--scaling", action="store_true",
                   help="also time 676, 2704, 10816 disks (the packing tiled 1x1, 2x2, 4x4)")
    p.add_argument("--plot", type=Path, default=None, help="log-log PNG of --scaling")
    p.add_argument("--as-one-system", type=int, nargs="+", default=None, metavar="K",
                   help="also time K^2 copies as a batch on one device against the packing "
                        "tiled K x K as one system (the flat disjoint union's proxy), "
                        "alternately --repeats times")
    p.add_argument("--memory-budget-gib", type=float, default=24.0)
    p.add_argument("--distinct", action="store_true",
                   help="distinct packings (one compaction per seed, at the largest batch) "
                   "instead of one packing replicated: their lists rebuild at different steps")
    p.add_argument("--end-to-end", action="store_true",
                   help="also time granjax.dem.shear itself (snapshots, history, "
                   "checkpoints) on the same batches, beside the engine")
    p.add_argument("--json-out", type=Path, default=None,
                   help="write the rows so far to this JSON file after each configuration")
    p.add_argument("--tree", type=Path, default=None,
                   help="import granjax from this source tree (default: this script's)")
    p.add_argument("--baseline", type=Path, default=None,
                   help="another source tree (e.g. a worktree of an older commit): the engine "
                   "measurement (every --dtypes x --batches) in two worker processes, one "
                   "importing granjax from --tree (default this one), one from BASELINE, on "
                   "the packing each compacts (checked identical), timed alternately "
                   "--repeats times (order swapped each repeat); medians and the ratios "
                   "now / baseline (the ratio of medians and the median of the paired ratios)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def _packing(scene, seed):
    from granjax.dem import compact

    t0 = time.perf_counter()
    packed = compact(scene, [seed], progress=False)
    return packed, time.perf_counter() - t0


def _replicate(packed, batch: int, dtype: str):
    import jax
    import jax.numpy as jnp

    def rep(x):
        x = jnp.repeat(x, batch, axis=0)
        if jnp.issubdtype(x.dtype, jnp.floating):
            x = x.astype(dtype)
        return x

    return jax.tree_util.tree_map(rep, packed.state)


def _cast(state, dtype: str):
    import jax

    return jax.tree_util.tree_map(
        lambda x: x.astype(dtype) if np.issubdtype(x.dtype, np.floating) else x, state)


def _distinct(scene, batch: int, seed: int):
    """``batch`` distinct packings (seeds seed, seed + 1, ...), compacted together."""
    from granjax.dem import compact

    t0 = time.perf_counter()
    packed = compact(scene, [seed + k for k in range(batch)], progress=False)
    return packed, time.perf_counter() - t0


def _state_bytes(state) -> int:
    import jax

    return int(sum(x.nbytes for x in jax.tree_util.tree_leaves(state)))


def _engine_state(scene, packed, batch: int, dtype: str, steps: int, devices=None,
                  layout="auto", state=None):
    """(scene, engine, params, state after one compiled chunk, first chunk's seconds with
    compilation, rebuilds before it): the setting of :func:`bench_granjax`."""
    import dataclasses

    import jax

    from granjax.dem import driver

    sc = dataclasses.replace(scene, dtype=dtype)
    params = driver.make_params(sc, friction=np.full(batch, sc.friction),
                                normal_stiffness=np.ones(batch),
                                stiffness_ratio=np.ones(batch), stage="shear")
    from granjax.dem.integrator import with_rolling

    rolling = sc.rolling_friction > 0  # the scene's mu_r for every assembly
    eng = driver.engine_for(sc, "biaxial", devices=devices, layout=layout, rolling=rolling)
    if state is None:
        state = _replicate(packed, batch, dtype)
    elif state.position.dtype != np.dtype(dtype):
        state = _cast(state, dtype)
    state = with_rolling(state, rolling)
    state = state.set(box0=state.box)
    # the lists as the shear stage sizes them (granjax.dem.shear does the same)
    from granjax.dem.biaxial import stage_lists

    state = stage_lists(eng, state, params, steps * sc.increment)
    rebuilds0 = np.asarray(state.rebuilds).copy()
    t0 = time.perf_counter()
    state = driver.advance(eng, state, params, eng.chunk_length, stage="bench")
    jax.block_until_ready(state.position)
    return sc, eng, params, state, time.perf_counter() - t0, rebuilds0


def _timed(eng, state, params, steps: int):
    """(final state, wall seconds) of ``steps`` steps of the host loop from ``state``."""
    import jax

    from granjax.dem import driver

    t0 = time.perf_counter()
    state, _ = driver.run_until(eng, state, params, steps, stage="bench")
    jax.block_until_ready(state.position)
    return state, time.perf_counter() - t0


def bench_granjax(scene, packed, batch: int, dtype: str, steps: int, devices=None,
                  layout="auto", state=None) -> dict:
    import jax

    from granjax.dem import driver

    sc, eng, params, state, compile_s, rebuilds0 = _engine_state(
        scene, packed, batch, dtype, steps, devices, layout, state)
    rebuilds1 = np.asarray(state.rebuilds).copy()
    state, wall = _timed(eng, state, params, steps)
    # the same first chunk again, compiled: its time, to separate compilation from it
    t1 = time.perf_counter()
    jax.block_until_ready(driver.advance(eng, state, params, eng.chunk_length,
                                         stage="bench").position)
    chunk_s = time.perf_counter() - t1
    return {"batch": batch, "dtype": dtype, "neighbor_format": "OrderedSparse",
            "devices": len(eng.devices), "layout": eng.layout, "disks": int(sc.n_disks),
            "particle_steps_per_s": batch * sc.n_disks * steps / wall,
            "us_per_assembly_step": wall / steps / batch * 1e6,
            "wall_s": wall, "first_chunk_s_with_compile": compile_s,
            "compile_s": max(0.0, compile_s - chunk_s), "steps": steps,
            "pair_slots": int(state.history.shape[-1]),
            "rebuilds_per_assembly": float(np.mean(np.asarray(state.rebuilds) - rebuilds1)),
            "rebuilds_first_chunk": float(np.mean(rebuilds1 - rebuilds0)),
            "state_bytes_per_assembly": _state_bytes(state) // batch,
            "timed_after_steps": eng.chunk_length}


def bench_end_to_end(scene, packed, batch: int, dtype: str, steps: int, devices=None,
                     state=None) -> dict:
    """``granjax.dem.shear`` itself on the same batch (snapshots at half and all of the
    steps, history rows every 1e-3 of strain, checkpoints, into a temporary folder), after
    one untimed call that compiles: particle-steps/s of the whole call."""
    import dataclasses

    from granjax.dem import shear
    from granjax.dem.compaction import Assemblies

    sc = dataclasses.replace(scene, dtype=dtype)
    if state is None:
        state = _replicate(packed, batch, dtype)
    elif state.position.dtype != np.dtype(dtype):
        state = _cast(state, dtype)
    asm = Assemblies(sc, tuple(range(batch)), state, np.full(batch, sc.friction),
                     np.ones(batch), np.ones(batch), np.full(batch, -1))
    strain = steps * sc.increment
    with tempfile.TemporaryDirectory() as tmp:
        shear(sc, asm, strain=sc.increment * 16, snapshots=(), progress=False,
              devices=devices)
        t0 = time.perf_counter()
        shear(sc, asm, strain=strain, snapshots=(strain / 2, strain), out=Path(tmp) / "run",
              progress=False, devices=devices)
        wall = time.perf_counter() - t0
    return {"batch": batch, "dtype": dtype, "kind": "end_to_end", "steps": steps,
            "disks": int(sc.n_disks),
            "wall_s": wall, "particle_steps_per_s": batch * sc.n_disks * steps / wall}


def memory(scene, packed, dtype: str, budget_gib: float, devices=None, layout="auto") -> dict:
    """Bytes of state per assembly, the compiled chunk's peak per assembly (arguments, outputs
    and temporaries, from XLA's memory analysis at batch 8), and the largest batch within
    the budget (from the peak; on one device)."""
    import dataclasses

    import jax.numpy as jnp

    from granjax.dem import driver

    sc = dataclasses.replace(scene, dtype=dtype)
    b = 8
    params = driver.make_params(sc, friction=np.full(b, sc.friction), normal_stiffness=np.ones(b),
                                stiffness_ratio=np.ones(b), stage="shear")
    eng = driver.engine_for(sc, "biaxial", devices=1, layout=layout)
    state = _replicate(packed, b, dtype)
    per = _state_bytes(state) // b
    out = {"dtype": dtype, "disks": int(sc.n_disks), "state_bytes_per_assembly": per,
           "largest_batch_by_state": int(budget_gib * 2**30 // per)}
    try:
        ma = eng.chunk.lower(state, params, jnp.int32(1)).compile().memory_analysis()
        peak = (ma.argument_size_in_bytes + ma.output_size_in_bytes
                + ma.temp_size_in_bytes) / b
        out.update(peak_bytes_per_assembly=int(peak),
                   largest_batch_by_peak=int(budget_gib * 2**30 // peak))
    except Exception as e:  # memory analysis is backend-dependent
        out["memory_analysis_error"] = repr(e)
    return out


def _tiled(scene, packed, k: int):
    """The packing tiled k x k (k^2 N disks, the same periodic structure), small disks first
    as ``Scene.radii`` orders them; contact history starts empty."""
    import dataclasses

    import jax

    from granjax.dem import driver

    st = jax.tree_util.tree_map(lambda x: np.asarray(x[0]), packed.state)
    n = scene.n_disks
    radius = scene.radii()
    pos, vel, spin, rad = [], [], [], []
    for a in range(k):
        for b in range(k):
            pos.append((st.position + np.array([a, b])) / k)
            vel.append(st.velocity)
            spin.append(st.spin)
            rad.append(radius)
    pos, vel, spin, rad = map(np.concatenate, (pos, vel, spin, rad))
    order = np.argsort(rad, kind="stable")
    big = scene.with_disks(k * k * n)
    big = dataclasses.replace(big, n_small=int(np.sum(rad == rad.min())),
                              n_large=int(np.sum(rad != rad.min())))
    assert np.allclose(big.radii(), rad[order])
    params = driver.make_params(big, friction=np.full(1, big.friction), normal_stiffness=np.ones(1),
                                stiffness_ratio=np.ones(1), stage="shear")
    eng = driver.engine_for(big, "biaxial", devices=1)
    state = driver.init_batch(eng, pos[order][None], vel[order][None], spin[order][None],
                              (st.box * k)[None], params)
    return big, state


def scaling(scene, packed, steps: int, dtype: str, devices=None, layout="auto") -> list[dict]:
    """Time per step against the number of disks (batch 1, one device) and against the batch
    (676 disks, all devices)."""
    import dataclasses

    import jax

    rows = []
    for k in (1, 2, 4):
        big, state = _tiled(dataclasses.replace(scene, dtype=dtype), packed, k)
        state = jax.tree_util.tree_map(
            lambda x: x.astype(dtype) if np.issubdtype(x.dtype, np.floating) else x, state)
        r = bench_granjax(big, None, 1, dtype, max(200, steps // (k * k)), devices=1,
                          layout=layout, state=state)
        r["kind"] = "size"
        rows.append(r)
        print(f"scaling: {big.n_disks} disks {dtype}: {r['us_per_assembly_step']:.1f} us/step, "
              f"{r['pair_slots']} pair slots", file=sys.stderr)
    return rows


def as_one_system(scene, packed, ks, steps: int, dtypes, repeats: int, layout="auto") -> list[dict]:
    """The batch as one system, through its proxy: K^2 copies of the packing as a batch on one
    device (the engine's layout) against the packing tiled K x K as one system of K^2 N disks
    on one device (every operation of its step covers all the copies at once, as a flat
    disjoint union of K^2 assemblies would, without the union's per-pair cell gather and
    per-assembly reductions). Timed alternately ``repeats`` times, the order swapped each
    repeat; per assembly-step (the tiled system counted as K^2 assemblies)."""
    import dataclasses
    import statistics

    import jax

    rows = []
    for dtype in dtypes:
        sc = dataclasses.replace(scene, dtype=dtype)
        for k in ks:
            big, tiled = _tiled(sc, packed, k)
            tiled = jax.tree_util.tree_map(
                lambda x, d=dtype: x.astype(d) if np.issubdtype(x.dtype, np.floating) else x,
                tiled)
            walls = {"batch": [], "one_system": []}
            for r in range(repeats):
                order = ("batch", "one_system") if r % 2 == 0 else ("one_system", "batch")
                for which in order:
                    if which == "batch":
                        row = bench_granjax(sc, packed, k * k, dtype, steps, devices=1,
                                            layout=layout)
                        walls[which].append(row["us_per_assembly_step"])
                    else:
                        row = bench_granjax(big, None, 1, dtype, steps, devices=1,
                                            layout=layout, state=tiled)
                        walls[which].append(row["us_per_assembly_step"] / (k * k))
            ratios = [b / o for b, o in zip(walls["batch"], walls["one_system"], strict=True)]
            rows.append({"dtype": dtype, "copies": k * k, "disks": int(sc.n_disks),
                         "steps": steps, "repeats": repeats,
                         "us_per_assembly_step_batch": statistics.median(walls["batch"]),
                         "us_per_assembly_step_one_system": statistics.median(
                             walls["one_system"]),
                         "us_batch_repeats": walls["batch"],
                         "us_one_system_repeats": walls["one_system"],
                         "speedup_paired": statistics.median(ratios)})
            print(f"as one system: {k * k} copies {dtype}: batch "
                  f"{rows[-1]['us_per_assembly_step_batch']:.1f} us, one system "
                  f"{rows[-1]['us_per_assembly_step_one_system']:.1f} us per assembly-step "
                  f"(x{rows[-1]['speedup_paired']:.3f})", file=sys.stderr)
    return rows


def plot_scaling(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for dtype, mark in (("float64", "o-"), ("float32", "s--")):
        size = sorted((r for r in rows if r.get("kind") == "size" and r["dtype"] == dtype),
                      key=lambda r: r["disks"])
        if size:
            x = np.array([r["disks"] for r in size])
            y = np.array([r["us_per_assembly_step"] for r in size])
            a.loglog(x, y, mark, label=dtype)
            if dtype == "float64":
                a.loglog(x, y[0] * x / x[0], ":", color="0.5", label="linear")
        batch = sorted((r for r in rows if r.get("kind") == "batch" and r["dtype"] == dtype),
                       key=lambda r: r["batch"])
        if batch:
            x = np.array([r["batch"] for r in batch])
            y = np.array([r["batch"] * r["us_per_assembly_step"] for r in batch])
            b.loglog(x, y, mark, label=dtype)
    disks = min((r["disks"] for r in rows), default=0)
    for ax, xl, yl in ((a, "disks (batch 1, one device)", "wall per step (us)"),
                       (b, f"batch ({disks} disks, all devices)", "wall per batched step (us)")):
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    a.set_title("cost against size (slope 1 = linear)")
    b.set_title("cost against batch")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _lammps_data(path: Path, scene, packed) -> None:
    st = packed.state
    box = np.asarray(st.box[0], np.float64)
    r = np.asarray(scene.radii(), np.float64)
    lammps.write_data_file(path, box=box, positions=np.asarray(st.position[0], np.float64) * box,
                           diameters=2 * r, types=np.where(r == 0.5 * scene.d_small, 1, 2),
                           title="granjax packing", n_types=2)


_INPUT = """units lj
dimension 2
atom_style sphere
boundary p p p
comm_modify vel yes
read_data {data}
variable dtfac index {dtfac}
include {common}
pair_style gran/hooke/history ${{kn}} ${{kt}} ${{gn}} ${{gt}} ${{mu}} 1 limit_damping
pair_coeff * *
fix nve all nve/sphere disc
fix e2d all enforce2d
variable rx equal {increment}/${{dt}}
variable pt equal ${{p0}}-${{rx}}/10.0
fix biax all deform/pressure 1 x trate -${{rx}} y pressure/mean ${{pt}} 10.0 remap x
fix_modify biax press pvir
thermo {steps}
run {steps}
"""


def bench_lammps(args, scene, packed, steps: int) -> list[dict]:
    if not args.lmp:
        return []
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _lammps_data(tmp / "init.data", scene, packed)
        (tmp / "bench.in").write_text(_INPUT.format(
            data=tmp / "init.data", common=PEER / "common.in", dtfac=args.dt_ratio,
            increment=args.increment, steps=steps))
        modes = [("serial", 1)]
        mpirun = args.mpirun or shutil.which("mpirun", path=str(Path(args.lmp).parent))
        if mpirun:
            modes.append(("mpi2", 2))
        for mode, ranks in modes:
            run = lammps.run_lammps(["-in", str(tmp / "bench.in")], lmp=args.lmp, cwd=tmp,
                                    ranks=ranks, mpirun=mpirun, log=str(tmp / f"{mode}.log"))
            loop = run.loop_times()[0]
            out.append({"mode": mode, "ranks": ranks, "wall_s": loop,
                        "particle_steps_per_s": scene.n_disks * steps / loop})
        k = getattr(args, "lammps_concurrent", None)
        k = (os.cpu_count() or 1) if k is None else k
        if k >= 2:
            out.append(_lammps_concurrent(args, scene, tmp, steps, k))
    return out


def _lammps_concurrent(args, scene, tmp: Path, steps: int, k: int) -> dict:
    """k serial LAMMPS runs of the same input started at once (one per core): the rates of
    the k runs summed (each its own Loop time), the peer's throughput on k independent
    assemblies."""
    from concurrent.futures import ThreadPoolExecutor

    def one(c):
        return lammps.run_lammps(["-in", str(tmp / "bench.in")], lmp=args.lmp, cwd=tmp,
                                 log=str(tmp / f"serial_{c}.log")).loop_times()[0]

    with ThreadPoolExecutor(max_workers=k) as pool:
        loops = list(pool.map(one, range(k)))
    rates = [scene.n_disks * steps / t for t in loops]
    return {"mode": f"serial_x{k}", "ranks": 1, "concurrent": k, "wall_s": max(loops),
            "wall_s_each": loops, "particle_steps_per_s": float(sum(rates)),
            "particle_steps_per_s_each": rates}


def _scene(args):
    from granjax.dem import Scene

    scene = Scene(increment=args.increment, dt_ratio=args.dt_ratio).with_disks(args.disks)
    if args.quick:  # a faster (looser) compaction to the same p
        import dataclasses

        scene = dataclasses.replace(scene, compaction_gain=3e-4, compaction_max_rate=1e-4,
                                    pressure_tolerance=1e-2, kinetic_tolerance=1e-9)
    return scene


def _worker(args) -> int:
    """--baseline's worker: set up every setting, print one JSON "ready" line, then time
    ``run K`` (setting K, from the same state after its compiled first chunk) per stdin line
    until ``quit``, one JSON line each."""
    import hashlib

    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    import granjax

    scene = _scene(args)
    packed, compaction_s = _packing(scene, args.seed)
    configs = [(d, b) for d in args.dtypes for b in (args.batches or [8])]
    steps = args.steps or (1000 if args.quick else 10000)
    prepared = [_engine_state(scene, packed, b, d, steps, args.devices, args.layout)
                for d, b in configs]
    pos = np.ascontiguousarray(np.asarray(packed.state.position, np.float64))
    print(json.dumps({"ready": True, "granjax": granjax.__file__,
                      "packing_sha256": hashlib.sha256(pos.tobytes()).hexdigest(),
                      "compaction_s": compaction_s, "configs": configs,
                      "pair_slots": [int(p[3].history.shape[-1]) for p in prepared],
                      "first_chunk_s_with_compile": [p[4] for p in prepared],
                      "devices": len(jax.devices())}), flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        if cmd[0] == "save":  # the packing, for the parent's LAMMPS runs
            np.savez(cmd[1], position=np.asarray(packed.state.position, np.float64),
                     box=np.asarray(packed.state.box, np.float64))
            print(json.dumps({"saved": cmd[1]}), flush=True)
            continue
        k = int(cmd[1])
        sc, eng, params, state, _, _ = prepared[k]
        d, b = configs[k]
        cpu0 = time.process_time()
        end, wall = _timed(eng, state, params, steps)
        cpu = time.process_time() - cpu0
        print(json.dumps({"k": k, "dtype": d, "batch": b, "wall_s": wall, "steps": steps,
                          "particle_steps_per_s": b * sc.n_disks * steps / wall,
                          "cpu_s": cpu, "particle_steps_per_cpu_s": b * sc.n_disks * steps / cpu,
                          "rebuilds_per_assembly": float(np.mean(
                              np.asarray(end.rebuilds) - np.asarray(state.rebuilds))),
                          "load_average": os.getloadavg()}), flush=True)
    return 0


def _compare(args) -> int:
    """--baseline: the paired measurement of two source trees (see --baseline's help)."""
    import subprocess

    trees = {"now": (args.tree or ROOT).resolve(), "baseline": args.baseline.resolve()}
    fwd = ["--disks", str(args.disks), "--increment", str(args.increment),
           "--dt-ratio", str(args.dt_ratio), "--seed", str(args.seed),
           "--layout", args.layout, "--dtypes", *args.dtypes,
           "--batches", *[str(b) for b in (args.batches or [8])]]
    if args.steps:
        fwd += ["--steps", str(args.steps)]
    if args.quick:
        fwd.append("--quick")
    if args.devices:
        fwd += ["--devices", str(args.devices)]
    workers, ready = {}, {}
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    for name, tree in trees.items():  # one after the other: their set-up does not overlap
        w = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker",
                              "--tree", str(tree), *fwd], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True, env=env)
        workers[name] = w
        ready[name] = json.loads(w.stdout.readline())
        print(f"{name}: {ready[name]['granjax']} ready (pair slots "
              f"{ready[name]['pair_slots']})", file=sys.stderr)
    same = ready["now"]["packing_sha256"] == ready["baseline"]["packing_sha256"]
    configs = ready["now"]["configs"]
    times = {name: [[] for _ in configs] for name in trees}
    cpu_rates = {name: [[] for _ in configs] for name in trees}
    loads, lammps_runs = [], []
    tmp = Path(tempfile.mkdtemp(prefix="dem_bench_"))
    if args.lmp:
        import types

        workers["now"].stdin.write(f"save {tmp / 'packing.npz'}\n")
        workers["now"].stdin.flush()
        workers["now"].stdout.readline()
        with np.load(tmp / "packing.npz") as z:
            packed = types.SimpleNamespace(state=types.SimpleNamespace(
                position=z["position"], box=z["box"]))
        scene = _scene(args)
    for r in range(args.repeats):
        if args.lmp:  # the yardstick, once per repeat, before the pair
            lammps_runs.append(bench_lammps(args, scene, packed, args.steps or 1000))
            for row in lammps_runs[-1]:
                print(f"repeat {r} LAMMPS {row['mode']}: {row['particle_steps_per_s']:.3e} "
                      "particle-steps/s", file=sys.stderr)
        order = ("now", "baseline") if r % 2 == 0 else ("baseline", "now")
        for k in range(len(configs)):
            for name in order:
                w = workers[name]
                w.stdin.write(f"run {k}\n")
                w.stdin.flush()
                row = json.loads(w.stdout.readline())
                times[name][k].append(row["particle_steps_per_s"])
                cpu_rates[name][k].append(row["particle_steps_per_cpu_s"])
                loads.append(row["load_average"][0])
                print(f"repeat {r} {name:8s} {row['dtype']} batch {row['batch']}: "
                      f"{row['particle_steps_per_s']:.3e} particle-steps/s, "
                      f"{row['particle_steps_per_cpu_s']:.3e} per CPU s "
                      f"(load {row['load_average'][0]:.2f})", file=sys.stderr)
    for w in workers.values():
        w.stdin.write("quit\n")
        w.stdin.flush()
        w.wait()
    rows = []
    for k, (dtype, batch) in enumerate(configs):
        now, base = times["now"][k], times["baseline"][k]
        rows.append({"dtype": dtype, "batch": batch, "now_median": statistics.median(now),
                     "baseline_median": statistics.median(base),
                     "ratio_of_medians": statistics.median(now) / statistics.median(base),
                     "median_paired_ratio": statistics.median(
                         a / b for a, b in zip(now, base, strict=True)),
                     "paired_ratios": [a / b for a, b in zip(now, base, strict=True)],
                     "now": now, "baseline": base,
                     "cpu_now_median": statistics.median(cpu_rates["now"][k]),
                     "cpu_baseline_median": statistics.median(cpu_rates["baseline"][k]),
                     "cpu_median_paired_ratio": statistics.median(
                         a / b for a, b in zip(cpu_rates["now"][k], cpu_rates["baseline"][k],
                                               strict=True)),
                     "cpu_now": cpu_rates["now"][k], "cpu_baseline": cpu_rates["baseline"][k]})
        print(f"{dtype} batch {batch}: now {rows[-1]['now_median']:.3e}, baseline "
              f"{rows[-1]['baseline_median']:.3e} particle-steps/s; now / baseline "
              f"{rows[-1]['ratio_of_medians']:.3f} (paired {rows[-1]['median_paired_ratio']:.3f}); "
              f"per CPU second: paired {rows[-1]['cpu_median_paired_ratio']:.3f}",
              file=sys.stderr)
    lammps_rows = _medians(lammps_runs) if lammps_runs else []
    for row in rows:
        if lammps_rows:
            best = max(x["particle_steps_per_s"] for x in lammps_rows)
            row["now_over_lammps_best"] = row["now_median"] / best
            row["baseline_over_lammps_best"] = row["baseline_median"] / best
    for name, v in ready.items():  # the commit measured, not the machine's path
        v.pop("granjax")
        try:
            v["commit"] = subprocess.run(["git", "-C", str(trees[name]), "rev-parse", "--short",
                                          "HEAD"], capture_output=True, text=True,
                                         check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            v["commit"] = None
    result = {"compare": rows, "lammps": lammps_rows, "ready": ready, "same_packing": same,
              "repeats": args.repeats, "steps": args.steps or 1000,
              "load_average_during": [min(loads), max(loads)] if loads else None,
              "load_average_end": os.getloadavg()}
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


def main(argv=None) -> int:
    args = _parse(argv)
    if args.worker:
        return _worker(args)
    if args.baseline is not None:
        if args.repeats < 1:
            raise SystemExit(f"--repeats {args.repeats} is out of range (allowed: >= 1)")
        return _compare(args)
    from granjax.cli import use_host_devices

    use_host_devices()  # as granjax shear: one CPU device per core, before JAX starts
    import jax

    jax.config.update("jax_enable_x64", True)

    batches = args.batches or [1, 8, 32, 64]
    steps = args.steps or (1000 if args.quick else 10000)
    scene = _scene(args)
    packed, compaction_s = _packing(scene, args.seed)
    distinct = None
    if args.distinct:
        distinct, compaction_s = _distinct(scene, max(batches), args.seed)
    if args.repeats < 1:
        raise SystemExit(f"--repeats {args.repeats} is out of range (allowed: >= 1)")
    repeats_rows, repeats_lammps = [], []
    for _ in range(args.repeats):
        rows, lammps = _one_repeat(args, jax, scene, packed, distinct, batches, steps)
        repeats_rows.append(rows)
        repeats_lammps.append(lammps)
    rows, lammps = _medians(repeats_rows), _medians(repeats_lammps)
    best_lammps = max((r["particle_steps_per_s"] for r in lammps), default=None)

    def ratio(dtype):
        return _best_ratio(rows, lammps, dtype)

    def paired(dtype):
        each = [_best_ratio(r, lm, dtype)
                for r, lm in zip(repeats_rows, repeats_lammps, strict=True)]
        each = [x for x in each if x is not None]
        return statistics.median(each) if each else None

    ratios = [{"batch": r["batch"], "dtype": r["dtype"], "kind": r["kind"],
               "ratio": None if best_lammps is None else r["particle_steps_per_s"] / best_lammps}
              for r in rows]
    if best_lammps is not None:
        best_mode = max(lammps, key=lambda r: r["particle_steps_per_s"])["mode"]
        for r in ratios:
            print(f"granjax batch {r['batch']:3d} {r['dtype']} ({r['kind']}): "
                  f"{r['ratio']:.2f}x LAMMPS's best ({best_mode})", file=sys.stderr)
    mem = [memory(scene, packed, dtype, args.memory_budget_gib, layout=args.layout)
           for dtype in args.dtypes]
    result = {"granjax": rows, "lammps": lammps,
              "ratio_batch8_float64": ratio("float64"), "ratio_batch8_float32": ratio("float32"),
              "ratio_batch8_float64_paired": paired("float64"),
              "ratio_batch8_float32_paired": paired("float32"), "repeats": args.repeats,
              "ratios": ratios, "memory": mem,
              "disks": scene.n_disks, "steps": steps, "increment": args.increment,
              "dt_ratio": args.dt_ratio, "compaction_s": compaction_s,
              "device": str(jax.devices()[0]), "device_count": len(jax.devices()),
              "xla_flags": os.environ.get("XLA_FLAGS", ""),
              "load_average": os.getloadavg(),
              "lammps_note": None if args.lmp else "no --lmp given: LAMMPS not measured"}
    if args.scaling:
        size_rows = []
        for dtype in args.dtypes:
            size_rows += scaling(scene, packed, steps, dtype, args.devices, args.layout)
        result["scaling"] = size_rows + [r for r in rows if r["disks"] == scene.n_disks]
        if args.plot:
            plot_scaling(result["scaling"], args.plot)
    if args.as_one_system:
        result["one_system"] = as_one_system(scene, packed, args.as_one_system, steps,
                                             args.dtypes, args.repeats, args.layout)
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


def _best_ratio(rows: list[dict], lammps: list[dict], dtype: str) -> float | None:
    """The best granjax rate at batch >= 8 of ``dtype`` over the best LAMMPS rate (None
    without either)."""
    best = [r["particle_steps_per_s"] for r in rows
            if r["dtype"] == dtype and r["batch"] >= 8 and r["kind"] == "batch"]
    if not best or not lammps:
        return None
    return max(best) / max(r["particle_steps_per_s"] for r in lammps)


_MEDIAN_KEYS = ("particle_steps_per_s", "wall_s", "us_per_assembly_step", "over_engine")


def _medians(repeats: list[list[dict]]) -> list[dict]:
    """The rows of the first repeat with the medians over the repeats of their timings (the
    repeats list the same settings in the same order), each rate's values kept."""
    out = []
    for same in zip(*repeats, strict=True):
        row = dict(same[0])
        for k in _MEDIAN_KEYS:
            if k in row:
                row[k] = statistics.median(r[k] for r in same)
        row["particle_steps_per_s_repeats"] = [r["particle_steps_per_s"] for r in same]
        out.append(row)
    return out


def _one_repeat(args, jax, scene, packed, distinct, batches, steps):
    """Every granjax setting, then LAMMPS: (rows, lammps rows)."""
    rows = []
    for dtype in args.dtypes:
        for b in batches:
            state = None
            if distinct is not None:
                state = distinct.select(range(b)).state
            row = bench_granjax(scene, packed, b, dtype, steps, args.devices, args.layout,
                                state=state)
            row["kind"] = "batch"
            row["packings"] = "distinct" if distinct is not None else "replicated"
            rows.append(row)
            if args.end_to_end:
                e2e = bench_end_to_end(scene, packed, b, dtype, steps, args.devices,
                                       state=state)
                e2e["over_engine"] = e2e["particle_steps_per_s"] / row["particle_steps_per_s"]
                rows.append(e2e)
                print(f"granjax shear end to end, batch {b:3d} {dtype}: "
                      f"{e2e['particle_steps_per_s']:.3e} particle-steps/s "
                      f"({e2e['over_engine']:.2f} of the engine)", file=sys.stderr)
            if args.json_out is not None:
                args.json_out.parent.mkdir(parents=True, exist_ok=True)
                args.json_out.write_text(json.dumps({"granjax": rows, "steps": steps,
                                                     "device": str(jax.devices()[0])}) + "\n")
            print(f"granjax batch {b:3d} {dtype}: {row['particle_steps_per_s']:.3e} "
                  f"particle-steps/s ({row['devices']} devices, {row['layout']}; compile "
                  f"{row['compile_s']:.1f} s)", file=sys.stderr)
    lammps = bench_lammps(args, scene, packed, steps)
    for r in lammps:
        print(f"LAMMPS {r['mode']}: {r['particle_steps_per_s']:.3e} particle-steps/s",
              file=sys.stderr)
    return rows, lammps


if __name__ == "__main__":
    sys.exit(main())
