"""Model I: maximum topological entropy (Jaynes MaxEnt), paper Section 2 and Table 1."""

from __future__ import annotations

import math

import jax.numpy as jnp

from granjax.entropy._solver import (
    Solution,
    float_dtype,
    is_concrete,
    solve_exponential_family,
)


def mean_valence(mean_coordination):
    """l̄ = 2 n̄ / (n̄ − 2), paper Eq. (CoordValence), for the load-bearing graph on a torus."""
    return 2 * mean_coordination / (mean_coordination - 2)


def _check_scalar(name: str, value) -> float:
    v = float(value)
    if not math.isfinite(v):  # on the host: a jnp check would compile
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _uniform(targets, k_min: int, k_max: int, solver: dict) -> Solution:
    """Model I's solve: the uniform prior over the cells of k = k_min … k_max."""
    return solve_exponential_family(
        jnp.ones(k_max - k_min + 1, targets.dtype), targets, k_min=k_min, k_max=k_max, **solver
    )


def maxent_voids(
    mean_coordination,
    l_max: int = 14,
    **solver,
) -> Solution:
    """Model I for void valences: P_{l,ΔM} of maximum entropy (paper Eqs. Constraint2–PastlDeltaM).

    Support l = 3 … l_max, ΔM = 1 … l − 1 (uniform prior); constraints

    .. math:: \\langle l \\rangle = \\frac{2\\bar n}{\\bar n - 2}, \\qquad
              \\langle \\Delta M \\rangle = \\frac{\\bar n}{\\bar n - 2}

    Args:
      mean_coordination: () float, n̄ of the load-bearing particles (contacts per particle).
      l_max: static upper bound on the valence (paper: 14).
      **solver: keyword arguments of :func:`solve_exponential_family` (``throw``, ``method``,
        ``initial``, ``max_iter``, ``tol``).

    Returns:
      :class:`Solution` with ``values`` = l = 3 … l_max.

    Raises:
      ValueError: (concrete input) n̄ not finite, n̄ ≤ 2, or l̄ = 2n̄/(n̄−2) outside (3, l_max),
        i.e. n̄ outside (2 l_max/(l_max − 2), 6).
    """
    if not isinstance(l_max, int) or l_max < 4:
        raise ValueError(f"l_max must be an integer >= 4, got {l_max!r}")
    if is_concrete(mean_coordination):  # checked before any conversion (it would compile)
        v = _check_scalar("mean_coordination", mean_coordination)
        lo = 2 * l_max / (l_max - 2)
        if not v > 2:
            raise ValueError(f"mean_coordination must be > 2 (got {v!r})")
        if not (lo < v < 6):
            raise ValueError(
                f"mean_coordination = {v!r} gives mean valence {float(mean_valence(v))!r}, "
                f"outside (3, l_max={l_max}); allowed mean_coordination range is "
                f"({lo!r}, 6)"
            )
    nbar = jnp.asarray(mean_coordination, float_dtype())
    lbar = mean_valence(nbar)
    return _uniform(jnp.stack([lbar, lbar / 2]), 3, l_max, solver)


def maxent_particles(
    mean_coordination,
    n_max: int = 7,
    **solver,
) -> Solution:
    """Model I for coordination numbers, via the dual (void) graph (paper Table 1).

    Support n = 2 … n_max, ΔM = 1 … n − 1 (uniform prior); constraints
    ⟨n⟩ = n̄ and ⟨ΔM⟩ = n̄ / 2.

    Args:
      mean_coordination: () float, n̄ of the load-bearing particles.
      n_max: static upper bound on n (paper: 7).
      **solver: keyword arguments of :func:`solve_exponential_family` (``throw``, ``method``,
        ``initial``, ``max_iter``, ``tol``).

    Returns:
      :class:`Solution` with ``values`` = n = 2 … n_max.

    Raises:
      ValueError: (concrete input) n̄ not finite or outside (2, n_max).
    """
    if not isinstance(n_max, int) or n_max < 3:
        raise ValueError(f"n_max must be an integer >= 3, got {n_max!r}")
    if is_concrete(mean_coordination):  # checked before any conversion (it would compile)
        v = _check_scalar("mean_coordination", mean_coordination)
        if not (2 < v < n_max):
            raise ValueError(f"mean_coordination must lie in (2, n_max={n_max}), got {v!r}")
    nbar = jnp.asarray(mean_coordination, float_dtype())
    return _uniform(jnp.stack([nbar, nbar / 2]), 2, n_max, solver)
