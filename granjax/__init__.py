"""granjax: a differentiable JAX toolkit for the topology of dense granular flow.

Subpackages (imported on demand, so that ``import granjax`` does not start JAX):

- :mod:`granjax.entropy` -- the three entropy models of the paper (MaxEnt, packing prior,
  MinXEnt) on one Newton solver with implicit gradients.
- :mod:`granjax.topology` -- contact-network analysis on host arrays.
- :mod:`granjax.dem` -- 2D frictional-disk DEM on jax-md.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
