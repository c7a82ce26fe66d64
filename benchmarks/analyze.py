"""End-to-end benchmark of ``granjax analyze`` on a folder of snapshots, and where its time goes.

Times, on the snapshots found under DIR (as the command finds them):

* the command itself, ``python -m granjax.cli analyze DIR --figures F --journal J`` in a
  fresh interpreter (wall, best of ``--repeat``);
* its fixed cost, in fresh interpreters: start-up (interpreter, ``granjax.cli`` and the
  subcommand modules), the imports ``analyze`` makes (numpy, ``granjax.topology``,
  ``granjax.io``), and the matplotlib import of the always-drawn ``histograms.png``;
* in this process, the stages of the command in its order: reading and checking every
  snapshot, then per graph the load-bearing graph, faces, statistics, journal and its JSON
  text; pooling; the figures; writing ``analysis.json``.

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


def _python(code: str, repeat: int) -> float:
    """Best wall (s) of ``python -c code`` in a fresh interpreter."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT)
        best = min(best, time.perf_counter() - t0)
    return best


def _command(folder: str, figures: int, journal: str, repeat: int) -> tuple[float, float]:
    """Best wall (s) of ``granjax analyze`` on ``folder`` in a fresh interpreter, and the CPU
    time (user + system, s) of that run (the two differ when the cores are shared)."""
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
            best = min(best, (wall, cpu))
    return best


def _stages(folder: str, figures: int, journal: str) -> tuple[int, dict[str, float]]:
    """Wall (s) of each stage of ``granjax analyze`` run in this process, in its order."""
    from granjax import io as gio
    from granjax import topology
    from granjax._commands import analyze

    wall: dict[str, float] = {}

    def clock(name: str, t0: float) -> float:
        t1 = time.perf_counter()
        wall[name] = wall.get(name, 0.0) + t1 - t0
        return t1

    t = time.perf_counter()
    paths = analyze._snapshot_paths([folder])
    snapshots = [topology.read_snapshot(p) for p in paths]
    t = clock("read and check snapshots", t)
    texts, per_graph, journals, results = [], [], [], []
    for snap in snapshots:
        graph = topology.load_bearing_graph(snap)
        t = clock("load-bearing graph", t)
        faces = topology.faces(graph)
        t = clock("faces", t)
        stats = topology.graph_statistics(graph, faces)
        t = clock("graph statistics", t)
        j = topology.journal(faces, reading=journal) if faces.cellular else None
        t = clock(f"journal ({journal})", t)
        entry = {"source": snap.source, **analyze._statistics_json(stats)}
        texts.append(analyze._graph_json(entry, analyze._journal_json(j, journal)))
        t = clock("graph JSON", t)
        per_graph.append(stats)
        journals += [j] if j is not None else []
        results.append((snap, graph, faces))
    pooled = topology.pool_statistics(per_graph)
    jstats = topology.journal_statistics(journals)
    pooled_json = {
        **analyze._statistics_json(pooled),
        "journal_histogram": jstats.as_dict(),
        "journal_entropy": analyze._num(jstats.entropy),
    }
    t = clock("pooling", t)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        import matplotlib.figure  # noqa: F401  (timed in a fresh interpreter above)

        from granjax import plotting

        t = time.perf_counter()
        for k, (snap, graph, faces) in enumerate(results[:figures]):
            plotting.plot_particle_graph(snap, graph, faces, path=out / f"graph_{k:03d}.png")
        plotting.plot_histograms(pooled, jstats, path=out / "histograms.png")
        t = clock(f"figures ({figures} graph(s) + histograms)", t)
        pooled_bytes = analyze.json.dumps(pooled_json).encode()
        graphs = b", ".join(texts)
        text = b"".join([b'{"graphs": [', graphs, b'], "pooled": ', pooled_bytes, b"}\n"])
        gio.atomic_write_bytes(out / "analysis.json", text)
        t = clock(f"write analysis.json ({len(text) / 1e6:.0f} MB)", t)
    return len(snapshots), wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", metavar="DIR", help="folder of snapshots (searched recursively)")
    ap.add_argument("--figures", type=int, default=0, help="particle-graph figures, as the CLI")
    ap.add_argument("--journal", choices=("torus", "lifted"), default="torus")
    ap.add_argument("--repeat", type=int, default=1, help="runs of the command (best is kept)")
    args = ap.parse_args(argv)

    load0 = f"{os.getloadavg()[0]:.2f}"
    command, command_cpu = _command(args.folder, args.figures, args.journal, args.repeat)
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
    graphs, wall = _stages(args.folder, args.figures, args.journal)
    fixed = {
        "interpreter start": bare,
        "granjax.cli and subcommand modules": startup - bare,
        "imports of analyze (numpy, granjax.topology, granjax.io)": imports - startup,
        "matplotlib import (histograms.png)": mpl - imports,
    }
    rows = list(fixed.items()) + list(wall.items())
    accounted = sum(v for _, v in rows)
    print(
        f"granjax analyze {args.folder} --figures {args.figures} --journal {args.journal}: "
        f"{graphs} graphs, {command:.2f} s wall ({1e3 * command / graphs:.2f} ms per graph, "
        f"best of {args.repeat}; that run's CPU time {command_cpu:.2f} s)"
    )
    print(f"load average before/after: {load0} / {os.getloadavg()[0]:.2f}")
    print("| stage | wall s | ms per graph |")
    print("|---|---|---|")
    for name, value in rows:
        print(f"| {name} | {value:.3f} | {1e3 * value / graphs:.2f} |")
    rest = command - accounted  # negative where the overlap below outweighs the rest
    print(f"| rest | {rest:.3f} | {1e3 * rest / graphs:.2f} |")
    per_graph = sum(wall.values()) - sum(v for k, v in wall.items() if k.startswith("figures"))
    print(
        f"fixed (start-up, imports, figures): {sum(fixed.values()) + command - accounted:.2f} s "
        f"+ figures {sum(v for k, v in wall.items() if k.startswith('figures')):.2f} s; "
        f"per graph (reading to JSON): {1e3 * per_graph / graphs:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
