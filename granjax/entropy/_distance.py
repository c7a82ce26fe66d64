"""The distance of the paper's Table 2 (Eq. distance2)."""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np

from granjax.entropy._solver import float_dtype, is_concrete


def _as_distribution(p):
    values = getattr(p, "values", None)
    probs = getattr(p, "marginal", p)
    return (None if values is None else np.asarray(values)), probs


def distance(p_est, p_dem, values=None):
    """Σ_n P_est ln(P_est / P_DEM), the directed distance of Table 2 (Eq. distance2).

    Bins with P_est = 0 contribute nothing. A bin with P_est > 0 and P_DEM = 0 makes the
    distance infinite; with concrete inputs a warning names the bin.

    Args:
      p_est: the estimate: a (K,) float array, or a result with ``values`` and ``marginal``
        (:class:`Solution`, :class:`PackingPrior`).
      p_dem: the measured distribution, same forms. When both carry ``values`` they are
        aligned on them; plain arrays are aligned by position (the shorter zero-padded).
      values: optional (K,) labels of the bins, used in the warning.

    Returns:
      () float, nats (inf where the estimate has mass the measurement lacks).

    Raises:
      ValueError: (concrete input) negative or non-finite probabilities, or bins that
        cannot be aligned.
    """
    v_est, a = _as_distribution(p_est)
    v_dem, b = _as_distribution(p_dem)
    dtype = float_dtype()
    a = jnp.asarray(a, dtype)
    b = jnp.asarray(b, dtype)
    if v_est is not None and v_dem is not None:
        labels = np.union1d(v_est, v_dem)
        a = jnp.zeros(labels.shape, dtype).at[np.searchsorted(labels, v_est)].set(a)
        b = jnp.zeros(labels.shape, dtype).at[np.searchsorted(labels, v_dem)].set(b)
        values = labels
    else:
        size = max(a.shape[0], b.shape[0])
        a = jnp.pad(a, (0, size - a.shape[0]))
        b = jnp.pad(b, (0, size - b.shape[0]))
        if values is None:
            values = v_est if v_est is not None else v_dem
    if is_concrete(a, b):
        an, bn = np.asarray(a), np.asarray(b)
        for name, x in (("p_est", an), ("p_dem", bn)):
            if not np.all(np.isfinite(x)) or np.any(x < 0):
                raise ValueError(f"{name} must be finite and >= 0, got {x.tolist()}")
        bad = np.nonzero((an > 0) & (bn == 0))[0]
        for i in bad:
            label = f"{values[i]:g}" if values is not None and i < len(values) else f"#{i}"
            warnings.warn(
                f"distance: bin {label} has P_est = {an[i]:.3g} > 0 but P_dem = 0; "
                "the distance is infinite",
                RuntimeWarning,
                stacklevel=2,
            )
    pos = a > 0
    safe_b = jnp.where(pos & (b > 0), b, 1)
    safe_a = jnp.where(pos, a, 1)
    terms = jnp.where(pos, jnp.where(b > 0, a * jnp.log(safe_a / safe_b), jnp.inf), 0)
    return jnp.sum(terms)
