"""``granjax analyze``: contact-network topology of snapshots -> ``analysis.json`` + figures."""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from pathlib import Path
from typing import Any

HELP = "topology of snapshots: load-bearing graph, voids, valences, journals -> analysis.json"
DESCRIPTION = (
    "Analyse snapshots (.npz, the snapshot format; or every frame of .gsd trajectories, "
    "given as files or as a folder holding trajectory/*.gsd): load-bearing graph, rattlers, "
    "voids on "
    "the torus, coordination and valence histograms, and the (l, ΔM) journal of each graph; "
    "the fabric and force anisotropies, strong/weak split, sliding contacts and P(f/<f>); "
    "pooled statistics over all of them (--journal: torus, every face once, or lifted). "
    "Writes OUT/analysis.json and, unless --figures 0, OUT/graph_000.png, ... (the first "
    "--figures snapshots), OUT/histograms.png and OUT/fabric.png. Every snapshot is read and "
    "checked before anything is written; a defective one stops the command (exit status 2)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs", nargs="+", metavar="DIR_OR_FILES",
        help="snapshot files or folders (.npz), or trajectories (.gsd, or a folder with "
        "trajectory/*.gsd: every frame a snapshot)"
    )
    parser.add_argument("--out", default="analysis", help="output folder")
    parser.add_argument(
        "--seeds",
        type=int,
        default=0,
        help="further journal seeds (fixed RNG) for the seed study on the first cellular snapshot",
    )
    parser.add_argument(
        "--force-tol", type=float, default=0.0, help="normal-force threshold (snapshot units)"
    )
    parser.add_argument(
        "--figures",
        type=int,
        default=1,
        help="particle-graph figures to draw; with any, also histograms.png and fabric.png "
        "(0: analysis.json only)",
    )
    parser.add_argument(
        "--journal",
        choices=("torus", "lifted"),
        default="torus",
        help="journal reading: torus (every face of the periodic graph once; the default) or "
        "lifted (a patch of L faces on the graph lifted to the plane)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=0,
        help="worker processes for the per-snapshot analysis (0: one per CPU core this process "
        "may use; 1: none). The output does not depend on it.",
    )


def _snapshot_sources(inputs: list[str]) -> list[tuple]:
    """(name, label, path or snapshot dict) of each snapshot: .npz files and trajectory
    frames (:func:`granjax.trajectory.snapshot_sources`)."""
    from granjax import trajectory

    return trajectory.snapshot_sources(inputs)


def _num(x: float) -> float | None:
    """JSON has no NaN: undefined means null."""
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def _histogram(probabilities, counts) -> dict[str, float]:
    return {str(k): float(probabilities[k]) for k in range(len(counts)) if counts[k] > 0}


def _list_json(items: list[str], index) -> bytes:
    """``"[" + ", ".join(items[k] for k in index) + "]"`` as bytes, for ASCII ``items`` and a
    (K,) int array ``index``, made with one gather of fixed-width bytes."""
    import numpy as np

    if len(index) == 0:
        return b"[]"
    words = np.array([f"{item}, ".encode() for item in items])  # NUL-padded to one width
    return b"[" + words[index].tobytes().translate(None, b"\x00")[:-2] + b"]"


def _bools_json(flags) -> bytes:
    """JSON of a (K,) bool array, the bytes of ``json.dumps(flags.tolist())``."""
    import numpy as np

    return _list_json(["false", "true"], np.asarray(flags, dtype=bool).view(np.uint8))


def _pairs_json(pairs) -> bytes:
    """JSON of a (K, 2) int array, the bytes of ``json.dumps(pairs.tolist())``: each distinct
    pair is formatted once."""
    import numpy as np

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.shape[0] == 0:
        return b"[]"
    first, second = pairs[:, 0], pairs[:, 1]
    low0, low1 = int(first.min()), int(second.min())
    span = int(second.max()) - low1 + 1
    code = (first - low0) * span + (second - low1)
    present = np.bincount(code) > 0
    items = [f"[{c // span + low0}, {c % span + low1}]" for c in np.flatnonzero(present).tolist()]
    return _list_json(items, (np.cumsum(present) - 1)[code])


def _journal_json(journal, reading: str) -> bytes:
    """JSON of a graph's ``"journal"`` object: the bytes ``json.dumps`` writes (the long lists
    formatted directly)."""
    if journal is None:  # a non-cellular graph (or a failed journal) has no journal
        empty = {
            "entries": [],
            "pseudo": [],
            "forced": [],
            "forced_walks": [],
            "reading": reading,
            "terminus": None,
            "entropy": None,
        }
        return json.dumps(empty).encode()
    from granjax import topology

    rest = {
        "forced_walks": [w.tolist() for w in journal.forced_walks],
        "reading": journal.reading,
        "terminus": journal.terminus,
        "entropy": _num(topology.journal_statistics(journal).entropy),
    }
    return b"".join(
        [
            b'{"entries": ',
            _pairs_json(journal.entries),
            b', "pseudo": ',
            _bools_json(journal.pseudo),
            b', "forced": ',
            _bools_json(journal.forced),
            b", ",
            json.dumps(rest)[1:].encode(),
        ]
    )


def _graph_json(entry: dict[str, Any], journal_json: bytes) -> bytes:
    """JSON of one graph's object: ``entry`` followed by its ``"journal"``."""
    return b"".join([json.dumps(entry)[:-1].encode(), b', "journal": ', journal_json, b"}"])


def _statistics_json(s) -> dict[str, Any]:
    return {
        "particles": s.particles,
        "load_bearing": s.load_bearing,
        "rattler_fraction": _num(s.rattler_fraction),
        "contacts": s.contacts,
        "voids": s.voids,
        "wrapping_faces": s.wrapping_faces,
        "mean_coordination": _num(s.mean_coordination),
        "mean_valence": _num(s.mean_valence),
        "coordination_histogram": _histogram(s.coordination_probabilities, s.coordination_counts),
        "valence_histogram": _histogram(s.valence_probabilities, s.valence_counts),
    }


def _fabric_json(f) -> dict[str, Any]:
    """The fabric and force statistics of a graph (or pooled), ``contacts`` left out (the
    graph's own ``contacts`` is the same count)."""
    out = f.as_dict()
    del out["contacts"]
    return out


FORCE_BIN_WIDTH = 0.1
"""Bin width of the pooled P(f/<f>) in analysis.json, in units of the mean normal force."""


#: Inputs with fewer snapshots than this are analysed in this process whatever --jobs says
#: (starting workers costs more than it saves).
MIN_PARALLEL = 32

_WORK: tuple = ()  # (snapshots, force_tol, reading): read by forked workers


def _analyse(k: int):
    """One snapshot's analysis: (graph JSON bytes, statistics, journal or None, fabric,
    warning or None, whether its graph is cellular with faces), or ("error", message) when
    its faces cannot be built."""
    from granjax import topology

    snapshots, force_tol, reading = _WORK
    snap = snapshots[k]
    graph = topology.load_bearing_graph(snap, force_tol=force_tol)
    try:
        faces = topology.faces(graph)
    except ValueError as exc:
        return ("error", f"{snap.source}: {exc}")
    stats = topology.graph_statistics(graph, faces)
    journal = warning = None
    cellular = bool(faces.cellular and faces.num_faces)
    if cellular:
        try:
            journal = topology.journal(faces, reading=reading)
        except topology.JournalError as exc:
            warning = f"granjax analyze: warning: {snap.source}: {exc}"
    fabric = topology.fabric_statistics(snap, graph)
    entry = {"source": snap.source, **_statistics_json(stats), **_fabric_json(fabric)}
    return (_graph_json(entry, _journal_json(journal, reading)), stats, journal, fabric, warning,
            cellular)


def _workers(jobs: int, n: int) -> int:
    """Worker processes for ``n`` snapshots (1: analyse in this process)."""
    import multiprocessing
    import os

    if jobs == 1 or n < MIN_PARALLEL or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if "jax" in sys.modules:  # called from a process that runs JAX (threads): no fork
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(jobs or cores or 1, n))


def _analyse_all(snapshots, force_tol: float, reading: str, jobs: int) -> list:
    """:func:`_analyse` of every snapshot, in order, over ``jobs`` forked workers (the
    snapshots are inherited by the fork, not sent)."""
    global _WORK
    _WORK = (snapshots, force_tol, reading)
    try:
        workers = _workers(jobs, len(snapshots))
        if workers == 1:
            return [_analyse(k) for k in range(len(snapshots))]
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(workers) as pool:
            chunk = max(1, len(snapshots) // (4 * workers))
            return pool.map(_analyse, range(len(snapshots)), chunksize=chunk)
    finally:
        _WORK = ()


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from granjax import io as gio
    from granjax import topology

    def fail(message: str) -> int:
        print(f"granjax analyze: {message}", file=sys.stderr)
        return 2

    if args.seeds < 0:
        return fail(f"--seeds {args.seeds}: expected >= 0")
    if args.figures < 0:
        return fail(f"--figures {args.figures}: expected >= 0")
    if not math.isfinite(args.force_tol) or args.force_tol < 0:
        return fail(f"--force-tol {args.force_tol}: expected a finite value >= 0")
    if args.jobs < 0:
        return fail(f"--jobs {args.jobs}: expected >= 0, 0 for one per core")
    try:
        snapshots = [topology.read_snapshot(source, name=label)  # all checked before any work
                     for _, label, source in _snapshot_sources(args.inputs)]
    except (ValueError, ImportError) as exc:  # ImportError: a .gsd without the gsd package
        return fail(str(exc))

    graph_objects, per_graph, journals, fabrics, cellular = [], [], [], [], []
    for done in _analyse_all(snapshots, args.force_tol, args.journal, args.jobs):
        if done[0] == "error":
            return fail(done[1])
        graph_json, stats, journal, fabric, warning, has_faces = done
        if warning is not None:
            print(warning, file=sys.stderr)
        if journal is not None:
            journals.append(journal)
        graph_objects.append(graph_json)
        per_graph.append(stats)
        fabrics.append(fabric)
        cellular.append(has_faces)

    def topology_of(k: int):
        """(snapshot, graph, faces) of snapshot ``k``, rebuilt for a figure or the seed study."""
        graph = topology.load_bearing_graph(snapshots[k], force_tol=args.force_tol)
        return snapshots[k], graph, topology.faces(graph)

    pooled = topology.pool_statistics(per_graph)
    jstats = topology.journal_statistics(journals)
    fabric = topology.pool_fabric(fabrics)
    _, density = topology.force_distribution(fabric, FORCE_BIN_WIDTH)
    pooled_json = {
        **_statistics_json(pooled),
        "journal_histogram": jstats.as_dict(),
        "journal_entropy": _num(jstats.entropy),
        **_fabric_json(fabric),
        "force_distribution": {"bin_width": FORCE_BIN_WIDTH, "density": density.tolist()},
    }
    if args.seeds:
        first = next((k for k, c in enumerate(cellular) if c), None)
        if first is None:
            return fail("--seeds: no cellular graph to run the seed study on")
        snap, _, faces = topology_of(first)
        study = topology.seed_study(faces, args.seeds, rng_seed=0, reading=args.journal)
        if study.failed.any():
            print(
                f"granjax analyze: warning: {snap.source}: seed study: {int(study.failed.sum())}"
                " journal(s) made no progress in a full lap of pseudo-faces",
                file=sys.stderr,
            )
        mean, std = study.probability_mean, study.probability_std
        cells = list(zip(*np.nonzero(mean), strict=True))
        pooled_json["seed_study"] = {
            "source": snap.source,
            "seeds": study.seeds.tolist(),
            "failed": study.failed.tolist(),
            "entropy": [_num(h) for h in study.entropy.tolist()],
            "entropy_mean": _num(study.entropy_mean),
            "entropy_std": _num(study.entropy_std),
            "histogram_mean": {f"{l},{m}": float(mean[l, m]) for l, m in cells},
            "histogram_std": {f"{l},{m}": float(std[l, m]) for l, m in cells},
        }

    out = Path(args.out)
    # compact JSON, the bytes of json.dumps({"format_version": 1, "graphs": [...],
    # "pooled": {...}}) (indent=None),
    # each graph's made as it was analysed; written (the file system's work, without the GIL)
    # while the figures are drawn
    pooled_bytes = json.dumps(pooled_json).encode()
    graphs = b", ".join(graph_objects)
    version = b'{"format_version": %d, ' % gio.JSON_FORMAT_VERSION  # as every JSON record
    text = b"".join([version, b'"graphs": [', graphs, b'], "pooled": ', pooled_bytes, b"}\n"])
    failures: list[BaseException] = []

    def write_json() -> None:
        try:
            gio.atomic_write_bytes(out / "analysis.json", text)
        except BaseException as exc:  # re-raised in the main thread
            failures.append(exc)

    if args.figures:  # matplotlib is imported only here
        writer = threading.Thread(target=write_json)
        writer.start()
        try:
            from granjax import plotting

            for k in range(min(args.figures, len(snapshots))):
                snap, graph, faces = topology_of(k)
                plotting.plot_particle_graph(snap, graph, faces, path=out / f"graph_{k:03d}.png")
            plotting.plot_histograms(pooled, jstats, path=out / "histograms.png")
            plotting.plot_fabric(fabric, path=out / "fabric.png")
        finally:
            writer.join()
    else:
        write_json()
    if failures:
        raise failures[0]
    print(
        f"granjax analyze: {len(snapshots)} snapshot(s), n̄ = {pooled.mean_coordination:.4f}, "
        f"l̄ = {pooled.mean_valence:.4f}, rattlers {pooled.rattler_fraction:.1%} -> "
        f"{out / 'analysis.json'}"
    )
    return 0
