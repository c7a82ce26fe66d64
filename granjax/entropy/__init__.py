"""Entropy models of the paper on one exponential-family Newton solver (JAX).

- Model I (MaxEnt, Section 2): :func:`maxent_voids`, :func:`maxent_particles`.
- Model II (packing prior, Section 3): :func:`packing_prior`.
- Model III (MinXEnt, Section 4): :func:`minxent_particles`.
- Table 2's distance: :func:`distance`.
- Calibration (beyond the paper): :func:`fit_friction` fits an effective friction by optax.

All are jit/vmap/grad compatible; gradients through the solves are implicit (exact).
"""

from granjax.entropy._calibrate import FrictionFit as FrictionFit
from granjax.entropy._calibrate import fit_friction as fit_friction
from granjax.entropy._distance import distance as distance
from granjax.entropy._maxent import maxent_particles as maxent_particles
from granjax.entropy._maxent import maxent_voids as maxent_voids
from granjax.entropy._maxent import mean_valence as mean_valence
from granjax.entropy._minxent import READINGS as READINGS
from granjax.entropy._minxent import minxent_particles as minxent_particles
from granjax.entropy._packing import PackingPrior as PackingPrior
from granjax.entropy._packing import contact_angles as contact_angles
from granjax.entropy._packing import packing_prior as packing_prior
from granjax.entropy._solver import METHODS as METHODS
from granjax.entropy._solver import Solution as Solution
from granjax.entropy._solver import default_tol as default_tol
from granjax.entropy._solver import solve_exponential_family as solve_exponential_family

__all__ = [
    "FrictionFit",
    "METHODS",
    "READINGS",
    "PackingPrior",
    "Solution",
    "contact_angles",
    "default_tol",
    "distance",
    "fit_friction",
    "maxent_particles",
    "maxent_voids",
    "mean_valence",
    "minxent_particles",
    "packing_prior",
    "solve_exponential_family",
]
