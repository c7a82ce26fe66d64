"""granjax: a differentiable JAX toolkit for the topology of dense granular flow.

Subpackages (imported on demand, so that ``import granjax`` does not start JAX):

- :mod:`granjax.entropy` -- the three entropy models of the paper (MaxEnt, packing prior,
  MinXEnt) on one Newton solver with implicit gradients.
- :mod:`granjax.topology` -- contact-network analysis on host arrays.
- :mod:`granjax.dem` -- 2D frictional-disk DEM on jax-md.
- :mod:`granjax.runs` -- the run folder's files: history.csv, snapshot names, run records,
  merging (numpy).
- :mod:`granjax.analysis` -- run-level critical-state statistics and the I -> 0 limit (numpy).
- :mod:`granjax.scales` -- the scales of a study (quick, paper).
- :mod:`granjax.packings` -- compacted packings rebuilt from a run's strain-0 snapshots.
- :mod:`granjax.sensitivity` -- derivatives through the DEM (any parameter or initial field,
  forward or reverse mode, checked against finite differences; critical-state derivatives).
- :mod:`granjax.trajectory` -- snapshots as frames of GSD trajectories (OVITO, HOOMD's ``gsd``;
  the ``trajectory`` extra), read back exactly.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
