"""Benchmark of granjax.topology: 840 graphs of 676 disks (the paper's scale: 168 x 5).

Graphs are made without the DEM: one dense bidisperse packing of 169 disks (relaxed by
overlap removal), tiled 2 x 2 to 676 disks, then perturbed independently for each graph
(random displacements of 0.005 diameters; contacts = overlapping pairs,
normal force = overlap), so every graph has its own contact network. Timed per stage:
read_snapshot (from an in-memory mapping), load_bearing_graph, faces, graph_statistics, one
journal (default seed, L real faces).

Usage::

    PYTHONPATH=. python benchmarks/topology.py [--graphs 840] [--seed 0] [--journal-figure P]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from granjax import topology


def base_packing(n: int = 169, seed: int = 0, phi: float = 0.87, iterations: int = 600):
    """A small dense packing in a periodic square cell: relaxed random disks (numpy)."""
    rng = np.random.default_rng(seed)
    d = np.where(np.arange(n) < round(n * 468 / 676), 1.0, 1.5)
    r = d / 2
    side = np.sqrt(np.sum(np.pi * r**2) / phi)
    pos = rng.uniform(0, side, (n, 2))
    rsum = r[:, None] + r[None, :]
    eye = np.eye(n)
    for _ in range(iterations):
        dx = pos[None, :, :] - pos[:, None, :]
        dx -= side * np.round(dx / side)
        dist = np.linalg.norm(dx, axis=-1) + eye
        ov = np.clip(rsum - dist, 0, None) * (1 - eye)
        pos = np.mod(pos - 0.5 * ((ov / dist)[:, :, None] * dx).sum(axis=1), side)
    return side, pos, r


def tiled_candidates(side, pos, r, tiles: int = 2, margin: float = 0.1):
    """Tiles the packing and lists candidate pairs (gap < margin) with their image shifts."""
    big = side * tiles
    offsets = np.array([(a, b) for a in range(tiles) for b in range(tiles)], float) * side
    p = (pos[None, :, :] + offsets[:, None, :]).reshape(-1, 2)
    rad = np.tile(r, tiles * tiles)
    dx = p[None, :, :] - p[:, None, :]
    shift = -np.round(dx / big).astype(np.int64)
    dx += shift * big
    gap = np.linalg.norm(dx, axis=-1) - rad[:, None] - rad[None, :]
    i, j = np.nonzero((gap < margin) & (np.arange(p.shape[0])[:, None] < np.arange(p.shape[0])))
    return big, p, rad, np.stack([i, j], 1), shift[i, j]


def make_snapshots(count: int, seed: int = 0, amplitude: float = 0.005):
    side, pos, r = base_packing(seed=seed)
    big, p, rad, pairs, shifts = tiled_candidates(side, pos, r)
    box = np.diag([big, big])
    rng = np.random.default_rng(seed + 1)
    out = []
    for _ in range(count):
        q = p + amplitude * rng.standard_normal(p.shape)
        dx = q[pairs[:, 1]] + shifts * big - q[pairs[:, 0]]
        overlap = rad[pairs[:, 0]] + rad[pairs[:, 1]] - np.linalg.norm(dx, axis=1)
        touch = overlap > 0
        out.append(
            {
                "box": box,
                "positions": q,
                "radii": rad,
                "contacts": pairs[touch],
                "shifts": shifts[touch],
                "normal_force": overlap[touch],
                "tangential_force": np.zeros(int(touch.sum())),
                "meta": "{}",
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graphs", type=int, default=840)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--journal-figure", help="write the first graph's journal patch as this PNG")
    args = ap.parse_args(argv)

    load0 = f"{os.getloadavg()[0]:.2f}"
    t0 = time.perf_counter()
    snaps = make_snapshots(args.graphs, args.seed)
    t_make = time.perf_counter() - t0

    names = ["read_snapshot", "load_bearing_graph", "faces", "graph_statistics", "journal"]
    wall = dict.fromkeys(names, 0.0)
    cpu = dict.fromkeys(names, 0.0)
    stats, journals, pseudo, rim = [], [], 0, []

    def clock():
        return time.perf_counter(), time.process_time()

    for d in snaps:
        marks = [clock()]
        snap = topology.read_snapshot(d)
        marks.append(clock())
        graph = topology.load_bearing_graph(snap)
        marks.append(clock())
        faces = topology.faces(graph)
        marks.append(clock())
        stats.append(topology.graph_statistics(graph, faces))
        marks.append(clock())
        if faces.cellular:
            j = topology.journal(faces)
            journals.append(j)
            pseudo += int(j.pseudo.sum())
            rim.append(j.perimeter / j.num_real)
        marks.append(clock())
        for key, (w0, c0), (w1, c1) in zip(names, marks[:-1], marks[1:], strict=True):
            wall[key] += w1 - w0
            cpu[key] += c1 - c0
    w0, c0 = clock()
    pooled = topology.pool_statistics(stats)
    js = topology.journal_statistics(journals)
    w1, c1 = clock()
    wall["pooling"], cpu["pooling"] = w1 - w0, c1 - c0

    nbar = pooled.mean_coordination
    print(
        f"graphs: {args.graphs} x {snaps[0]['positions'].shape[0]} disks "
        f"(generated in {t_make:.1f} s, not timed)"
    )
    print(
        f"pooled: n̄ = {nbar:.3f}, l̄ = {pooled.mean_valence:.3f}, "
        f"rattlers {pooled.rattler_fraction:.1%}, {pooled.contacts / args.graphs:.0f} contacts "
        f"and {pooled.voids / args.graphs:.0f} voids per graph, wrapping faces "
        f"{pooled.wrapping_faces}"
    )
    print(
        f"journals: {len(journals)}, {js.total} real faces, {pseudo} pseudo-faces, "
        f"H_l = {js.entropy:.3f}, <ΔM> = {js.mean_delta_m:.3f} "
        f"(n̄/(n̄-2) = {nbar / (nbar - 2):.3f}), final perimeter / L = {np.mean(rim):.2f}"
    )
    print(f"load average before/after: {load0} / {os.getloadavg()[0]:.2f}")
    print("| stage | wall s | CPU s | wall ms per graph |")
    print("|---|---|---|---|")
    for key in wall:
        print(f"| {key} | {wall[key]:.2f} | {cpu[key]:.2f} | {1e3 * wall[key] / args.graphs:.2f} |")
    total_w, total_c = sum(wall.values()), sum(cpu.values())
    print(f"| **total** | **{total_w:.2f}** | {total_c:.2f} | {1e3 * total_w / args.graphs:.2f} |")
    if args.journal_figure and journals:
        from granjax import plotting

        first = topology.faces(topology.load_bearing_graph(topology.read_snapshot(snaps[0])))
        plotting.plot_journal(first, journals[0], path=args.journal_figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
