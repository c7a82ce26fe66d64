"""Figures (matplotlib). Core modules never import this; it imports them only for types."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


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
