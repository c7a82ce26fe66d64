"""2D frictional-disk DEM on jax-md: Cundall-Strack contacts with tangential history, a
stress-controlled deformable periodic cell, many assemblies per compiled call.

Public API (shared by the CLI and the notebooks):

- :class:`Scene` -- the frozen configuration, defaults = the paper's scene;
- :func:`compact` -- random sparse mixtures compacted isotropically to p (a batch);
- :func:`shear` -- biaxial compression at constant p, snapshots, history, checkpoints;
- :class:`DEMError` -- a loud failure naming the assembly, the step and the quantity.

Modules: :mod:`~granjax.dem.contact` (contact law), :mod:`~granjax.dem.cell` (cell, stress,
servos), :mod:`~granjax.dem.neighbors` (jax-md space and lists), :mod:`~granjax.dem.integrator`
(velocity Verlet with rotation), :mod:`~granjax.dem.compaction`, :mod:`~granjax.dem.biaxial`
(protocol and host loop), :mod:`~granjax.dem.driver` (batch driver, checkpoints).
"""

from granjax.dem.biaxial import HISTORY_COLUMNS as HISTORY_COLUMNS
from granjax.dem.biaxial import ShearResult as ShearResult
from granjax.dem.biaxial import read_history as read_history
from granjax.dem.biaxial import shear as shear
from granjax.dem.compaction import Assemblies as Assemblies
from granjax.dem.compaction import compact as compact
from granjax.dem.compaction import random_mixture as random_mixture
from granjax.dem.contact import ContactLaw as ContactLaw
from granjax.dem.contact import pair_force as pair_force
from granjax.dem.driver import DEMError as DEMError
from granjax.dem.integrator import DEMState as DEMState
from granjax.dem.integrator import Params as Params
from granjax.dem.scene import Scene as Scene

__all__ = [
    "HISTORY_COLUMNS", "Assemblies", "ContactLaw", "DEMError", "DEMState", "Params", "Scene",
    "ShearResult", "compact", "pair_force", "random_mixture", "read_history", "shear",
]
