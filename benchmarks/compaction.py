"""Whether the compaction's batch waits for its slowest member: the batch's wall time against
what its members cost alone.

Usage::

    python benchmarks/compaction.py [--batches 8 64] [--singles 16] [--disks 676] \\
        [--devices 2] [--json OUT.json] [--plot OUT.png]

First ``--singles`` assemblies (seeds 0, 1, …) are each compacted alone on one device
(``granjax.dem.compact``, the scene's defaults, float64), each call after an untimed one of
the same seed that compiles it: the cost of one of its steps, c_i = wall / steps, and their
mean c. Then each batch of ``--batches`` (seeds 0 … B − 1) is compacted on ``--devices`` host
devices, after an untimed call that compiles it (the same batch, stopped after a few chunks):
its wall time W and its members' steps s_i (a member's steps in a batch differ from its steps
alone: the lists are sized for the batch, so the sums' rounding and the chaotic compaction
differ). The engine shards the batch in contiguous blocks, one per device, and on the CPU
each device runs its assemblies one after another, each in a ``while_loop`` that ends at its
own convergence. Three predictions of W, at c per step:

- ``device_sums``: converged assemblies cost nothing, each device pays for the sum of its own
  members' steps, the batch for the largest of these sums;
- ``lockstep``: every member runs until the slowest converges (a vmapped batch, as the
  accelerator layout runs it): the members per device times the slowest's steps;
- ``ideal``: every member's steps spread evenly over the devices;
- ``chunk_sync``: as ``device_sums``, but the devices wait for each other at the end of every
  chunk of the host loop (256 steps): each chunk costs the most members still running on one
  device (the preload phase's own convergence is not modelled: the steps counted as one run).

Reported per batch: W, the three predictions, the waste W / ideal − 1 and the steps of each
member. The figure draws the members' steps by device and the walls against the predictions.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _compact(scene, seeds, devices):
    from granjax.dem import compact

    t0 = time.perf_counter()
    packed = compact(scene, seeds, progress=False, devices=devices)
    return time.perf_counter() - t0, np.asarray(packed.compaction_steps, np.int64)


def _warm(scene, seeds, devices):
    """Compile the batch's engine: the same call stopped after its first chunks."""
    from granjax.dem import DEMError

    short = dataclasses.replace(scene, compaction_max_steps=512)
    try:
        _compact(short, seeds, devices)
    except DEMError:
        pass


def predictions(steps, cost: float, devices: int, chunk: int = 256) -> dict:
    """The predictions of a batch's wall time (s) from its members' steps (B,) at ``cost``
    seconds per assembly-step on ``devices`` devices in contiguous blocks."""
    s = np.asarray(steps, np.float64)
    blocks = np.array_split(np.arange(s.size), devices)
    starts = np.arange(0, s.max(), chunk)
    # steps each member runs in each chunk, (chunks, B); per chunk the busiest device
    ran = np.clip(s[None, :] - starts[:, None], 0, chunk)
    sync = np.sum(np.max(np.stack([ran[:, b].sum(axis=1) for b in blocks]), axis=0))
    return {"device_sums": float(cost * max(s[b].sum() for b in blocks)),
            "chunk_sync": float(cost * sync),
            "lockstep": float(cost * max(len(b) for b in blocks) * s.max()),
            "ideal": float(cost * s.sum() / devices)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", type=int, nargs="+", default=[8, 64])
    p.add_argument("--singles", type=int, default=16)
    p.add_argument("--disks", type=int, default=676)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--plot", type=Path, default=None)
    p.add_argument("--replot", type=Path, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.replot is not None:  # the predictions and figure again from a stored JSON
        from granjax import io

        out = json.loads(args.replot.read_text())
        for row in out["batches"]:
            row.update({f"{k}_s": v for k, v in predictions(
                row["steps"], out["cost_per_step_s"], row["devices"]).items()})
        io.atomic_write_json(args.replot, {k: v for k, v in out.items()
                                           if k != "format_version"})
        if args.plot is not None:
            plot(out, args.plot)
        return 0
    from granjax import cli

    cli.use_host_devices(args.devices)
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import io
    from granjax.dem import Scene

    if len(jax.devices()) < args.devices:
        raise SystemExit(f"--devices {args.devices}: JAX sees {len(jax.devices())} devices")
    scene = Scene().with_disks(args.disks)
    single_wall, single_steps = [], []
    for seed in range(args.singles):
        _compact(scene, [seed], 1)  # compiles (the lists are sized per seed)
        w, s = _compact(scene, [seed], 1)
        single_wall.append(w)
        single_steps.append(int(s[0]))
        print(f"seed {seed:3d} alone: {s[0]:6d} steps, {w:6.2f} s", file=sys.stderr)
    per_step = np.asarray(single_wall) / np.asarray(single_steps)
    cost = float(np.mean(per_step))
    rows = []
    for b in args.batches:
        seeds = list(range(b))
        _warm(scene, seeds, args.devices)
        wall, steps = _compact(scene, seeds, args.devices)
        pred = predictions(steps, cost, args.devices)
        row = {"batch": b, "devices": args.devices, "wall_s": wall, **{
            f"{k}_s": v for k, v in pred.items()}, "waste": wall / pred["ideal"] - 1,
            "steps": steps.tolist(), "steps_min": int(steps.min()),
            "steps_max": int(steps.max()), "steps_mean": float(steps.mean())}
        rows.append(row)
        print(f"batch {b:3d} on {args.devices} devices: wall {wall:.2f} s; device sums "
              f"{pred['device_sums']:.2f} s, chunk-synchronised {pred['chunk_sync']:.2f} s, "
              f"lockstep {pred['lockstep']:.2f} s, ideal "
              f"{pred['ideal']:.2f} s (steps {steps.min()}-{steps.max()})", file=sys.stderr)
    out = {"disks": args.disks, "devices": args.devices, "dtype": "float64",
           "single_wall_s": single_wall, "single_steps": single_steps,
           "cost_per_step_s": cost, "cost_per_step_sd": float(np.std(per_step, ddof=1)),
           "batches": rows,
           "load_average": list(os.getloadavg())}
    if args.json is not None:
        io.atomic_write_json(args.json, out)
    if args.plot is not None:
        plot(out, args.plot)
    return 0


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = out["batches"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    ax = axes[0]
    for k, row in enumerate(rows):
        steps = np.asarray(row["steps"])
        blocks = np.array_split(np.arange(row["batch"]), row["devices"])
        for d, blk in enumerate(blocks):
            ax.plot(np.full(len(blk), k + 0.15 * (d - 0.5)), steps[blk], "o", ms=3,
                    color=f"C{d}", label=f"device {d}" if k == 0 else None)
    ax.set_xticks(range(len(rows)), [f"batch {r['batch']}" for r in rows])
    ax.set_ylabel("compaction steps per assembly")
    ax.legend(frameon=False)
    ax = axes[1]
    keys = [("wall_s", "measured"), ("device_sums_s", "device sums"),
            ("chunk_sync_s", "chunk-synchronised"), ("lockstep_s", "lockstep")]
    x = np.arange(len(rows))
    for j, (key, label) in enumerate(keys):
        ax.bar(x + 0.2 * (j - 1.5), [r[key] / r["ideal_s"] for r in rows], 0.2, label=label)
    ax.axhline(1, color="k", lw=0.8)
    ax.set_xticks(x, [f"batch {r['batch']}" for r in rows])
    ax.set_ylabel(f"wall on {rows[0]['devices']} devices / ideal")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
