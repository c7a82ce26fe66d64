"""The scales of a study (``granjax reproduce --scale``): how many assemblies, which strain
increment, which inertial numbers for the quasi-static (I -> 0) extrapolation.

The scene itself (disks, sizes, friction, stress, contact law) is always the paper's
(:class:`granjax.dem.Scene` defaults); a scale only sets how finely and how often it is run.
The quick scale is chosen from the speed-accuracy study (``experiments/speed_accuracy.py``):
see its table for what it costs in accuracy.
"""

from __future__ import annotations

import dataclasses

from granjax import paper
from granjax.dem.scene import Scene


@dataclasses.dataclass(frozen=True)
class Scale:
    """One scale of the reproduction.

    Attributes:
      name: "quick" or "paper".
      assemblies: assemblies of the main run (the paper: 168).
      increment: strain per step of the main run (the paper: 1e-6).
      dt_ratio: time step in t_c = sqrt(m_min / kn).
      dtype: "float64" or "float32".
      strain: final strain; snapshots: snapshot strains (0 = the compacted state, then the
        paper's, :attr:`Scene.snapshot_strains`).
      friction_sweep: friction coefficients of the sweep (one batch, one mu per assembly).
      sweep_assemblies: assemblies per friction coefficient.
      sweep_increment: strain per step of the sweep (None: the main run's).
      limit_increments: increments of the inertial-number series (>= 4, spanning >= a decade
        of I; the main run's increment is one of them and is not rerun).
      limit_assemblies: assemblies per extra run of the series.
      journal_seeds: seeds of the journal's seed study (the paper: 50).
    """

    name: str
    assemblies: int
    increment: float
    dt_ratio: float = 0.1
    dtype: str = "float64"
    strain: float = 0.25
    snapshots: tuple[float, ...] = (0.0, *Scene().snapshot_strains)
    friction_sweep: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    sweep_assemblies: int = 2
    sweep_increment: float | None = None
    limit_increments: tuple[float, ...] = ()
    limit_assemblies: int = 4
    journal_seeds: int = paper.SEEDS

    def __post_init__(self):
        if self.assemblies < 1:
            raise ValueError(f"Scale: assemblies = {self.assemblies} must be >= 1")
        if not self.increment > 0:
            raise ValueError(f"Scale: increment = {self.increment} must be > 0")
        if self.sweep_increment is not None and not self.sweep_increment > 0:
            raise ValueError(f"Scale: sweep_increment = {self.sweep_increment} must be > 0")
        if not 0 < self.dt_ratio:
            raise ValueError(f"Scale: dt_ratio = {self.dt_ratio} must be > 0")
        if self.limit_increments and len(self.limit_increments) < 4:
            raise ValueError("Scale: limit_increments needs >= 4 increments (or none)")


SCALES: dict[str, Scale] = {
    # quick: dt 0.2 t_c (paired against 0.1 at this I and at 2.3e-4: no bias, BENCHMARKS.md);
    # the main run at I = 9.2e-5, a tenth of the paper's 9.2e-4 (the paper scale's lowest-I
    # run, the same packings), because every critical-state statistic still moves above it
    # (n-bar 3.12 at 9.2e-4, 3.18 at 2.3e-4, 3.21 at 1.2e-4); the sweep at 2.3e-4; the I
    # series a decade up from the main run (9.2e-5 .. 1.2e-3), 4 assemblies each (a jackknife
    # standard error at every point).
    "quick": Scale(
        name="quick", assemblies=8, increment=2e-7, dt_ratio=0.2, sweep_assemblies=2,
        sweep_increment=5e-7, limit_increments=(2e-7, 5e-7, 1e-6, 2.5e-6),
        limit_assemblies=4),
    # paper: the paper's 168 assemblies at its I (9.2e-4: increment 2e-6 at dt 0.2 t_c); the
    # I series goes 1.5 decades BELOW it (2.8e-5 .. 1.8e-3), where the statistics still move:
    # an extrapolation from above the main run's I would rest on the least quasi-static points.
    "paper": Scale(
        name="paper", assemblies=168, increment=2e-6, dt_ratio=0.2, sweep_assemblies=8,
        limit_increments=(6e-8, 2e-7, 5e-7, 1e-6, 2e-6, 4e-6), limit_assemblies=8),
}
