"""Figures (matplotlib). Core modules never import this; it imports them only for types (and
:data:`granjax.runs.WINDOW`, the default shaded window).

Topology figures (:func:`plot_particle_graph`, paper Fig. 1 style, and :func:`plot_histograms`)
draw on a headless ``matplotlib.figure.Figure`` (no pyplot state) and save PNGs atomically.
"""

from __future__ import annotations

import io as _io
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from granjax.runs import WINDOW

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from granjax import topology


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg",) and not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has_display() -> bool:
    import os

    return bool(os.environ.get("DISPLAY")) or "ipykernel" in __import__("sys").modules


def plot_stability_map(panels: Sequence[tuple], max_iter: int):
    """Convergence of each solver method over (n̄, start).

    Args:
      panels: sequence of (problem label, method, ns (P,), converged (P, S) bool,
        iterations (P, S) int); one row of panels per problem, one column per method.
      max_iter: the largest iteration bound used (top of the log colour scale).

    Returns:
      The matplotlib Figure: colour = iterations to converge, grey = failed.
    """
    plt = _plt()
    problems = list(dict.fromkeys(p[0] for p in panels))
    methods = list(dict.fromkeys(p[1] for p in panels))
    fig, axes = plt.subplots(
        len(problems),
        len(methods),
        figsize=(4 * len(methods), 2.2 * len(problems)),
        squeeze=False,
        constrained_layout=True,
    )
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.75")
    im = None
    for label, method, ns, conv, its in panels:
        ax = axes[problems.index(label), methods.index(method)]
        data = np.where(conv, its, np.nan).T.astype(float)
        im = ax.imshow(
            np.log10(np.maximum(data, 1)),
            aspect="auto",
            origin="lower",
            cmap=cmap,
            vmin=0,
            vmax=np.log10(max_iter),
            extent=(ns[0], ns[-1], -0.5, data.shape[0] - 0.5),
            interpolation="nearest",
        )
        ax.set_title(f"{label}: {method}", fontsize=9)
        ax.set_xlabel("mean coordination n̄")
        ax.set_ylabel("start (0 = default)")
    if im is not None:
        fig.colorbar(im, ax=axes, label="log10 iterations (grey: not converged)")
    return fig


def plot_distributions(curves: Sequence[tuple], xlabel: str, title: str = "", measured=None):
    """Bar/line chart of probability distributions over an integer variable.

    Args:
      curves: sequence of (label, values (K,), probabilities (K,)).
      xlabel: axis label (e.g. "coordination number n").
      title: figure title.
      measured: optional (label, values, probabilities) drawn as bars (e.g. DEM).

    Returns:
      The matplotlib Figure.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5), constrained_layout=True)
    if measured is not None:
        lab, v, p = measured
        ax.bar(np.asarray(v), np.asarray(p), color="0.8", label=lab)
    for lab, v, p in curves:
        ax.plot(np.asarray(v), np.asarray(p), marker="o", label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("probability")
    if title:
        ax.set_title(title)
    ax.legend()
    return fig


# --- topology figures ---------------------------------------------------------------------

SMALL_VOIDS = (3, 4)
"""Valences drawn orange (paper Fig. 1: "clusters of small voids")."""
LARGE_VOIDS = 6
"""Valences from this one up are drawn green ("large voids")."""


def save_png(fig, path: str | os.PathLike, dpi: int = 150, tight: bool = True) -> None:
    """Writes ``fig`` as a PNG atomically (temporary file, then rename); ``tight``: the
    bounding box fitted to the drawing (one more draw), else the figure's own margins."""
    from granjax import io as gio

    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    gio.atomic_write_bytes(path, buf.getvalue())


def plot_particle_graph(
    snapshot: topology.Snapshot,
    graph: topology.ContactGraph | None = None,
    faces: topology.Faces | None = None,
    *,
    path: str | os.PathLike | None = None,
    tiles: int = 1,
    force_tol: float = 0.0,
    title: str | None = None,
    size: float = 6.0,
    zoom: float = 1.0,
) -> Figure:
    """The particle graph in the style of paper Fig. 1 (a headless ``Figure``, no pyplot).

    Disks faint, load-bearing contacts as lines between centres, rattlers (and islands) red,
    voids of valence 3 and 4 orange and of valence >= 6 green. Periodic images are drawn and
    clipped to the cell, so contacts and voids that cross the boundary are whole.

    Args:
      snapshot: the :class:`~granjax.topology.Snapshot`.
      graph: its load-bearing graph (default: computed with ``force_tol``).
      faces: its faces (default: computed).
      path: if given, the figure is also written there as a PNG (atomically).
      tiles: periodic tiling, ``tiles x tiles`` cells (1: the cell alone).
      force_tol: normal-force threshold when ``graph`` is computed here.
      title: axes title (default: the snapshot's source).
      size: figure width in inches.
      zoom: >= 1; draws a square window of side (shorter cell side) / zoom at the centre of
        the cell (paper Fig. 1c, "detail").

    Returns:
      The matplotlib ``Figure``.
    """
    from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from granjax import topology

    if tiles < 1:
        raise ValueError(f"tiles: {tiles}, expected >= 1")
    if not zoom >= 1:
        raise ValueError(f"zoom: {zoom}, expected >= 1")
    if graph is None:
        graph = topology.load_bearing_graph(snapshot, force_tol=force_tol)
    if faces is None:
        faces = topology.faces(graph)
    box = snapshot.box
    corners = np.array([[0, 0], [tiles, 0], [tiles, tiles], [0, tiles]]) @ box.T
    span = corners.max(axis=0) - corners.min(axis=0)
    fig = Figure(figsize=(size, size * span[1] / span[0]))
    ax = fig.add_subplot(1, 1, 1)
    clip = Polygon(corners, closed=True, facecolor="none", edgecolor="0.4", lw=0.8)
    ax.add_patch(clip)
    shifts = [np.array([a, b]) @ box.T for a in range(-1, tiles + 1) for b in range(-1, tiles + 1)]

    # voids: unwrapped polygons of the non-wrapping faces (reference copies)
    walk_pos = faces.node_positions[faces.origin] + faces.offset @ box.T
    polys, colors = [], []
    for f in np.flatnonzero(~faces.wrapping):
        l = int(faces.valence[f])
        if l in SMALL_VOIDS:
            color = (1.0, 0.55, 0.0, 0.55)
        elif l >= LARGE_VOIDS:
            color = (0.1, 0.6, 0.2, 0.45)
        else:
            continue
        poly = walk_pos[faces.face_walk(f)]
        for s in shifts:
            polys.append(poly + s)
            colors.append(color)
    if polys:
        pc = PolyCollection(polys, facecolors=colors, edgecolors="none", zorder=1)
        ax.add_collection(pc)
        pc.set_clip_path(clip)

    # disks: faint, rattlers and islands red
    lb = graph.load_bearing
    face = np.where(lb[:, None], [[0.6, 0.6, 0.6, 0.18]], [[0.85, 0.1, 0.1, 0.7]])
    offsets = np.concatenate([snapshot.positions + s for s in shifts])
    diam = np.tile(2 * snapshot.radii, len(shifts))
    ec = EllipseCollection(
        diam,
        diam,
        np.zeros_like(diam),
        units="x",
        offsets=offsets,
        offset_transform=ax.transData,
        facecolors=np.tile(face, (len(shifts), 1)),
        edgecolors=(0.3, 0.3, 0.3, 0.35),
        linewidths=0.3,
        zorder=2,
    )
    ax.add_collection(ec)
    ec.set_clip_path(clip)

    # load-bearing contacts
    start = graph.positions[graph.edges[:, 0]]
    segs = np.stack([start, start + graph.branch], axis=1)
    lines = np.concatenate([segs + s for s in shifts]) if len(segs) else np.zeros((0, 2, 2))
    lc = LineCollection(lines, colors="k", linewidths=0.7, zorder=3)
    ax.add_collection(lc)
    lc.set_clip_path(clip)

    pad = 0.02 * span.max()
    ax.set_xlim(corners[:, 0].min() - pad, corners[:, 0].max() + pad)
    ax.set_ylim(corners[:, 1].min() - pad, corners[:, 1].max() + pad)
    if zoom > 1:
        centre = corners.mean(axis=0)
        half = 0.5 * span.min() / zoom  # a square window
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(title if title is not None else snapshot.source, fontsize=8)
    if path is not None:
        save_png(fig, path)
    return fig


def _upper(p: np.ndarray, mass: float = 0.999) -> int:
    """Smallest value below which ``mass`` of the probability lies (the plotted range)."""
    if p.size == 0 or p.sum() == 0:
        return 1
    return int(np.searchsorted(np.cumsum(p), mass * p.sum()) + 1)


def plot_histograms(
    stats: topology.GraphStatistics,
    journal_stats: topology.JournalStatistics | None = None,
    *,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Pooled coordination and valence histograms (P_n, P_l), and P_{l,ΔM} if given.

    Args:
      stats: pooled :class:`~granjax.topology.GraphStatistics`.
      journal_stats: pooled :class:`~granjax.topology.JournalStatistics` (optional panel).
      path: if given, the figure is also written there as a PNG (atomically).

    Returns:
      The matplotlib ``Figure`` (valence axes cut where 99.9 % of the voids are counted).
    """
    from matplotlib.figure import Figure

    panels = 3 if journal_stats is not None and journal_stats.total else 2
    fig = Figure(figsize=(4.0 * panels, 3.2))
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.16, top=0.9, wspace=0.3)
    ax = fig.add_subplot(1, panels, 1)
    pn = stats.coordination_probabilities
    ax.bar(np.arange(pn.size), pn, color="0.35")
    ax.set_xlabel("coordination n")
    ax.set_ylabel("P_n")
    ax.set_title(f"n̄ = {stats.mean_coordination:.3f}", fontsize=9)
    ax = fig.add_subplot(1, panels, 2)
    pl = stats.valence_probabilities
    top = _upper(pl)
    ax.bar(np.arange(pl.size), pl, color="tab:green")
    ax.set_xlim(-0.5, top + 0.5)
    ax.set_xlabel("valence l")
    ax.set_ylabel("P_l")
    ax.set_title(f"l̄ = {stats.mean_valence:.3f}", fontsize=9)
    if panels == 3:
        ax = fig.add_subplot(1, panels, 3)
        p = journal_stats.probabilities
        im = ax.imshow(np.where(p > 0, p, np.nan).T, origin="lower", cmap="viridis")
        ax.set_xlim(-0.5, top + 0.5)
        ax.set_ylim(-0.5, top - 0.5)
        fig.colorbar(im, ax=ax, label="P_{l,ΔM}")
        ax.set_xlabel("l")
        ax.set_ylabel("ΔM")
        ax.set_title(f"H_l = {journal_stats.entropy:.3f}", fontsize=9)
    if path is not None:
        save_png(fig, path, dpi=120, tight=False)
    return fig


def plot_journal(
    faces: topology.Faces,
    journal: topology.Journal,
    *,
    path: str | os.PathLike | None = None,
    size: float = 6.0,
) -> Figure:
    """The patch a journal built, in the lifted plane, faces coloured by their order.

    Shows how the spiral of paper Fig. 2a grows from the seed (dark) outward (light), with
    the seed vertex marked; notches left by pseudo-faces show up as late (light) faces deep
    inside the patch.

    Args:
      faces: the map the journal ran on (a particle graph's or void graph's
        :class:`~granjax.topology.Faces`, with node positions).
      journal: its :class:`~granjax.topology.Journal`.
      path: if given, the figure is also written there as a PNG (atomically).
      size: figure width in inches.

    Returns:
      The matplotlib ``Figure``.
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    box = faces.box
    walk_pos = faces.node_positions[faces.origin] + faces.offset @ box.T
    real = ~journal.pseudo
    polys = [
        walk_pos[faces.face_walk(f)] + box @ c
        for f, c in zip(journal.faces[real].tolist(), journal.cells[real], strict=True)
    ]
    fig = Figure(figsize=(size, size))
    ax = fig.add_subplot(1, 1, 1)
    pc = PolyCollection(
        polys, array=np.arange(len(polys)), cmap="viridis", edgecolors="k", linewidths=0.3
    )
    ax.add_collection(pc)
    fig.colorbar(pc, ax=ax, label="order of addition (real faces)", shrink=0.8)
    seed = faces.node_positions[journal.seed_vertex]
    seed_walk = faces.face_walk(journal.seed_face)
    at = faces.origin[seed_walk] == journal.seed_vertex
    seed = seed + faces.offset[seed_walk][at][0] @ box.T
    ax.plot(*seed, "r*", ms=10)
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_title(
        f"{journal.num_real} real faces, {int(journal.pseudo.sum())} pseudo-faces, "
        f"perimeter {journal.perimeter}",
        fontsize=9,
    )
    if path is not None:
        save_png(fig, path)
    return fig


# --- figures of the reproduction (granjax reproduce, experiments/fig*.py) ---------------------


def _figure(ncols: int = 1, width: float = 4.6, height: float = 3.4):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), constrained_layout=True)
    return fig, [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]


def plot_stress_porosity(strain, q_over_p, porosity, *, peak_strain=None, critical_strain=None,
                         window=WINDOW, snapshots=(), label: str = ""):
    """Paper Fig. 3: q/p and porosity against strain, assembly mean with ±1 std and ±1 s.e.

    Args:
      strain: (S,) engineering strain −ε11.
      q_over_p, porosity: (B, S) per assembly.
      peak_strain, critical_strain: marked as vertical lines (NaN/None: not drawn).
      window: the critical-state window, shaded.
      snapshots: snapshot strains, marked on the top axis.
      label: text for the title (e.g. the inertial number).

    Returns:
      The matplotlib Figure.
    """
    strain = np.asarray(strain, dtype=float)
    fig, axes = _figure(2)
    for ax, y, name in ((axes[0], q_over_p, "q/p"), (axes[1], porosity, "porosity")):
        y = np.atleast_2d(np.asarray(y, dtype=float))
        m = y.mean(0)
        sd = y.std(0, ddof=1) if y.shape[0] > 1 else np.zeros_like(m)
        se = sd / np.sqrt(y.shape[0])
        ax.fill_between(100 * strain, m - sd, m + sd, color="tab:blue", alpha=0.15, lw=0,
                        label="±1 std")
        ax.fill_between(100 * strain, m - se, m + se, color="tab:blue", alpha=0.35, lw=0,
                        label="±1 s.e.")
        ax.plot(100 * strain, m, color="tab:blue", lw=1, label=f"mean of {y.shape[0]}")
        ax.axvspan(100 * window[0], 100 * window[1], color="0.9", zorder=0)
        for s, style, lab in ((peak_strain, "--", "peak"), (critical_strain, ":", "critical")):
            if s is not None and np.isfinite(s):
                ax.axvline(100 * s, color="k", ls=style, lw=1, label=f"{lab} {100 * s:.1f} %")
        for s in snapshots:
            ax.plot([100 * s], [1.0], marker="v", color="0.4", ms=4, clip_on=False,
                    transform=ax.get_xaxis_transform())
        ax.set_xlabel("strain −ε11 (%)")
        ax.set_ylabel(name)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Stress and porosity (paper Fig. 3){' — ' + label if label else ''}",
                 fontsize=9)
    return fig


def plot_journal_probabilities(valences, measured, model, seeds=None, *, measured_entropy=None,
                               model_entropy=None, label: str = ""):
    """Paper Fig. 4: P_{l,ΔM} of the journals for some valences l against Model I.

    Args:
      valences: the l shown (paper: 5 and 7).
      measured: (L, L) pooled journal P_{l,ΔM} (rows l, columns ΔM).
      model: (L', L') Model I P_{l,ΔM} on the same indexing (rows l, columns ΔM).
      seeds: optional (K, L'', L'') P_{l,ΔM} of one graph from K seeds (box plots).
      measured_entropy, model_entropy: H_l printed in the title.
      label: extra title text.

    Returns:
      The matplotlib Figure.
    """
    fig, axes = _figure(len(valences))
    for ax, l in zip(axes, valences, strict=True):
        dm = np.arange(1, l)

        def cells(p, dm=dm, l=l):
            p = np.asarray(p, dtype=float)
            return np.array([p[l, m] if l < p.shape[0] and m < p.shape[1] else 0.0 for m in dm])

        ax.bar(dm, cells(measured), color="0.75", label="DEM journals (pooled)")
        ax.plot(dm, cells(model), "o-", color="tab:red", label="Model I")
        if seeds is not None and len(seeds):
            data = [np.asarray(seeds)[:, l, m] if l < seeds.shape[1] else np.zeros(len(seeds))
                    for m in dm]
            ax.boxplot(data, positions=dm, widths=0.35, manage_ticks=False,
                       flierprops={"markersize": 2})
        ax.set_xlabel("ΔM")
        ax.set_ylabel(f"P(l = {l}, ΔM)")
        ax.set_title(f"l = {l}", fontsize=9)
    axes[0].legend(fontsize=7)
    txt = ""
    if measured_entropy is not None and model_entropy is not None:
        txt = f": H_l measured {measured_entropy:.3f}, Model I {model_entropy:.3f}"
    fig.suptitle(f"Journal probabilities (paper Fig. 4){txt}{' — ' + label if label else ''}",
                 fontsize=9)
    return fig


def plot_distribution_panels(panels: Sequence[dict], title: str = ""):
    """Several model-against-DEM panels (paper Figs. 5, 8, 10).

    Args:
      panels: each a dict with ``xlabel``, ``title``, ``measured`` = (label, values,
        probabilities) drawn as bars, and ``curves`` = [(label, values, probabilities), ...].
      title: figure title.

    Returns:
      The matplotlib Figure.
    """
    fig, axes = _figure(len(panels))
    for ax, p in zip(axes, panels, strict=True):
        lab, v, q = p["measured"]
        ax.bar(np.asarray(v), np.asarray(q), color="0.75", label=lab)
        for lab, v, q in p["curves"]:
            ax.plot(np.asarray(v), np.asarray(q), "o-", ms=4, label=lab)
        ax.set_xlabel(p["xlabel"])
        ax.set_ylabel("probability")
        ax.set_title(p.get("title", ""), fontsize=9)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def plot_friction_sweep(friction, dem, dem_sem, model_friction, model, *, label: str = ""):
    """Paper Fig. 9: load-bearing n̄ against μ, DEM (mean ± s.e.) beside Model II's curve."""
    fig, (ax,) = _figure(1)
    ax.errorbar(friction, dem, yerr=dem_sem, fmt="o", color="k", capsize=3, label="DEM")
    ax.plot(model_friction, model, "-", color="tab:red", label="Model II")
    ax.set_xlabel("friction coefficient μ")
    ax.set_ylabel("mean coordination n̄ (load-bearing)")
    ax.set_title(f"n̄ against μ (paper Fig. 9){' — ' + label if label else ''}", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def plot_limit_fits(fits: Sequence[tuple], paper: Sequence[float | None] = ()):
    """The quasi-static extrapolations x(I) = x0 + a I^b, one panel per statistic.

    Args:
      fits: (label, LimitFit or None, inertial (K,), mean (K,), sem (K,)) per statistic.
      paper: the paper's value per statistic (dashed line; None: none).

    Returns:
      The matplotlib Figure.
    """
    fig, axes = _figure(len(fits))
    paper = list(paper) + [None] * (len(fits) - len(paper))
    for ax, (lab, fit, inertial, mean, sem), ref in zip(axes, fits, paper, strict=True):
        ax.errorbar(inertial, mean, yerr=sem, fmt="o", color="k", capsize=3, label="DEM runs")
        if fit is not None:
            grid = np.geomspace(min(inertial) / 30, max(inertial), 100)
            ax.plot(grid, fit(grid), "-", color="tab:blue",
                    label=f"x0 + a I^b (b = {fit.b:.2g}): x0 = {fit.x0:.3f} ± "
                    f"{fit.x0_sem:.3f}")
            ax.axhline(fit.x0, color="tab:blue", lw=0.6, ls=":")
        if ref is not None:
            ax.axhline(ref, color="tab:red", ls="--", lw=1, label=f"paper {ref}")
        ax.set_xscale("log")
        ax.set_xlabel("inertial number I")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7)
    fig.suptitle("Quasi-static limit I → 0", fontsize=9)
    return fig


def plot_deficits(groups: Sequence[tuple], paper: Sequence[float] | None = None):
    """Histograms of the deficit angles (degrees) per particle size with the paper's means.

    Args:
      groups: (label, deficits (K,) degrees) per size.
      paper: the paper's mean per size (degrees; default :data:`granjax.paper.DEFICIT_SMALL_DEG`,
        :data:`granjax.paper.DEFICIT_LARGE_DEG`).
    """
    if paper is None:
        from granjax import paper as _paper

        paper = (_paper.DEFICIT_SMALL_DEG, _paper.DEFICIT_LARGE_DEG)
    fig, (ax,) = _figure(1)
    colors = ("tab:orange", "tab:green", "tab:blue")
    for k, (lab, d) in enumerate(groups):
        d = np.asarray(d, dtype=float)
        d = d[np.isfinite(d)]
        c = colors[k % len(colors)]
        ax.hist(d, bins=40, histtype="step", density=True, color=c,
                label=f"{lab}: mean {d.mean():.1f}°" if d.size else lab)
        if d.size:
            ax.axvline(d.mean(), color=c, lw=1)
        if k < len(paper):
            ax.axvline(paper[k], color=c, ls="--", lw=1, label=f"paper {paper[k]:.0f}°")
    ax.set_xlabel("deficit angle 2π − Σθ (degrees)")
    ax.set_ylabel("density")
    ax.set_title("Deficit angles at the critical state", fontsize=9)
    ax.legend(fontsize=7)
    return fig


# --- fabric and force networks ----------------------------------------------------------------


def plot_fabric(
    stats: topology.FabricStatistics,
    *,
    bins: int = 36,
    bin_width: float = 0.1,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Rose diagram of the contact directions and P(f/⟨f⟩) of the normal forces.

    Left: the histogram of the load-bearing contact directions on [0, 2π) (each contact counted
    at θ and θ + π; density per radian) with the fitted
    :math:`E(θ) = (1 + a_c \\cos 2(θ − θ_c)) / 2π`. Right: the normal-force density on log
    axes (log P against f/⟨f⟩, where an exponential is a line) with the tail fit
    :math:`P \\propto e^{-β f/⟨f⟩}` over f > ⟨f⟩.

    Args:
      stats: :class:`~granjax.topology.FabricStatistics` of a graph or pooled.
      bins: > 0, direction bins on [0, π) (mirrored onto [π, 2π)).
      bin_width: > 0, force bin width in units of ⟨f_n⟩.
      path: if given, the figure is also written there as a PNG (atomically).

    Returns:
      The matplotlib ``Figure``.

    Raises:
      ValueError: for ``bins`` < 1 or a ``bin_width`` that is not finite and > 0.
    """
    from matplotlib.figure import Figure

    from granjax import topology as _topology

    if int(bins) != bins or bins < 1:
        raise ValueError(f"bins: {bins!r}, expected an integer >= 1")
    edges_f, density_f = _topology.force_distribution(stats, bin_width)
    fig = Figure(figsize=(8.4, 3.6))
    fig.subplots_adjust(left=0.03, right=0.98, bottom=0.14, top=0.9, wspace=0.15)
    ax = fig.add_subplot(1, 2, 1)  # the rose on plain axes: a polygon, no polar projection
    theta = stats.contact_directions
    counts = np.bincount(
        np.minimum((theta / np.pi * bins).astype(np.int64), bins - 1), minlength=bins
    )
    width = np.pi / bins
    density = np.tile(counts / max(theta.size, 1) / (2.0 * width), 2)  # per radian, [0, 2π)
    ends = width * np.arange(2 * bins + 1)
    arc = np.stack([ends[:-1], ends[1:]], axis=1).ravel()  # each bin's arc at its density
    radius = np.repeat(density, 2)
    ax.fill(radius * np.cos(arc), radius * np.sin(arc), color="0.75", ec="0.4", lw=0.5,
            label="contacts")
    phi = np.linspace(0.0, 2.0 * np.pi, 361)
    top = float(density.max()) if density.size else 1.0 / np.pi
    for r in (0.5 / (2.0 * np.pi), 1.0 / (2.0 * np.pi), 1.5 / (2.0 * np.pi)):
        ax.plot(r * np.cos(phi), r * np.sin(phi), color="0.85", lw=0.5, zorder=0)
    a_c, theta_c = stats.fabric_anisotropy, stats.fabric_direction
    if np.isfinite(a_c):
        fit = (1.0 + a_c * np.cos(2.0 * (phi - theta_c))) / (2.0 * np.pi)
        label = "(1 + a_c cos 2(θ − θ_c))/2π"
        ax.plot(fit * np.cos(phi), fit * np.sin(phi), "tab:red", label=label)
        top = max(top, float(fit.max()))
    ax.set_xlim(-1.15 * top, 1.15 * top)
    ax.set_ylim(-1.15 * top, 1.15 * top)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"contact directions: a_c = {a_c:.3f}, θ_c = {np.degrees(theta_c):.1f}°",
                 fontsize=9)
    ax.legend(loc="lower left", fontsize=7, frameon=False)
    ax = fig.add_subplot(1, 2, 2)
    if density_f.size:
        x = 0.5 * (edges_f[1:] + edges_f[:-1])
        seen = density_f > 0
        ax.semilogy(x[seen], density_f[seen], "o", ms=3, color="0.3", label="DEM")
        beta = stats.force_tail_exponent
        if np.isfinite(beta) and stats.contacts:
            share = stats.tail_contacts / stats.contacts
            xs = np.linspace(1.0, float(edges_f[-1]), 50)
            ax.semilogy(xs, share * beta * np.exp(-beta * (xs - 1.0)), "tab:red",
                        label=f"exp(−β f/⟨f⟩), β = {beta:.2f}")
        ax.legend(fontsize=7)
    ax.axvline(1.0, color="0.6", lw=0.6, ls=":")
    ax.minorticks_off()  # the log axis's minor ticks are most of the drawing's time
    ax.set_xlabel("f_n / ⟨f_n⟩")
    ax.set_ylabel("P(f_n / ⟨f_n⟩)")
    ax.set_title(
        f"a_n = {stats.force_anisotropy_normal:.3f}, a_t = "
        f"{stats.force_anisotropy_tangential:.3f}; q/p = {stats.stress_ratio:.3f} vs "
        f"(a_c + a_n + a_t)/2 = {stats.stress_ratio_reconstructed:.3f}",
        fontsize=8,
    )
    if path is not None:
        save_png(fig, path, dpi=120, tight=False)
    return fig


def fabric_figure(
    items: Sequence,
    *,
    friction: float | None = None,
    path: str | os.PathLike | None = None,
) -> tuple[topology.FabricStatistics, Figure]:
    """The pooled fabric and force statistics of many snapshots and their figure.

    Args:
      items: :class:`~granjax.topology.Snapshot` objects, snapshot paths, or
        ``(snapshot, graph)`` pairs (graph: its load-bearing graph), at least one.
      friction: μ for the sliding test (default: each snapshot's ``meta["friction"]``).
      path: if given, the figure is also written there as a PNG.

    Returns:
      ``(pooled, figure)``: the pooled :class:`~granjax.topology.FabricStatistics`
      (``pooled.as_dict()`` for JSON) and the :func:`plot_fabric` figure.

    Raises:
      ValueError: as :func:`granjax.topology.fabric_summary` and
        :func:`granjax.topology.read_snapshot`.
    """
    from granjax import topology as _topology

    resolved = [
        _topology.read_snapshot(item) if isinstance(item, (str, os.PathLike)) else item
        for item in items
    ]
    _, pooled = _topology.fabric_summary(resolved, friction=friction)
    return pooled, plot_fabric(pooled, path=path)
