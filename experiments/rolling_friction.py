"""Rolling resistance beside sliding friction: the critical state's n̄, rattler fraction,
porosity and q/p against the rolling-resistance coefficient μ_r (at the paper's μ = 0.5) and
against μ (at μ_r = 0, the paper's sweep), all from ONE batch.

The same ``--seeds`` packings (compacted once, frictionless as in the paper) are sheared
under every (μ, μ_r) of :data:`COMBINATIONS` in one vmapped call (``granjax shear
--friction ... --rolling-friction ...`` cycles the same way): the batch compiles the rolling
part once, and its μ_r = 0 assemblies are the law without it bit for bit. Statistics are
:func:`granjax.analysis.run_statistics` over the critical-state window; each is reported as
the mean ± standard error over the packings, and as the paired difference to the paper's
point (μ = 0.5, μ_r = 0) on the same packings (common random numbers: the packings' own
scatter cancels).

Writes ``OUT/rolling_friction/``: ``sweep.json`` (the table, the inertial number, the cost),
``table.md`` (the table as Markdown, from ``sweep.json``), ``section.md`` (the reports'
section: :func:`section`, every sentence from the numbers), ``rolling_friction.png`` (the three
statistics against the coefficient, both sweeps) and the
run folder ``run/`` (resumed from its checkpoint if interrupted; a finished one is analysed
again without rerunning).

Run:  python experiments/rolling_friction.py [--seeds 6] [--disks 676] [--increment 2e-6]
      [--dt-ratio 0.2] [--out results] [--quiet]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

#: (μ, μ_r) of the batch: the rolling sweep at the paper's μ, then the sliding sweep at μ_r = 0.
ROLLING = (0.0, 0.05, 0.1, 0.2, 0.3)
SLIDING = (0.1, 0.3, 0.7, 0.9)
COMBINATIONS = tuple((0.5, m) for m in ROLLING) + tuple((mu, 0.0) for mu in SLIDING)
STATISTICS = ("mean_coordination", "rattler_fraction", "porosity", "q_over_p")
LABELS = {"mean_coordination": "n̄ (load-bearing)", "rattler_fraction": "rattler fraction",
          "porosity": "porosity", "q_over_p": "q/p"}


def run_batch(folder: Path, seeds: int, disks: int, increment: float, dt_ratio: float,
              progress: bool):
    """Compact ``seeds`` packings and shear each under every combination, one batch
    (resumed from the folder's checkpoint if there is one). Returns (scene, wall seconds
    of this call's compaction and shear, particle-steps of the shear)."""
    import dataclasses

    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import runs
    from granjax.dem import Scene, compact, shear

    scene = Scene(increment=increment, dt_ratio=dt_ratio).with_disks(disks)
    wall = {}
    if (folder / runs.CHECKPOINT).exists():
        scene = Scene.from_json(runs.checkpoint_info(folder)["scene"])
        t0 = time.perf_counter()
        shear(scene, None, out=folder, resume=True, progress=progress)
        wall["shear_resumed"] = time.perf_counter() - t0
        return scene, wall
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    packed = compact(scene, list(range(seeds)), progress=progress)
    wall["compaction"] = time.perf_counter() - t0
    # every packing under every combination: assembly k = combination k // seeds, packing
    # k % seeds
    k = len(COMBINATIONS)
    batch = packed.select([s for _ in range(k) for s in range(seeds)])
    mu = np.repeat([c[0] for c in COMBINATIONS], seeds)
    mu_r = np.repeat([c[1] for c in COMBINATIONS], seeds)
    batch = dataclasses.replace(batch, friction=mu, rolling_friction=mu_r)
    t0 = time.perf_counter()
    shear(scene, batch, out=folder, progress=progress)
    wall["shear"] = time.perf_counter() - t0
    return scene, wall


def analyse(folder: Path, seeds: int) -> dict:
    """The table: per combination the mean ± s.e. over packings of each statistic, and its
    paired difference to (0.5, 0) with its s.e."""
    from granjax import analysis

    stats = analysis.run_statistics(folder)
    order = np.argsort(stats.assemblies)
    values = {s: np.asarray(getattr(stats, s), np.float64)[order].reshape(
        len(COMBINATIONS), seeds) for s in STATISTICS}
    base = COMBINATIONS.index((0.5, 0.0))
    rows = []
    for c, (mu, mu_r) in enumerate(COMBINATIONS):
        row = {"friction": mu, "rolling_friction": mu_r}
        for s in STATISTICS:
            v = values[s][c]
            d = v - values[s][base]
            row[s] = float(np.mean(v))
            row[f"{s}_sem"] = float(np.std(v, ddof=1) / np.sqrt(seeds))
            row[f"d_{s}"] = float(np.mean(d))
            row[f"d_{s}_sem"] = float(np.std(d, ddof=1) / np.sqrt(seeds))
        rows.append(row)
    return {"rows": rows, "inertial_number": float(np.mean(stats.inertial_number)),
            "snapshot_strains": list(stats.snapshot_strains)}


def figure(table: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table["rows"]
    rolling = [r for r in rows if r["friction"] == 0.5]
    sliding = sorted([r for r in rows if r["rolling_friction"] == 0.0],
                     key=lambda r: r["friction"])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, s in zip(axes, STATISTICS[:3], strict=True):
        ax.errorbar([r["rolling_friction"] for r in rolling], [r[s] for r in rolling],
                    yerr=[r[f"{s}_sem"] for r in rolling], marker="o", capsize=3,
                    label="rolling μ_r (μ = 0.5)")
        ax.errorbar([r["friction"] for r in sliding], [r[s] for r in sliding],
                    yerr=[r[f"{s}_sem"] for r in sliding], marker="s", capsize=3,
                    label="sliding μ (μ_r = 0)")
        ax.set_xlabel("coefficient")
        ax.set_ylabel(LABELS[s])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"critical state at I = {table['inertial_number']:.2g}: one batch, "
                 f"{table['packings']} packings per point")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def markdown(table: dict) -> str:
    """The table of ``sweep.json`` as Markdown: one row per (mu, mu_r), each statistic as mean
    ± s.e. over the packings and its paired difference to (0.5, 0)."""
    head = "| μ | μ_r | " + " | ".join(f"{LABELS[s]} | Δ {LABELS[s]}" for s in STATISTICS)
    lines = [head + " |", "|" + "---|" * (2 + 2 * len(STATISTICS))]
    for r in table["rows"]:
        cells = [f"{r['friction']:g}", f"{r['rolling_friction']:g}"]
        for s in STATISTICS:
            cells.append(f"{r[s]:.4f} ± {r[s + '_sem']:.4f}")
            cells.append("—" if (r["friction"], r["rolling_friction"]) == (0.5, 0.0)
                         else f"{r['d_' + s]:+.4f} ± {r['d_' + s + '_sem']:.4f}")
        lines.append("| " + " | ".join(cells) + " |")
    return (f"Critical state (strains {table['snapshot_strains'][0]:g}–"
            f"{table['snapshot_strains'][-1]:g}) at I = {table['inertial_number']:.3g}, "
            f"{table['packings']} packings per row, one batch of {table['assemblies']} "
            f"assemblies of {table['disks']} disks; Δ: paired difference to μ = 0.5, "
            "μ_r = 0 on the same packings.\n\n" + "\n".join(lines) + "\n")


def _z(d: float, se: float) -> str:
    return f"{abs(d) / se:.0f} s.e." if se > 0 else "exact"


def section(table: dict, reference: dict | None = None) -> str:
    """The reports' section (``granjax reproduce`` includes ``results/rolling_friction/
    section.md``): the command, the table, the figure, and sentences computed from the table
    (the largest μ_r against the largest μ, each change with its paired s.e.), and, with
    ``reference`` (``granjax reproduce``'s ``friction_sweep`` of summary.json), this batch's
    μ sweep beside that one's n̄."""
    rows = table["rows"]
    base = next(r for r in rows if (r["friction"], r["rolling_friction"]) == (0.5, 0.0))
    roll = max((r for r in rows if r["friction"] == 0.5), key=lambda r: r["rolling_friction"])
    slide = max((r for r in rows if r["rolling_friction"] == 0.0), key=lambda r: r["friction"])

    def change(r, s):
        return f"{r['d_' + s]:+.4f} ± {r['d_' + s + '_sem']:.4f}"

    por_r, por_s = roll["d_porosity"], slide["d_porosity"]
    times = f"{por_r / por_s:.0f} times" if por_s > 0 else "unlike"
    text = [
        "```sh", "python experiments/rolling_friction.py   # writes results/rolling_friction/",
        "```", "",
        f"One batch of {table['assemblies']} assemblies ({table['disks']} disks): the same "
        f"{table['packings']} packings under each (μ, μ_r) of the table, at I = "
        f"{table['inertial_number']:.2g}; critical-state window ε = "
        f"{table['snapshot_strains'][0]:g}–{table['snapshot_strains'][-1]:g}; Δ is the paired "
        f"difference to μ = {base['friction']:g}, μ_r = 0 on the same packings.", "",
        markdown(table).split("\n\n", 1)[1].rstrip(), "",
        "![rolling friction](rolling_friction.png)", "",
        f"At μ_r = {roll['rolling_friction']:g} the porosity changes by "
        f"{change(roll, 'porosity')} ({_z(por_r, roll['d_porosity_sem'])}), at μ = "
        f"{slide['friction']:g} (μ_r = 0) by {change(slide, 'porosity')}: rolling resistance "
        f"moves it {times} as much as sliding friction does. n̄ changes by "
        f"{change(roll, 'mean_coordination')} against {change(slide, 'mean_coordination')}, "
        f"the rattler fraction by {change(roll, 'rattler_fraction')} against "
        f"{change(slide, 'rattler_fraction')}, q/p by {change(roll, 'q_over_p')} against "
        f"{change(slide, 'q_over_p')}.",
    ]
    if reference:
        pairs = []
        for mu, dem, sem in zip(reference["friction"], reference["dem"], reference["dem_sem"],
                                strict=True):
            mine = next((r for r in rows if r["friction"] == mu and r["rolling_friction"] == 0),
                        None)
            if mine is None:
                continue
            se = (sem**2 + mine["mean_coordination_sem"] ** 2) ** 0.5
            pairs.append(f"μ = {mu:g}: {mine['mean_coordination']:.3f} here, {dem:.3f} there "
                         f"({abs(mine['mean_coordination'] - dem) / se:.1f} s.e.)")
        text += ["", f"Beside `granjax reproduce`'s friction sweep (its own packings, I = "
                 f"{reference.get('inertial_number', float('nan')):.2g}): " + "; ".join(pairs)
                 + "."]
    return "\n".join(text) + "\n"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=6, help="packings per combination")
    parser.add_argument("--disks", type=int, default=676)
    parser.add_argument("--increment", type=float, default=2e-6)
    parser.add_argument("--dt-ratio", type=float, default=0.2,
                        help="time step in t_c (0.2 with increment 2e-6: I = 9.2e-4, the "
                        "inertial number of granjax reproduce's friction sweep)")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    from granjax import io

    out = args.out / "rolling_friction"
    folder = out / "run"
    done = out / "sweep.json"
    from granjax import runs

    previous = json.loads(done.read_text()) if done.exists() else {}
    b = len(COMBINATIONS) * args.seeds
    last = folder / runs.SNAPSHOTS / runs.snapshot_name(b - 1, 0.25)
    wall = {}
    if not last.exists():
        _, wall = run_batch(folder, args.seeds, args.disks, args.increment, args.dt_ratio,
                            not args.quiet)
    table = analyse(folder, args.seeds)
    steps = int(round(0.25 / args.increment))
    table.update(packings=args.seeds, assemblies=b, disks=args.disks, increment=args.increment,
                 dt_ratio=args.dt_ratio,
                 combinations=[list(c) for c in COMBINATIONS],
                 particle_steps=float(b * args.disks * steps),
                 wall_seconds=wall or previous.get("wall_seconds", {}))
    io.atomic_write_json(done, table)
    io.atomic_write_text(out / "table.md", markdown(table))
    ref = Path(__file__).resolve().parents[1] / "results" / "reproduce" / "summary.json"
    reference = json.loads(ref.read_text()).get("friction_sweep") if ref.exists() else None
    io.atomic_write_text(out / "section.md", section(table, reference))
    figure(table, out / "rolling_friction.png")
    if not args.quiet:
        for r in table["rows"]:
            print(f"mu {r['friction']:.2f} mu_r {r['rolling_friction']:.2f}: "
                  + "  ".join(f"{s} {r[s]:.4f}±{r[s + '_sem']:.4f} "
                              f"(d {r['d_' + s]:+.4f}±{r['d_' + s + '_sem']:.4f})"
                              for s in STATISTICS))
    return table


if __name__ == "__main__":
    main()
