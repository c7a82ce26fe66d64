"""Run-level statistics of biaxial DEM runs and their quasi-static (I -> 0) limit (numpy).

One implementation shared by ``granjax reproduce``, the speed-accuracy study and the DEM
validation: a run folder written by :func:`granjax.dem.shear` (``history.csv`` and
``snapshots/``, the formats of :mod:`granjax.runs`) becomes a :class:`RunStatistics` with every
critical-state statistic per assembly and as mean ± standard error over assemblies; several
runs at different inertial numbers give :func:`quasistatic_limit`, the least-squares fit of
x(I) = x0 + a I^b with its bootstrap uncertainty over assemblies.

Definitions (issue 6 of the project; the paper's window is 16-25 % strain):

- q/p and the solid fraction 1 - porosity per history row, on the strain grid common to the
  assemblies; the assembly-mean curve after an 11-point running mean;
- ``peak_strain``: the strain of the maximum of that smoothed assembly-mean q/p;
- ``critical_strain``: the smallest strain after which the smoothed mean q/p stays within
  ±10 % of its mean over the window and the smoothed mean solid fraction within ±0.002 of its
  window mean (both up to the end of the run);
- the topology at the snapshots in the window (:mod:`granjax.topology`: rattlers removed by
  iterated removal of particles with fewer than 2 contacts, islands dropped), pooled per
  assembly over its snapshots (n̄ = 2 ΣM / ΣN); the pooled P_n over all assemblies;
- standard errors: std / sqrt(B) (ddof 1) for per-assembly statistics; jackknife over
  assemblies (leave one out) for the strains read off the assembly-mean curve.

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
    """History curves of a run on the strain grid common to its assemblies.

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
    """``history.csv`` (path, read by its header's column names) or its (R, 9) array
    (columns :data:`granjax.runs.HISTORY_COLUMNS`) -> :class:`Curves`.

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
    if hist.shape[1] != len(runs.HISTORY_COLUMNS):
        raise ValueError(f"read_curves: history of shape {hist.shape}, expected (R, "
                         f"{len(runs.HISTORY_COLUMNS)}) (columns granjax.runs.HISTORY_COLUMNS)")
    col = {c: runs.column(c) for c in runs.HISTORY_COLUMNS}
    ids = np.unique(hist[:, col["assembly"]]).astype(int)
    grid = None
    rows_by = []
    for a in ids:
        rows = hist[hist[:, col["assembly"]] == a]
        s = np.round(rows[:, col["strain"]], 9)
        _, last = np.unique(s[::-1], return_index=True)
        rows = rows[::-1][last]
        s = np.round(rows[:, col["strain"]], 9)
        grid = s if grid is None else np.intersect1d(grid, s)
        rows_by.append((s, rows))
    qp, por, inertial = [], [], []
    for s, rows in rows_by:
        pick = np.searchsorted(s, grid)
        qp.append(rows[pick, col["q_over_p"]])
        por.append(rows[pick, col["porosity"]])
        inertial.append(rows[0, col["inertial_number"]])
    return Curves(grid, ids, np.array(qp), np.array(por), np.array(inertial))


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


def peak_strain(strain: np.ndarray, q_over_p: np.ndarray, points: int = 11) -> float:
    """Strain of the maximum of the assembly-mean q/p ((B, S) or (S,)) after a running mean."""
    qp = np.asarray(q_over_p, dtype=float)
    mean = qp.mean(0) if qp.ndim == 2 else qp
    return float(strain[int(np.argmax(running_mean(mean, points)))])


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


def jackknife_sem(statistic, b: int) -> float:
    """Jackknife standard error of ``statistic(keep)`` over B assemblies (keep: (B,) bool)."""
    if b < 3:
        return float("nan")
    keep = ~np.eye(b, dtype=bool)
    v = np.array([statistic(k) for k in keep], dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return float("nan")
    return float(np.sqrt((v.size - 1) / v.size * np.sum((v - v.mean()) ** 2)))


@dataclasses.dataclass(frozen=True)
class RunStatistics:
    """Critical-state statistics of one run.

    Per-assembly arrays are (B,), aligned with ``assemblies``.

    Attributes:
      assemblies: (B,) ids. inertial_number: (B,).
      curves: the :class:`Curves`.
      peak_strain, peak_strain_sem, critical_strain, critical_strain_sem: strains off the
        assembly-mean curve (jackknife s.e.).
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
    peak_strain: float
    peak_strain_sem: float
    critical_strain: float
    critical_strain_sem: float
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
                     "inertial_number"):
            m, s = mean_sem(getattr(self, name))
            out[name], out[name + "_sem"] = m, s
        out["peak_strain"], out["peak_strain_sem"] = self.peak_strain, self.peak_strain_sem
        out["critical_strain"] = self.critical_strain
        out["critical_strain_sem"] = self.critical_strain_sem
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
                   snapshots: bool = True) -> RunStatistics:
    """Statistics of the run folder ``run`` (see the module docstring for definitions).

    Args:
      run: folder with ``history.csv`` and ``snapshots/``.
      window: critical-state strain window.
      points: running-mean width (history rows).
      snapshots: analyse the snapshots' topology (False: NaN topology, faster).

    Raises:
      ValueError: no history, or a snapshot with a defect (from :func:`read_snapshot`).
    """
    from granjax import topology

    cur = read_curves(Path(run) / runs.HISTORY)
    b = cur.assemblies.size
    win = (cur.strain >= window[0] - 1e-9) & (cur.strain <= window[1] + 1e-9)
    qp = cur.q_over_p[:, win].mean(1) if win.any() else np.full(b, np.nan)
    por = cur.porosity[:, win].mean(1) if win.any() else np.full(b, np.nan)
    peak = peak_strain(cur.strain, cur.q_over_p, points)
    crit = critical_strain(cur.strain, cur.q_over_p, cur.porosity, window, points)
    peak_sem = jackknife_sem(lambda k: peak_strain(cur.strain, cur.q_over_p[k], points), b)
    crit_sem = jackknife_sem(lambda k: critical_strain(
        cur.strain, cur.q_over_p[k], cur.porosity[k], window, points), b)
    row = {int(a): k for k, a in enumerate(cur.assemblies)}
    per: list[list] = [[] for _ in range(b)]
    strains = set()
    if snapshots:
        for a, s, path in snapshot_files(run, window):
            if a not in row:
                continue
            graph = topology.load_bearing_graph(topology.read_snapshot(path))
            per[row[a]].append(topology.graph_statistics(graph, topology.faces(graph)))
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
    return RunStatistics(cur.assemblies, cur.inertial_number, cur, peak, peak_sem, crit,
                         crit_sem, qp, por, nbar, ratt, coord, val, tuple(sorted(strains)))


@dataclasses.dataclass(frozen=True)
class LimitFit:
    """Least-squares fit x(I) = x0 + a I^b and its bootstrap over assemblies.

    Attributes:
      x0, a, b: fitted parameters (x0 = the quasi-static limit I -> 0).
      x0_sem: bootstrap standard deviation of x0 (resampling assemblies within each run).
      x0_interval: (2,) 16th and 84th bootstrap percentiles of x0.
      inertial_number: (K,) the runs' inertial numbers; mean, sem: (K,) the data fitted.
      residual: root-mean-square residual of the fit.
      bootstrap: number of bootstrap fits that succeeded.
    """

    x0: float
    a: float
    b: float
    x0_sem: float
    x0_interval: tuple[float, float]
    inertial_number: np.ndarray
    mean: np.ndarray
    sem: np.ndarray
    residual: float
    bootstrap: int

    def __call__(self, inertial) -> np.ndarray:
        """The fitted curve at ``inertial`` (array)."""
        return self.x0 + self.a * np.asarray(inertial, dtype=float) ** self.b

    def to_dict(self) -> dict:
        return {
            "x0": self.x0, "a": self.a, "b": self.b, "x0_sem": self.x0_sem,
            "x0_interval": list(self.x0_interval),
            "inertial_number": self.inertial_number.tolist(), "mean": self.mean.tolist(),
            "sem": self.sem.tolist(), "residual": self.residual, "bootstrap": self.bootstrap,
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


def quasistatic_limit(inertial: Sequence[float], values: Sequence, *, bootstrap: int = 1000,
                      seed: int = 0, b_range: tuple[float, float] = (0.1, 3.0),
                      weighted: bool = True) -> LimitFit:
    """Extrapolate a statistic to I -> 0 by least squares of x(I) = x0 + a I^b.

    Args:
      inertial: (K,) inertial numbers of K >= 4 runs (should span at least a decade).
      values: K arrays, each the statistic per assembly of one run (assemblies may differ in
        number between runs; NaNs dropped).
      bootstrap: resamples of the assemblies of every run (with replacement) refitted for the
        uncertainty of x0.
      seed: bootstrap random seed.
      b_range: allowed exponents b.
      weighted: weight each run by 1 / sem^2 (False: equal weights).

    Returns:
      :class:`LimitFit`.

    Raises:
      ValueError: fewer than 4 runs, a non-positive inertial number, or a run without data.
    """
    inertial = np.asarray(inertial, dtype=float)
    data = [np.asarray(v, dtype=float).ravel() for v in values]
    data = [v[np.isfinite(v)] for v in data]
    if inertial.ndim != 1 or inertial.size != len(data):
        raise ValueError(f"quasistatic_limit: {inertial.size} inertial numbers for {len(data)} "
                         "value arrays")
    if inertial.size < 4:
        raise ValueError(f"quasistatic_limit: inertial has {inertial.size} runs, needs >= 4")
    if np.any(inertial <= 0):
        raise ValueError("quasistatic_limit: inertial numbers must be > 0")
    if any(v.size == 0 for v in data):
        raise ValueError("quasistatic_limit: a run has no finite values")
    if not (0 < b_range[0] < b_range[1]):
        raise ValueError(f"quasistatic_limit: b_range = {b_range} must satisfy 0 < lo < hi")
    mean = np.array([v.mean() for v in data])
    sem = np.array([v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else np.nan for v in data])

    def weights_of(s):
        if not weighted or not np.all(np.isfinite(s)) or np.any(s <= 0):
            return np.ones_like(s)
        w = 1.0 / s**2
        return w / w.mean()

    x0, a, b, cost = _fit_power(inertial, mean, weights_of(sem), b_range)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(int(bootstrap)):
        res = [v[rng.integers(0, v.size, v.size)] for v in data]
        m = np.array([r.mean() for r in res])
        boots.append(_fit_power(inertial, m, weights_of(sem), b_range)[0])
    boots = np.asarray(boots)
    boots = boots[np.isfinite(boots)]
    x0_sem = float(boots.std(ddof=1)) if boots.size > 1 else float("nan")
    interval = ((float(np.percentile(boots, 16)), float(np.percentile(boots, 84)))
                if boots.size else (float("nan"), float("nan")))
    rms = float(np.sqrt(np.mean((mean - (x0 + a * inertial**b)) ** 2)))
    return LimitFit(x0, a, b, x0_sem, interval, inertial, mean, sem, rms, int(boots.size))


def kl_divergence(p, q) -> float:
    """KL(p || q) of two histograms (normalised here), inf where q = 0 < p."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    n = max(p.size, q.size)
    p = np.pad(p, (0, n - p.size)) / p.sum()
    q = np.pad(q, (0, n - q.size)) / q.sum()
    m = p > 0
    if np.any(q[m] == 0):
        return float("inf")
    return float(np.sum(p[m] * np.log(p[m] / q[m])))
