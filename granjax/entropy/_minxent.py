"""Model III: minimum cross-entropy (Kullback MinXEnt) with the Model II prior (paper Section 4)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from granjax.entropy._packing import PackingPrior
from granjax.entropy._solver import Solution, float_dtype, is_concrete, solve_exponential_family

#: Model III's readings of the prior (``reading=``): q_n on every (n, ΔM) cell, or q_n / (n − 1).
READINGS = ("cell", "spread")


def minxent_particles(
    mean_coordination,
    prior,
    reading: str = "cell",
    **solver,
) -> Solution:
    """Model III: P_{n,ΔM} closest (MinXEnt) to the prior q_n under ⟨n⟩ = n̄, ⟨ΔM⟩ = n̄/2.

    Minimises the directed distance of Eq. (HIII) subject to Eqs. (ConstraintIIIa–b);
    the solution is Eq. (PlDeltaMIII). The paper's text and Eq. (HIII) differ on how the
    prior q_n over n enters the (n, ΔM) cells, so both readings are offered:

    - ``reading="cell"``: q_n multiplies every cell (n, ΔM), as Eq. (HIII) is written,
      P ∝ q_n exp(−λ1 n − λ2 ΔM). A uniform q gives Model I exactly.
    - ``reading="spread"``: q_n is spread over the n − 1 cells of column n, weight
      q_n / (n − 1). A prior whose mean is already n̄ is returned unchanged (the text's
      claim that P^III then coincides with P^II).

    The default is the reading the DEM data favour, ``"cell"``: the one whose Table 2
    distance from the DEM's P_n is smaller (``experiments/table2.py``; the reproduction's
    report, Table 2 row, gives both distances).

    Args:
      mean_coordination: () float, n̄ of the load-bearing particles.
      prior: a :class:`PackingPrior` (its ``marginal`` over n = 2 … n_cap), or a (K,) float
        array ≥ 0 over n = 2 … K + 1. Zeros restrict the support.
      reading: "cell" or "spread".
      **solver: keyword arguments of :func:`solve_exponential_family` (``throw``, ``method``,
        ``initial``, ``max_iter``, ``tol``).

    Returns:
      :class:`Solution` with ``values`` = n = 2 … K + 1; ``divergence`` is the minimised
      directed distance from the (normalised) cell prior.

    Raises:
      ValueError: (concrete input) an unknown reading, a prior that is not 1-D with at least
        two entries, negative, non-finite or without mass, or n̄ outside (2, n_max) where
        n_max is the largest n with prior mass.
    """
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")
    q = prior.marginal if isinstance(prior, PackingPrior) else prior
    dtype = float_dtype()
    q = jnp.asarray(q, dtype)
    if q.ndim != 1 or q.shape[0] < 2:
        raise ValueError(f"prior must be 1-D over n = 2 … n_max with >= 2 entries, got {q.shape}")
    n_cap = q.shape[0] + 1
    nbar = jnp.asarray(mean_coordination, dtype)
    if is_concrete(q, nbar):
        qa = np.asarray(q)
        if not np.all(np.isfinite(qa)) or np.any(qa < 0):
            raise ValueError(f"prior must be finite and >= 0, got {qa.tolist()}")
        if not np.any(qa > 0):
            raise ValueError("prior has no mass: every q_n is zero")
        n_vals = np.arange(2, n_cap + 1)
        lo, hi = n_vals[qa > 0].min(), n_vals[qa > 0].max()
        v = float(nbar)
        if not (np.isfinite(v) and lo < v < hi):
            raise ValueError(
                f"mean_coordination must lie in ({lo}, n_max={hi}) for this prior "
                f"(n with prior mass), got {v!r}"
            )
    ns = jnp.arange(2, n_cap + 1, dtype=dtype)
    weights = q if reading == "cell" else q / (ns - 1)
    return solve_exponential_family(
        weights,
        jnp.stack([nbar, nbar / 2]),
        k_min=2,
        k_max=n_cap,
        **solver,
    )
