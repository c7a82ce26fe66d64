"""End-to-end benchmark of ``granjax analyze`` on a folder of snapshots, and where its time goes.

Times, on the snapshots found under DIR (as the command finds them):

* the command itself, ``python -m granjax.cli analyze DIR --figures F --journal J`` in a
  fresh interpreter (wall, best of ``--repeat``, and that run's CPU time, user + system: on
  shared cores the CPU time is the measure, the wall is not);
* its fixed cost, in fresh interpreters: start-up (interpreter, ``granjax.cli`` and the
  subcommand modules), the imports ``analyze`` makes (numpy, ``granjax.topology``,
  ``granjax.io``), and the matplotlib import (only with ``--figures`` > 0);
* in this process, the stages of the command in its order, CPU time beside wall: reading
  and checking every snapshot, then per graph the load-bearing graph, faces, statistics,
  journal, fabric and its JSON text; pooling; the figures (with ``--figures`` > 0: the
  particle graphs, ``histograms.png`` and ``fabric.png``); writing ``analysis.json``.

The stages add up to the command's wall up to what is left over (argument parsing, the
walk of DIR, freeing memory at exit, less the time the command saves by writing
``analysis.json`` while it draws the figures, which this process does one after the
other), printed as ``rest``.

Usage::

    PYTHONPATH=. python benchmarks/analyze.py DIR [--figures 0] [--journal torus] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, repeat: int) -> tuple[float, float]:
    """Best (wall, CPU) seconds of ``python -c code`` in a fresh interpreter (CPU: user +
    system of the child; the best is by CPU)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
        best = min(best, (wall, cpu), key=lambda x: x[1])
    return best


def _command(folder: str, figures: int, journal: str, repeat: int) -> tuple[float, float]:
    """Best (wall, CPU) seconds of ``granjax analyze`` on ``folder`` in a fresh interpreter
    (CPU: user + system; the two differ when the cores are shared; the best is by CPU)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    best = (float("inf"), float("inf"))
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "granjax.cli", "analyze", folder, "--out", out]
        cmd += ["--figures", str(figures), "--journal", journal]
        for _ in range(repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
            best = min(best, (wall, cpu), key=lambda x: x[1])
    return best


def _stages(folder: str, figures: int, journal: str) -> tuple[int, dict[str, float]]:
    """Wall (s) of each stage of ``granjax analyze`` run in this process, in its order."""
    from granjax import io as gio
    from granjax import topology
    from granjax._commands import analyze

    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}

    def clock(name: str, t0: tuple[float, float]) -> tuple[float, float]:
        t1 = (time.perf_counter(), time.process_time())
        wall[name] = wall.get(name, 0.0) + t1[0] - t0[0]
        cpu[name] = cpu.get(name, 0.0) + t1[1] - t0[1]
        return t1

    t = (time.perf_counter(), time.process_time())
    paths = analyze._snapshot_paths([folder])
    snapshots = [topology.read_snapshot(p) for p in paths]
    t = clock("read and check snapshots", t)
    texts, per_graph, journals, fabrics, results = [], [], [], [], []
    for snap in snapshots:
        graph = topology.load_bearing_graph(snap)
        t = clock("load-bearing graph", t)
        faces = topology.faces(graph)
        t = clock("faces", t)
        stats = topology.graph_statistics(graph, faces)
        t = clock("graph statistics", t)
        cellular = faces.cellular and faces.num_faces
        j = topology.journal(faces, reading=journal) if cellular else None
        t = clock(f"journal ({journal})", t)
        fabric = topology.fabric_statistics(snap, graph)
        t = clock("fabric", t)
        entry = {
            "source": snap.source,
            **analyze._statistics_json(stats),
            **analyze._fabric_json(fabric),
        }
        texts.append(analyze._graph_json(entry, analyze._journal_json(j, journal)))
        t = clock("graph JSON", t)
        per_graph.append(stats)
        journals += [j] if j is not None else []
        fabrics.append(fabric)
        results.append((snap, graph, faces))
    pooled = topology.pool_statistics(per_graph)
    jstats = topology.journal_statistics(journals)
    fabric = topology.pool_fabric(fabrics)
    _, density = topology.force_distribution(fabric, analyze.FORCE_BIN_WIDTH)
    pooled_json = {
        **analyze._statistics_json(pooled),
        "journal_histogram": jstats.as_dict(),
        "journal_entropy": analyze._num(jstats.entropy),
        **analyze._fabric_json(fabric),
        "force_distribution": {"bin_width": analyze.FORCE_BIN_WIDTH, "density": density.tolist()},
    }
    t = clock("pooling", t)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        if figures:
            import matplotlib.figure  # noqa: F401  (timed in a fresh interpreter above)

            from granjax import plotting

            t = (time.perf_counter(), time.process_time())
            for k, (snap, graph, faces) in enumerate(results[:figures]):
                plotting.plot_particle_graph(snap, graph, faces, path=out / f"graph_{k:03d}.png")
            plotting.plot_histograms(pooled, jstats, path=out / "histograms.png")
            plotting.plot_fabric(fabric, path=out / "fabric.png")
            t = clock(f"figures ({figures} graph(s) + histograms + fabric)", t)
        pooled_bytes = analyze.json.dumps(pooled_json).encode()
        graphs = b", ".join(texts)
        text = b"".join([b'{"graphs": [', graphs, b'], "pooled": ', pooled_bytes, b"}\n"])
        gio.atomic_write_bytes(out / "analysis.json", text)
        t = clock(f"write analysis.json ({len(text) / 1e6:.0f} MB)", t)
    return len(snapshots), wall, cpu


def _minus(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    return a[0] - b[0], a[1] - b[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", metavar="DIR", help="folder of snapshots (searched recursively)")
    ap.add_argument("--figures", type=int, default=0, help="particle-graph figures, as the CLI")
    ap.add_argument("--journal", choices=("torus", "lifted"), default="torus")
    ap.add_argument("--repeat", type=int, default=1, help="runs of the command (best is kept)")
    args = ap.parse_args(argv)

    load0 = f"{os.getloadavg()[0]:.2f}"
    command = _command(args.folder, args.figures, args.journal, args.repeat)
    bare = _python("pass", 3)
    startup = _python("from granjax import cli; cli._build_parser()", 3)
    imports = _python(
        "from granjax import cli; cli._build_parser(); import numpy; "
        "from granjax import io, topology",
        3,
    )
    mpl = _python(
        "from granjax import cli; cli._build_parser(); import numpy; "
        "from granjax import io, topology, plotting; import matplotlib.figure",
        3,
    )
    graphs, wall, cpu = _stages(args.folder, args.figures, args.journal)
    fixed = {
        "interpreter start": bare,
        "granjax.cli and subcommand modules": _minus(startup, bare),
        "imports of analyze (numpy, granjax.topology, granjax.io)": _minus(imports, startup),
    }
    if args.figures:
        fixed["matplotlib import (figures)"] = _minus(mpl, imports)
    rows = list(fixed.items()) + [(k, (wall[k], cpu[k])) for k in wall]
    accounted = [sum(v[c] for _, v in rows) for c in (0, 1)]
    print(
        f"granjax analyze {args.folder} --figures {args.figures} --journal {args.journal}: "
        f"{graphs} graphs, {command[1]:.2f} s CPU ({1e3 * command[1] / graphs:.2f} ms per graph, "
        f"best of {args.repeat}; that run's wall {command[0]:.2f} s)"
    )
    print(f"load average before/after: {load0} / {os.getloadavg()[0]:.2f}")
    print("| stage | CPU s | CPU ms per graph | wall s |")
    print("|---|---|---|---|")
    for name, (w, c) in rows:
        print(f"| {name} | {c:.3f} | {1e3 * c / graphs:.2f} | {w:.3f} |")
    rest = [command[c] - accounted[c] for c in (0, 1)]  # negative where overlap outweighs it
    print(f"| rest | {rest[1]:.3f} | {1e3 * rest[1] / graphs:.2f} | {rest[0]:.3f} |")
    figs = sum(v for k, v in cpu.items() if k.startswith("figures"))
    per_graph = sum(cpu.values()) - figs
    print(
        f"CPU: fixed (start-up, imports, rest) {sum(v[1] for v in fixed.values()) + rest[1]:.2f} s"
        f" + figures {figs:.2f} s; per graph (reading to JSON): {1e3 * per_graph / graphs:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
