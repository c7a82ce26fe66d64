"""Run-level statistics of biaxial DEM runs and their quasi-static (I -> 0) limit (numpy).

One implementation shared by ``granjax reproduce``, the speed-accuracy study and the DEM
validation: a run folder written by :func:`granjax.dem.shear` (``history.csv`` and
``snapshots/``, the formats of :mod:`granjax.runs`) becomes a :class:`RunStatistics` with every
critical-state statistic per assembly and as mean ± standard error over assemblies; several
runs at different inertial numbers give :func:`limit_estimate`, the reports' I -> 0 limit
(x(I) = x0 + a I^b with two free parameters: b fixed by a model comparison and profiled for
its uncertainty, each run weighted by its own jackknife s.e., a second functional form for
the model-form systematic); :func:`quasistatic_limit` (b free, three parameters) and
:func:`limit_spread` (its refits over every range of runs, zero degrees of freedom for three
runs) are kept for the stored fits of older analyses.

Definitions (the paper's window is 16-25 % strain):

- q/p and the solid fraction 1 - porosity per history row, on the strain grid common to the
  assemblies;
- ``peak_strain``: per assembly, the strain of the maximum of its q/p after an 11-point
  running mean; :func:`peak_plateau`: the strains where the smoothed assembly-mean q/p is
  within 1 % and 2 % of its maximum (the width of the peak);
- ``critical_strain``: per assembly, :func:`settle_strain` — the first strain from which the
  running mean (0.02 of strain wide) of q/p (from its peak) and of the porosity (from strain
  0) stay within max(2 × the std of the raw tail values, 5 % of the change to the tail mean)
  of their means over the tail (strain >= 0.20); the later of the two;
  :func:`critical_strain` is the older rule on the smoothed assembly-mean curve (±10 % of the
  window mean of q/p, ±0.002 of its solid fraction), kept to be shown beside it;
- the topology at the snapshots in the window (:mod:`granjax.topology`: rattlers removed by
  iterated removal of particles with fewer than 2 contacts, islands dropped), pooled per
  assembly over its snapshots (n̄ = 2 ΣM / ΣN); pooled over all assemblies by
  :func:`pooled_mean` of the summed counts (ratios of sums);
- standard errors: std / sqrt(B) (ddof 1) for means of per-assembly values
  (:func:`mean_sem`); :func:`jackknife_sem` (delete-a-group over assemblies, at most 20
  groups) for every other statistic — pooled ratios, entropies, distances, I -> 0 limits.

No JAX here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from granjax import runs
from granjax.runs import WINDOW


def mean_sem(values) -> tuple[float, float]:
    """(mean, standard error std/sqrt(n), ddof 1) of the finite values; sem NaN for n < 2."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    sem = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
    return float(v.mean()), sem


@dataclasses.dataclass(frozen=True)
class Curves:
    """History curves of a run on the strain grid common to its assemblies (where they were
    sampled at different strains, the union of them, each curve interpolated onto it).

    Attributes:
      strain: (S,) engineering strain.
      assemblies: (B,) assembly ids.
      q_over_p, porosity: (B, S).
      inertial_number: (B,) per assembly (constant over a run).
    """

    strain: np.ndarray
    assemblies: np.ndarray
    q_over_p: np.ndarray
    porosity: np.ndarray
    inertial_number: np.ndarray


def read_curves(history) -> Curves:
    """``history.csv`` (path, read by its header's column names) or its (R, 13) array
    (columns :data:`granjax.runs.HISTORY_COLUMNS`; (R, 9): the first nine) -> :class:`Curves`.

    A resumed run may repeat a row; the last one per (assembly, strain) is kept.

    Raises:
      ValueError: no rows, or a file without one of the columns.
    """
    if isinstance(history, (str, Path)):
        hist = runs.read_history(history)
    else:
        hist = np.asarray(history, dtype=float)
    if hist.ndim != 2 or hist.shape[0] == 0:
        raise ValueError("read_curves: the history has no rows")
    names = {len(runs.HISTORY_COLUMNS): runs.HISTORY_COLUMNS,
             len(runs.PAPER_HISTORY_COLUMNS): runs.PAPER_HISTORY_COLUMNS}
    if hist.shape[1] not in names:
        raise ValueError(f"read_curves: history of shape {hist.shape}, expected (R, "
                         f"{len(runs.HISTORY_COLUMNS)}) (columns granjax.runs.HISTORY_COLUMNS)"
                         f" or (R, {len(runs.PAPER_HISTORY_COLUMNS)}) (their first ones)")
    columns = names[hist.shape[1]]
    col = {c: runs.column(c, columns) for c in columns}
    ids, rows_by = _rows_by_assembly(hist, col)
    grids = [s for s, _ in rows_by]
    if all(g.shape == grids[0].shape and np.array_equal(g, grids[0]) for g in grids):
        grid = grids[0]
        qp = [rows[:, col["q_over_p"]] for _, rows in rows_by]
        por = [rows[:, col["porosity"]] for _, rows in rows_by]
    else:
        # assemblies sampled at their own strains (a batch with an increment per assembly):
        # the union of their strains over the range all of them cover, each assembly's
        # curve interpolated linearly onto it
        lo = max(float(g[0]) for g in grids)
        hi = min(float(g[-1]) for g in grids)
        grid = np.unique(np.concatenate(grids))
        grid = grid[(grid >= lo) & (grid <= hi)]
        qp = [np.interp(grid, s, rows[:, col["q_over_p"]]) for s, rows in rows_by]
        por = [np.interp(grid, s, rows[:, col["porosity"]]) for s, rows in rows_by]
    inertial = [rows[0, col["inertial_number"]] for _, rows in rows_by]
    return Curves(grid, ids, np.array(qp), np.array(por), np.array(inertial))


def _rows_by_assembly(hist: np.ndarray, col: dict):
    """(assembly ids, [(strains rounded to 1e-9, rows sorted by strain)] per assembly), the
    last row kept where a resumed run repeated a strain."""
    ids = np.unique(hist[:, col["assembly"]]).astype(int)
    rows_by = []
    for a in ids:
        rows = hist[hist[:, col["assembly"]] == a]
        s = np.round(rows[:, col["strain"]], 9)
        _, last = np.unique(s[::-1], return_index=True)
        rows = rows[::-1][last]
        rows_by.append((np.round(rows[:, col["strain"]], 9), rows))
    return ids, rows_by


def window_means(history, window: tuple[float, float] = WINDOW) -> tuple[np.ndarray, ...]:
    """(q/p, porosity) (B,) each: the mean of each assembly's own history rows with strain
    in ``window`` (NaN where it has none), whatever strains the other assemblies were sampled
    at. ``history`` as :func:`read_curves` takes it."""
    hist = runs.read_history(history) if isinstance(history, (str, Path)) else np.asarray(
        history, dtype=float)
    columns = (runs.HISTORY_COLUMNS if hist.shape[1] == len(runs.HISTORY_COLUMNS)
               else runs.PAPER_HISTORY_COLUMNS)
    col = {c: runs.column(c, columns) for c in columns}
    _, rows_by = _rows_by_assembly(hist, col)
    out = np.full((2, len(rows_by)), np.nan)
    for k, (s, rows) in enumerate(rows_by):
        win = (s >= window[0] - 1e-9) & (s <= window[1] + 1e-9)
        if win.any():
            out[0, k] = rows[win, col["q_over_p"]].mean()
            out[1, k] = rows[win, col["porosity"]].mean()
    return out[0], out[1]


def running_mean(y: np.ndarray, points: int = 11) -> np.ndarray:
    """Centred running mean over ``points`` samples (odd) along the last axis; the ends use
    the samples available (a shorter, still centred window)."""
    if points < 1 or points % 2 == 0:
        raise ValueError(f"running_mean: points = {points} must be odd and >= 1")
    y = np.asarray(y, dtype=float)
    h = points // 2
    n = y.shape[-1]
    c = np.concatenate([np.zeros(y.shape[:-1] + (1,)), np.cumsum(y, axis=-1)], axis=-1)
    k = np.arange(n)
    w = np.minimum(np.minimum(k, n - 1 - k), h)
    return (c[..., k + w + 1] - c[..., k - w]) / (2 * w + 1)


def critical_strain(strain: np.ndarray, q_over_p: np.ndarray, porosity: np.ndarray,
                    window: tuple[float, float] = WINDOW, points: int = 11,
                    q_band: float = 0.10, solid_band: float = 0.002) -> float:
    """Smallest strain after which the smoothed assembly-mean q/p stays within ±``q_band``
    (relative) of its window mean and the smoothed mean solid fraction within ±``solid_band``
    (absolute) of its window mean. NaN if the run does not reach the window."""
    strain = np.asarray(strain, dtype=float)
    qp = np.asarray(q_over_p, dtype=float)
    por = np.asarray(porosity, dtype=float)
    qm = running_mean(qp.mean(0) if qp.ndim == 2 else qp, points)
    sm = running_mean(1.0 - (por.mean(0) if por.ndim == 2 else por), points)
    win = (strain >= window[0] - 1e-9) & (strain <= window[1] + 1e-9)
    if not win.any():
        return float("nan")
    ok = (np.abs(qm - qm[win].mean()) <= q_band * abs(qm[win].mean())) & (
        np.abs(sm - sm[win].mean()) <= solid_band)
    bad = np.nonzero(~ok)[0]
    if bad.size == 0:
        return float(strain[0])
    if bad[-1] == strain.size - 1:
        return float("nan")
    return float(strain[bad[-1] + 1])


def jackknife_groups(b: int, max_groups: int = 20) -> list[np.ndarray]:
    """The delete-a-group partition of B assemblies: min(B, max_groups) contiguous groups."""
    return [g for g in np.array_split(np.arange(b), min(b, max_groups)) if g.size]


def jackknife_sem(statistic, b: int, max_groups: int = 20) -> float:
    r"""Delete-a-group jackknife standard error of ``statistic(keep)`` over B assemblies.

    The one resampling method of this project for standard errors over assemblies: the
    assemblies are split into G = min(B, ``max_groups``) groups (leave-one-out for B <= 20),
    the statistic is recomputed with each group left out, and

    .. math:: \mathrm{s.e.}^2 = \frac{G - 1}{G} \sum_g (\theta_{-g} - \bar\theta)^2.

    For the mean of per-assembly values and leave-one-out it equals std / sqrt(B).

    Args:
      statistic: callable of ``keep``, a (B,) bool mask of the assemblies kept.
      b: number of assemblies B.
      max_groups: largest number of groups.

    Returns:
      The standard error; NaN for fewer than 3 groups or fewer than 2 finite values.
    """
    groups = jackknife_groups(b, max_groups)
    if len(groups) < 3:
        return float("nan")
    vals = []
    for grp in groups:
        keep = np.ones(b, dtype=bool)
        keep[grp] = False
        vals.append(statistic(keep))
    v = np.asarray(vals, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return float("nan")
    return float(np.sqrt((v.size - 1) / v.size * np.sum((v - v.mean()) ** 2)))


def pooled_mean(counts) -> float:
    """Σ_k k c_k / Σ_k c_k of a histogram summed over its leading axes (a ratio of sums: the
    pooled n̄ of coordination counts, the pooled l̄ of valence counts); NaN if empty."""
    c = np.asarray(counts, dtype=float)
    c = c.reshape(-1, c.shape[-1]).sum(0)
    tot = c.sum()
    return float(np.arange(c.size) @ c / tot) if tot > 0 else float("nan")


def peak_strains(strain: np.ndarray, q_over_p: np.ndarray, points: int = 11) -> np.ndarray:
    """(B,) strain of the maximum of each assembly's q/p ((B, S)) after a running mean."""
    qp = np.atleast_2d(np.asarray(q_over_p, dtype=float))
    return np.asarray(strain, dtype=float)[np.argmax(running_mean(qp, points), axis=1)]


def peak_plateau(strain: np.ndarray, q_over_p: np.ndarray, points: int = 11,
                 fractions: Sequence[float] = (0.01, 0.02)) -> dict:
    """The strains around the peak where the smoothed assembly-mean q/p is within each
    fraction of its maximum (the contiguous run that holds the maximum).

    Args:
      strain: (S,) strain grid.
      q_over_p: (B, S) or (S,) q/p.
      points: running-mean width.
      fractions: relative distances from the maximum.

    Returns:
      ``{"within_1pct": [lo, hi], "within_2pct": [lo, hi]}`` (keys from ``fractions``).
    """
    strain = np.asarray(strain, dtype=float)
    qp = np.asarray(q_over_p, dtype=float)
    m = running_mean(qp.mean(0) if qp.ndim == 2 else qp, points)
    k = int(np.argmax(m))
    out = {}
    for f in fractions:
        ok = m >= (1.0 - f) * m[k]
        lo = k
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        hi = k
        while hi < m.size - 1 and ok[hi + 1]:
            hi += 1
        out[f"within_{round(100 * f):d}pct"] = [float(strain[lo]), float(strain[hi])]
    return out


def settle_strain(y: np.ndarray, strain: np.ndarray, start: int = 0, tail_lo: float = 0.20,
                  width: float = 0.02, k_std: float = 2.0, frac: float = 0.05) -> float:
    """First strain at index >= ``start`` from which the running mean (``width`` of strain,
    centred; undefined where the window does not fit) of ``y`` stays within
    max(``k_std`` × the std of the raw ``y`` over the tail, ``frac`` × |tail mean − y[start]|)
    of the tail mean (tail: strain >= ``tail_lo``), up to the last strain where it is defined.

    Args:
      y: (S,) one assembly's q/p or porosity.
      strain: (S,) strain grid (uniform).

    Returns:
      The strain; NaN if the run does not reach the tail.
    """
    y = np.asarray(y, dtype=float)
    strain = np.asarray(strain, dtype=float)
    tail = strain >= tail_lo - 1e-12
    if tail.sum() < 2:
        return float("nan")
    mu, sd = y[tail].mean(), y[tail].std(ddof=1)
    tol = max(k_std * sd, frac * abs(mu - y[start]), 1e-12 * max(abs(mu), 1.0))
    h = max(1, int(round(0.5 * width / np.median(np.diff(strain)))))
    c = np.concatenate([[0.0], np.cumsum(y)])
    rm = np.full(y.shape, np.nan)
    idx = np.arange(h, y.size - h)
    rm[idx] = (c[idx + h + 1] - c[idx - h]) / (2 * h + 1)
    valid = np.isfinite(rm)
    if not valid.any():
        return float("nan")
    ok = np.abs(rm - mu) <= tol
    k = int(np.nonzero(valid)[0].max())
    while k - 1 >= start and (ok[k - 1] or not valid[k - 1]):
        k -= 1
    return float(strain[k])


def critical_strains(strain: np.ndarray, q_over_p: np.ndarray, porosity: np.ndarray, *,
                     tail_lo: float = 0.20, width: float = 0.02, k_std: float = 2.0,
                     frac: float = 0.05) -> np.ndarray:
    """(B,) onset of the critical state per assembly: the later of :func:`settle_strain` of
    q/p (from its peak) and of the porosity (from strain 0).

    Args:
      strain: (S,). q_over_p, porosity: (B, S).
    """
    qp = np.atleast_2d(np.asarray(q_over_p, dtype=float))
    por = np.atleast_2d(np.asarray(porosity, dtype=float))
    out = []
    for q, ph in zip(qp, por, strict=True):
        s_q = settle_strain(q, strain, int(np.argmax(q)), tail_lo, width, k_std, frac)
        s_p = settle_strain(ph, strain, 0, tail_lo, width, k_std, frac)
        out.append(max(s_q, s_p))
    return np.asarray(out, dtype=float)


@dataclasses.dataclass(frozen=True)
class RunStatistics:
    """Critical-state statistics of one run.

    Per-assembly arrays are (B,), aligned with ``assemblies``.

    Attributes:
      assemblies: (B,) ids. inertial_number: (B,).
      curves: the :class:`Curves`.
      peak_strain, critical_strain: (B,) per assembly (:func:`peak_strains`,
        :func:`critical_strains`).
      peak_plateau: :func:`peak_plateau` of the assembly-mean curve.
      critical_strain_mean_curve: :func:`critical_strain` of the assembly-mean curve.
      q_over_p, porosity: (B,) means over the history rows in the window.
      mean_coordination, rattler_fraction: (B,) load-bearing n̄ and rattler fraction of each
        assembly, pooled over its snapshots in the window (NaN without snapshots).
      coordination_counts: (B, n_max + 1) load-bearing particles with n contacts, pooled over
        each assembly's snapshots in the window.
      valence_counts: (B, l_max + 1) voids of valence l, likewise (cellular graphs only).
      snapshot_strains: the snapshot strains used.
    """

    assemblies: np.ndarray
    inertial_number: np.ndarray
    curves: Curves
    peak_strain: np.ndarray
    critical_strain: np.ndarray
    peak_plateau: dict
    critical_strain_mean_curve: float
    q_over_p: np.ndarray
    porosity: np.ndarray
    mean_coordination: np.ndarray
    rattler_fraction: np.ndarray
    coordination_counts: np.ndarray
    valence_counts: np.ndarray
    snapshot_strains: tuple[float, ...]

    def summary(self) -> dict:
        """Means with ``_sem`` for every statistic, plain floats (JSON-ready)."""
        out = {}
        for name in ("q_over_p", "porosity", "mean_coordination", "rattler_fraction",
                     "inertial_number", "peak_strain", "critical_strain"):
            m, s = mean_sem(getattr(self, name))
            out[name], out[name + "_sem"] = m, s
        out["peak_plateau"] = self.peak_plateau
        out["critical_strain_mean_curve"] = self.critical_strain_mean_curve
        out["assemblies"] = int(self.assemblies.size)
        out["coordination_distribution"] = self.coordination_distribution().tolist()
        return out

    def coordination_distribution(self, assemblies: np.ndarray | None = None) -> np.ndarray:
        """Pooled P_n (n = 0..n_max) over the given assembly rows (default all)."""
        c = self.coordination_counts if assemblies is None else self.coordination_counts[
            assemblies]
        tot = c.sum()
        return c.sum(0) / tot if tot else np.full(c.shape[-1], np.nan)


def snapshot_files(run, window: tuple[float, float] = WINDOW) -> list[tuple[int, float, Path]]:
    """(assembly, strain, path) of the run's snapshots with strain in ``window``, sorted by
    (assembly, strain) (:func:`granjax.runs.snapshot_files`)."""
    out = []
    for path in runs.snapshot_files(run):
        a, s = runs.parse_snapshot_name(path.name)
        if window[0] - 1e-9 <= s <= window[1] + 1e-9:
            out.append((a, s, path))
    return out


def run_statistics(run, window: tuple[float, float] = WINDOW, points: int = 11,
                   snapshots: bool = True, graph_statistics=None) -> RunStatistics:
    """Statistics of the run folder ``run`` (see the module docstring for definitions).

    Args:
      run: folder with ``history.csv`` and ``snapshots/``.
      window: critical-state strain window.
      points: running-mean width (history rows).
      snapshots: analyse the snapshots' topology (False: NaN topology, faster).
      graph_statistics: the :class:`~granjax.topology.GraphStatistics` of the window
        snapshots, keyed by (assembly, strain) as :func:`snapshot_files` gives them, for a
        caller that analyses each snapshot once for more than these counts (None: the
        snapshots are read and analysed here).

    Raises:
      ValueError: no history, or a snapshot with a defect (from :func:`read_snapshot`).
    """
    from granjax import topology

    hist = runs.read_history(Path(run) / runs.HISTORY)
    cur = read_curves(hist)
    b = cur.assemblies.size
    qp, por = window_means(hist, window)
    peak = peak_strains(cur.strain, cur.q_over_p, points)
    crit = critical_strains(cur.strain, cur.q_over_p, cur.porosity)
    plateau = peak_plateau(cur.strain, cur.q_over_p, points)
    crit_mean = critical_strain(cur.strain, cur.q_over_p, cur.porosity, window, points)
    row = {int(a): k for k, a in enumerate(cur.assemblies)}
    per: list[list] = [[] for _ in range(b)]
    strains = set()
    if snapshots:
        for a, s, path in snapshot_files(run, window):
            if a not in row:
                continue
            if graph_statistics is None:
                graph = topology.load_bearing_graph(topology.read_snapshot(path))
                per[row[a]].append(topology.graph_statistics(graph, topology.faces(graph)))
            else:
                per[row[a]].append(graph_statistics[(a, s)])
            strains.add(s)
    nbar = np.full(b, np.nan)
    ratt = np.full(b, np.nan)
    pooled = [topology.pool_statistics(p) if p else None for p in per]
    n_len = max([len(p.coordination_counts) for p in pooled if p is not None], default=1)
    l_len = max([len(p.valence_counts) for p in pooled if p is not None], default=1)
    coord = np.zeros((b, n_len), dtype=np.int64)
    val = np.zeros((b, l_len), dtype=np.int64)
    for k, p in enumerate(pooled):
        if p is None:
            continue
        nbar[k], ratt[k] = p.mean_coordination, p.rattler_fraction
        coord[k, : len(p.coordination_counts)] = p.coordination_counts
        val[k, : len(p.valence_counts)] = p.valence_counts
    return RunStatistics(cur.assemblies, cur.inertial_number, cur, peak, crit, plateau,
                         crit_mean, qp, por, nbar, ratt, coord, val, tuple(sorted(strains)))


@dataclasses.dataclass(frozen=True)
class LimitFit:
    """Least-squares fit x(I) = x0 + a I^b and its jackknife over assemblies.

    Attributes:
      x0, a, b: fitted parameters (x0 = the quasi-static limit I -> 0).
      x0_sem: jackknife standard error of x0 over the assemblies of every run
        (:func:`jackknife_sem` per run, the runs' variances added).
      inertial_number: (K,) the runs' inertial numbers; mean, sem: (K,) the data fitted (each
        run's statistic and its jackknife s.e.).
      residual: root-mean-square residual of the fit.
    """

    x0: float
    a: float
    b: float
    x0_sem: float
    inertial_number: np.ndarray
    mean: np.ndarray
    sem: np.ndarray
    residual: float

    def __call__(self, inertial) -> np.ndarray:
        """The fitted curve at ``inertial`` (array)."""
        return self.x0 + self.a * np.asarray(inertial, dtype=float) ** self.b

    def to_dict(self) -> dict:
        return {
            "x0": self.x0, "a": self.a, "b": self.b, "x0_sem": self.x0_sem,
            "inertial_number": self.inertial_number.tolist(), "mean": self.mean.tolist(),
            "sem": self.sem.tolist(), "residual": self.residual,
        }


def _fit_power(inertial, y, weights, b_range):
    """Weighted least squares of y = x0 + a I^b: linear in (x0, a) for fixed b, b by a grid
    then golden-section refinement on [b_range]."""
    lo_i = np.log(inertial)

    def solve(b):
        basis = np.stack([np.ones_like(inertial), np.exp(b * lo_i)], axis=1)
        sw = np.sqrt(weights)
        coef, *_ = np.linalg.lstsq(basis * sw[:, None], y * sw, rcond=None)
        r = y - basis @ coef
        return float(np.sum(weights * r**2)), coef

    grid = np.linspace(b_range[0], b_range[1], 60)
    costs = [solve(b)[0] for b in grid]
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    g = (np.sqrt(5) - 1) / 2
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    for _ in range(60):
        if solve(c)[0] < solve(d)[0]:
            hi = d
        else:
            lo = c
        c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    b = 0.5 * (lo + hi)
    cost, coef = solve(b)
    return float(coef[0]), float(coef[1]), float(b), cost


def _weights(sem: np.ndarray, weighted: bool) -> np.ndarray:
    if not weighted or not np.all(np.isfinite(sem)) or np.any(sem <= 0):
        return np.ones_like(sem)
    w = 1.0 / sem**2
    return w / w.mean()


def _mean_of_finite(v: np.ndarray) -> float:
    v = np.asarray(v, dtype=float).ravel()
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def quasistatic_limit(inertial: Sequence[float], values: Sequence, *, statistic=None,
                      b_range: tuple[float, float] = (0.1, 3.0), weighted: bool = True,
                      max_groups: int = 20) -> LimitFit:
    """Extrapolate a statistic to I -> 0 by least squares of x(I) = x0 + a I^b.

    Args:
      inertial: (K,) inertial numbers of K >= 4 runs (should span at least a decade).
      values: K arrays, each with one row per assembly of one run ((B_k,) values or
        (B_k, ...) counts; assemblies may differ in number between runs).
      statistic: the run's statistic of the rows of its kept assemblies (default: the mean
        of the finite values); e.g. :func:`pooled_mean` of coordination counts.
      b_range: allowed exponents b.
      weighted: weight each run by 1 / s.e.^2 (False: equal weights).
      max_groups: jackknife groups per run.

    Returns:
      :class:`LimitFit`.

    Raises:
      ValueError: fewer than 4 runs, a non-positive inertial number, or a run without data.
    """
    stat = _mean_of_finite if statistic is None else statistic
    inertial = np.asarray(inertial, dtype=float)
    data = [np.asarray(v, dtype=float) for v in values]
    if inertial.ndim != 1 or inertial.size != len(data):
        raise ValueError(f"quasistatic_limit: {inertial.size} inertial numbers for {len(data)} "
                         "value arrays")
    if inertial.size < 4:
        raise ValueError(f"quasistatic_limit: inertial has {inertial.size} runs, needs >= 4")
    if np.any(inertial <= 0):
        raise ValueError("quasistatic_limit: inertial numbers must be > 0")
    if not (0 < b_range[0] < b_range[1]):
        raise ValueError(f"quasistatic_limit: b_range = {b_range} must satisfy 0 < lo < hi")
    mean = np.array([stat(v) for v in data], dtype=float)
    if not np.all(np.isfinite(mean)):
        raise ValueError("quasistatic_limit: a run has no finite values")
    sem = np.array([jackknife_sem(lambda keep, v=v: stat(v[keep]), len(v), max_groups)
                    for v in data])
    w = _weights(sem, weighted)
    x0, a, b, _ = _fit_power(inertial, mean, w, b_range)
    var = 0.0
    for k, v in enumerate(data):
        def refit(keep, k=k, v=v):
            m = mean.copy()
            m[k] = stat(v[keep])
            return _fit_power(inertial, m, w, b_range)[0]

        var += jackknife_sem(refit, len(v), max_groups) ** 2
    rms = float(np.sqrt(np.mean((mean - (x0 + a * inertial**b)) ** 2)))
    return LimitFit(x0, a, b, float(np.sqrt(var)), inertial, mean, sem, rms)


def limit_spread(inertial: Sequence[float], mean: Sequence[float], sem: Sequence[float], *,
                 min_runs: int = 3, b_range: tuple[float, float] = (0.1, 3.0),
                 weighted: bool = True) -> dict:
    """The I -> 0 value x0 of x0 + a I^b over every fit range: each contiguous run of at least
    ``min_runs`` of the inertial numbers (sorted), fitted as :func:`quasistatic_limit` does.

    Args:
      inertial, mean, sem: (K,) the runs' inertial numbers, statistics and standard errors.
      min_runs: fewest runs in a range.

    Returns:
      ``{"ranges": [[I_lo, I_hi], ...], "x0": [...], "lo", "hi", "spread"}`` (spread =
      hi − lo; NaN without a range).
    """
    order = np.argsort(np.asarray(inertial, dtype=float))
    inertial = np.asarray(inertial, dtype=float)[order]
    mean = np.asarray(mean, dtype=float)[order]
    sem = np.asarray([np.nan if x is None else x for x in np.asarray(sem, dtype=object)[order]],
                     dtype=float)
    ranges, x0s = [], []
    for n in range(min_runs, inertial.size + 1):
        for i in range(inertial.size - n + 1):
            sl = slice(i, i + n)
            x0 = _fit_power(inertial[sl], mean[sl], _weights(sem[sl], weighted), b_range)[0]
            ranges.append([float(inertial[i]), float(inertial[i + n - 1])])
            x0s.append(float(x0))
    if not x0s:
        return {"ranges": [], "x0": [], "lo": float("nan"), "hi": float("nan"),
                "spread": float("nan")}
    return {"ranges": ranges, "x0": x0s, "lo": min(x0s), "hi": max(x0s),
            "spread": max(x0s) - min(x0s)}


def kl_divergence(p, q) -> float:
    """KL(p || q) of two histograms (normalised here), inf where q = 0 < p."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    n = max(p.size, q.size)
    p = np.pad(p, (0, n - p.size)) / p.sum()
    q = np.pad(q, (0, n - q.size)) / q.sum()
    d, excluded = model_distance(np.arange(n), p, q)
    return float("inf") if excluded > 0 else d


def model_distance(values, marginal, pn) -> tuple[float, float]:
    """Table 2's distance of a model from the DEM, Σ P ln(P / P_DEM) (Eq. distance2), over
    the bins the DEM populates, and the model mass left out.

    Eq. (distance2) is infinite when the model puts mass where the DEM has none (a small
    sample may have no n = 7 particle); the sum is then taken over the bins the DEM populates
    and the model mass left out is returned beside it (0 when nothing is left out).

    Args:
      values: (K,) the model's coordination numbers n.
      marginal: (K,) the model's P_n.
      pn: (M,) the DEM's P_n indexed by n (``pn[n]``; n outside it has P_DEM = 0).

    Returns:
      (distance in nats, excluded model mass).
    """
    v = np.asarray(values).astype(int)
    p = np.asarray(marginal, dtype=float)
    pn = np.asarray(pn, dtype=float)
    q = np.array([pn[k] if 0 <= k < pn.size else 0.0 for k in v])
    on = q > 0
    out = float(p[~on].sum())
    m = on & (p > 0)
    return float(np.sum(p[m] * np.log(p[m] / q[m]))), out


#: The fixed exponents compared by :func:`limit_estimate` (b = 1/2 and b = 1 of x0 + a I^b).
LIMIT_EXPONENTS = (0.5, 1.0)
#: The exponents over which :func:`limit_estimate` profiles b for its uncertainty.
LIMIT_EXPONENT_RANGE = (0.25, 2.0)


@dataclasses.dataclass(frozen=True)
class LimitEstimate:
    r"""The I -> 0 limit of a statistic from its runs' values and standard errors.

    Attributes:
      x0: the limit of the chosen form x0 + a I^b (b fixed: :attr:`exponent`).
      se: its standard error, the statistical and the exponent's parts in quadrature.
      stat_se: the statistical part: the linear fit's covariance from each run's own s.e.
        (weighted), or from the fit's residuals where a run has no s.e. (unweighted); scaled
        by :attr:`scale` = sqrt(chi^2/dof) where that exceeds 1.
      exponent_se: the exponent's part: the largest shift of x0 as b runs over the profile
        interval chi^2(b) <= chi^2_min + scale^2 within :data:`LIMIT_EXPONENT_RANGE`.
      exponent: the fixed b chosen by the model comparison (the smallest chi^2 among
        :data:`LIMIT_EXPONENTS`; each has two parameters, so this is also the smallest AIC).
      exponent_interval: [lo, hi] of the profile interval of b.
      candidates: {b: {"x0", "stat_se", "chi2"}} of every exponent compared.
      model_alternative: x0 of the second form x0 / (1 + c I^b) at the same b.
      model_systematic: |x0 − model_alternative|, the model-form systematic.
      total_se: se and model_systematic in quadrature (what a verdict uses).
      dof: degrees of freedom of the chosen fit (runs − 2).
      chi2: its chi^2 (weighted) or residual sum of squares over the residual variance.
      weighted: True when every run has a standard error.
      runs_without_se: how many runs have none (fewer than 3 assemblies).
      inertial_number, mean, sem: (K,) the data, sorted by I.
    """

    x0: float
    se: float
    stat_se: float
    exponent_se: float
    exponent: float
    exponent_interval: tuple[float, float]
    candidates: dict
    model_alternative: float
    model_systematic: float
    total_se: float
    dof: int
    chi2: float
    scale: float
    weighted: bool
    runs_without_se: int
    inertial_number: np.ndarray
    mean: np.ndarray
    sem: np.ndarray

    def __call__(self, inertial) -> np.ndarray:
        """The chosen fitted curve x0 + a I^b at ``inertial``."""
        return _linear_limit(self.inertial_number, self.mean, self._w(), self.exponent,
                             curve=np.asarray(inertial, dtype=float))

    def _w(self):
        return 1.0 / self.sem**2 if self.weighted else np.ones_like(self.mean)

    @property
    def b(self) -> float:
        """The exponent of the chosen form (:attr:`exponent`)."""
        return self.exponent

    @property
    def x0_sem(self) -> float:
        """The error a verdict uses (:attr:`total_se`), under :class:`LimitFit`'s name."""
        return self.total_se

    def to_dict(self) -> dict:
        """JSON-ready dict of every field."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for k in ("inertial_number", "mean", "sem"):
            out[k] = [None if not np.isfinite(x) else float(x) for x in out[k]]
        out["exponent_interval"] = list(self.exponent_interval)
        out["candidates"] = {f"{b:g}": v for b, v in self.candidates.items()}
        return out


def _linear_limit(inertial, y, w, b, curve=None):
    """Weighted least squares of y = x0 + a I^b at fixed b: (x0, var0 (unit-weight
    covariance (X^T W X)^-1 [0, 0]), chi^2 = sum w r^2); with ``curve``, the fit at it."""
    basis = np.stack([np.ones_like(inertial), inertial**b], axis=1)
    xtwx = basis.T @ (basis * w[:, None])
    coef = np.linalg.solve(xtwx, basis.T @ (w * y))
    if curve is not None:
        return coef[0] + coef[1] * curve**b
    r = y - basis @ coef
    return float(coef[0]), float(np.linalg.inv(xtwx)[0, 0]), float(np.sum(w * r**2))


def _profile(inertial, y, w, grid):
    """(x0, chi^2) of the fixed-b fits of :func:`_linear_limit` for every b of ``grid`` at
    once (the 2 × 2 normal equations in closed form)."""
    u = inertial[None, :] ** grid[:, None]  # (G, K)
    s0, s1, s2 = w.sum(), (w * u).sum(1), (w * u * u).sum(1)
    t0, t1 = (w * y).sum(), (w * u * y).sum(1)
    det = s0 * s2 - s1 * s1
    x0 = (s2 * t0 - s1 * t1) / det
    a = (s0 * t1 - s1 * t0) / det
    r = y[None, :] - x0[:, None] - a[:, None] * u
    return x0, (w * r * r).sum(1)


def limit_estimate(inertial: Sequence[float], mean: Sequence[float], sem: Sequence, *,
                   exponents: Sequence[float] = LIMIT_EXPONENTS,
                   exponent_range: tuple[float, float] = LIMIT_EXPONENT_RANGE
                   ) -> LimitEstimate:
    r"""The quasi-static limit x0 of x(I) = x0 + a I^b with two free parameters.

    The exponent is not fitted with x0 and a (three parameters through four or five runs
    leave one degree of freedom or none, and x0 can then land anywhere): each b of
    ``exponents`` is fitted as a straight line in I^b, the one with the smallest chi^2 is
    kept (dof = K − 2), and the exponent's uncertainty is propagated by profiling chi^2(b)
    over ``exponent_range``. Each run enters with its own standard error
    (:func:`jackknife_sem` over its assemblies; for fixed b and weights x0 is linear in the
    runs' values, so the covariance below is the jackknife's variance of x0 exactly). A run
    without one (fewer than 3 assemblies) makes the fit unweighted, its error taken from
    the residuals. A second form,

    .. math:: x(I) = \frac{x_0}{1 + c I^b}\quad(1/x \text{ linear in } I^b),

    gives the model-form systematic |x0 − x0'|.

    Args:
      inertial: (K,) inertial numbers, K >= 4, all > 0.
      mean: (K,) the runs' statistic.
      sem: (K,) its standard errors (None or NaN where a run has none).
      exponents: the fixed exponents compared.
      exponent_range: the profile range of b.

    Returns:
      :class:`LimitEstimate`.

    Raises:
      ValueError: fewer than 4 runs, a non-positive I, or a non-finite value.
    """
    inertial = np.asarray(inertial, dtype=float)
    y = np.asarray(mean, dtype=float)
    se = np.array([np.nan if v is None else float(v) for v in sem], dtype=float)
    if not (inertial.ndim == 1 and inertial.size == y.size == se.size):
        raise ValueError(f"limit_estimate: {inertial.size} inertial numbers, {y.size} values "
                         f"and {se.size} standard errors")
    if inertial.size < 4:
        raise ValueError(f"limit_estimate: {inertial.size} runs, needs >= 4 (two parameters, "
                         ">= 2 degrees of freedom)")
    if np.any(inertial <= 0) or not np.all(np.isfinite(y)):
        raise ValueError("limit_estimate: inertial numbers must be > 0 and values finite")
    if not exponents or any(b <= 0 for b in exponents):
        raise ValueError(f"limit_estimate: exponents = {tuple(exponents)} must be > 0")
    order = np.argsort(inertial)
    inertial, y, se = inertial[order], y[order], se[order]
    missing = int(np.sum(~(np.isfinite(se) & (se > 0))))
    weighted = missing == 0
    w = 1.0 / se**2 if weighted else np.ones_like(y)
    dof = inertial.size - 2

    fits = {float(b): _linear_limit(inertial, y, w, float(b)) for b in exponents}
    b0 = min(fits, key=lambda b: fits[b][2])
    x0, var0, chi2 = fits[b0]
    if weighted:
        scale = max(1.0, float(np.sqrt(chi2 / dof)))
        unit = 1.0  # chi^2 in units of the runs' own variances
    else:
        unit = chi2 / dof  # residual variance of one run
        scale = 1.0
    stat_var = var0 * (scale**2 if weighted else unit)
    # the exponent's profile: chi^2(b) within scale^2 (weighted) or one residual variance
    grid = np.linspace(exponent_range[0], exponent_range[1], 176)
    px0, pc2 = _profile(inertial, y, w, grid)
    c2 = pc2 / unit
    inside = c2 <= c2.min() + scale**2
    x0s = px0[inside]
    exp_se = float(np.max(np.abs(x0s - x0)))
    bi = grid[inside]
    # the second form: 1/x = 1/x0 + (c/x0) I^b, weights from se(1/x) = se / x^2
    alt_inv, _v, _c = _linear_limit(inertial, 1.0 / y, w * y**4, b0)
    alt = 1.0 / alt_inv
    sys = abs(alt - x0)
    stat_se = float(np.sqrt(stat_var))
    tot = float(np.hypot(stat_se, exp_se))
    cands = {b: {"x0": f[0], "stat_se": float(np.sqrt(f[1] * (scale**2 if weighted else
                                                              f[2] / dof))),
                 "chi2": f[2] / unit} for b, f in fits.items()}
    return LimitEstimate(x0, tot, stat_se, exp_se, b0, (float(bi.min()), float(bi.max())),
                         cands, float(alt), float(sys), float(np.hypot(tot, sys)), dof,
                         float(chi2 / unit), scale, weighted, missing, inertial, y, se)
