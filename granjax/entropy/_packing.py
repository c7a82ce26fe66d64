"""Model II: the geometric and kinetic packing prior P_n^II (paper Section 3).

For an inner disk of diameter D0 and an ordered cyclic set S = (D1, …, Dn) of outer disks
that all touch it, θ_j is the angle at D0's centre between D_j and D_{j+1} when those two
also touch each other (law of cosines on the triangle of radii sums):

.. math:: \\cos\\theta_j = \\frac{a^2 + b^2 - c^2}{2ab},\\quad
          a = r_0 + r_j,\\ b = r_0 + r_{j+1},\\ c = r_j + r_{j+1}

and the gap is α_S = 2π − Σ_j θ_j, set to zero where negative (the n disks do not fit).
For n = 2 the kinetic (squirt) limit replaces the geometry: α = 4 arctan μ. Then
(paper Eqs. estimateIIpre0–estimateII)

.. math:: Q_n = \\sum_{D_0} P_{D_0} \\sum_{S} \\alpha_S \\prod_{k \\in S} P_{D_k},
          \\qquad P_n^{II} = Q_n / \\textstyle\\sum_n Q_n

Two methods evaluate Q_n for n = 3 … n_cap:

- ``"exact"``: every one of the r^n ordered sets, vectorised and chunked (sizes are read
  from a flat index by digit extraction, so no index table is stored). Affordable while
  r^n_cap is moderate (four sizes at n_cap = 12 is 1.7e7 sets).
- ``"transfer"``: a transfer operator over the summed angle. The state after placing
  D1 … Dj is the weight of (D1, Dj, Σθ) with Σθ on a grid of ``bins`` points over
  [0, 2π]; each step pushes the weight to Σθ + θ(Dj, Dj+1), split linearly between the
  two neighbouring grid points (mass and mean conserved exactly), and the cycle is
  closed by evaluating max(0, 2π − Σθ − θ(Dn, D1)) on the grid. Cost n·r³·bins per D0,
  independent of r^n, so it serves many sizes or a discretised continuous distribution.
  Its error against ``"exact"`` is measured in ``benchmarks/entropy.py``.

A gap that is zero in exact arithmetic (six equal disks around a seventh: Σθ = 2π) comes
out as ±1e-16 in floating point; gaps below 64·eps·2π are treated as exact zeros so that
such sets have no mass and n_max is right.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from granjax.entropy._solver import float_dtype, is_concrete

Array = jax.Array

_EXACT_MAX_SETS = 2**25  # r**n_cap above this: "auto" picks the transfer operator
_CHUNK = 2**16


class PackingPrior(NamedTuple):
    """Model II result.

    Fields (K = n_cap − 1 values n = 2 … n_cap; r sizes):

    - ``values``: (K,) float, n = 2 … n_cap.
    - ``marginal``: (K,) float, P_n^II (zero-padded above n_max).
    - ``mean``: () float, Σ n P_n^II.
    - ``q``: (K,) float, the unnormalised Q_n (radians; Eq. estimateIIpre).
    - ``q_by_size``: (r, K) float, Q_n split by the inner size D0 (Σ over D0 gives ``q``).
    - ``n_max``: () int, the largest n with Q_n > 0.
    - ``truncated``: () bool, Q_{n_cap} > 0: the cap cut the distribution (raise n_cap).
    """

    values: Array
    marginal: Array
    mean: Array
    q: Array
    q_by_size: Array
    n_max: Array
    truncated: Array


def contact_angles(diameters: Array) -> Array:
    """θ[i0, a, b]: angle at inner disk i0 between touching outer disks a and b, radians.

    Args:
      diameters: (r,) float, disk diameters (length units).

    Returns:
      (r, r, r) float, θ from the law of cosines on the triangle of radii sums.
    """
    rad = diameters / 2
    r0 = rad[:, None, None]
    ra = rad[None, :, None]
    rb = rad[None, None, :]
    a = r0 + ra
    b = r0 + rb
    c = ra + rb
    cos = (a * a + b * b - c * c) / (2 * a * b)
    return jnp.arccos(jnp.clip(cos, -1.0, 1.0))


def _zero_tol(dtype) -> float:
    return 64 * float(jnp.finfo(dtype).eps) * 2 * math.pi


def _q_exact_n(theta0: Array, fractions: Array, n: int) -> Array:
    """Σ_S α_S Π P over all r^n ordered sets S around one inner size (θ0 = θ[i0])."""
    r = fractions.shape[0]
    total = r**n
    two_pi = jnp.asarray(2 * math.pi, theta0.dtype)
    tol = _zero_tol(theta0.dtype)
    log_f = jnp.log(fractions)
    powers = jnp.asarray([r**j for j in range(n)], dtype=jnp.int64 if total > 2**31 else jnp.int32)

    def chunk_sum(idx):
        valid = idx < total
        digits = (idx[:, None] // powers[None, :]) % r  # sizes of D1 … Dn
        nxt = jnp.roll(digits, -1, axis=1)
        gap = two_pi - theta0[digits, nxt].sum(axis=1)
        gap = jnp.where((gap > tol) & valid, gap, 0)
        return jnp.sum(gap * jnp.exp(log_f[digits].sum(axis=1)))

    if total <= _CHUNK:
        return chunk_sum(jnp.arange(total, dtype=powers.dtype))
    n_chunks = -(-total // _CHUNK)
    offsets = jnp.arange(_CHUNK, dtype=powers.dtype)

    def body(carry, c):
        return carry + chunk_sum(c * _CHUNK + offsets), None

    chunks = jnp.arange(n_chunks, dtype=powers.dtype)
    out, _ = jax.lax.scan(body, jnp.zeros((), theta0.dtype), chunks)
    return out


def _q_transfer(theta0: Array, fractions: Array, n_cap: int, bins: int) -> Array:
    """Q_n, n = 3 … n_cap, around one inner size by the summed-angle transfer operator."""
    dtype = theta0.dtype
    r = fractions.shape[0]
    two_pi = 2 * math.pi
    h = two_pi / bins
    grid = jnp.arange(bins + 1, dtype=dtype) * h  # Σθ grid over [0, 2π]
    tol = _zero_tol(dtype)

    def push(w, shift):
        # Move every grid weight by `shift` (≥ 0): k whole cells plus a fraction f, split
        # linearly between cells i+k and i+k+1 (mass and mean conserved). Weight pushed
        # past 2π has no gap left and falls off the end of the grid.
        pos = shift / h
        k = jnp.floor(pos)
        f = pos - k
        k = k.astype(jnp.int32)
        padded = jnp.concatenate([jnp.zeros(bins + 2, dtype), w])
        lo = jax.lax.dynamic_slice(padded, (bins + 2 - k,), (bins + 1,))
        hi = jax.lax.dynamic_slice(padded, (bins + 1 - k,), (bins + 1,))
        return (1 - f) * lo + f * hi

    # push_pairs(st)[a, b, :] = push(st[a, :], θ0[a, b])
    push_pairs = jax.vmap(jax.vmap(push, in_axes=(None, 0)), in_axes=(0, 0))
    # gap of closing the cycle from the last disk b back to the first s1: (s1, b, grid)
    close_gap = two_pi - grid[None, None, :] - theta0.T[:, :, None]
    close_gap = jnp.where(close_gap > tol, close_gap, 0)

    def step(state, _):
        # state[s1, a, :] -> new[s1, b, :] = P_b Σ_a push(state[s1, a, :], θ0[a, b])
        moved = jax.vmap(push_pairs, in_axes=(0, None))(state, theta0)
        new = jnp.einsum("sabk,b->sbk", moved, fractions)
        return new, jnp.sum(new * close_gap)

    # state[s1, sj, :]: weight of sequences that start at size s1 and end at sj.
    state = jnp.zeros((r, r, bins + 1), dtype)
    state = state.at[jnp.arange(r), jnp.arange(r), 0].set(fractions)
    # After placing D1 (state), each step places one more disk: n = 2, 3, …; keep n ≥ 3.
    state, _ = step(state, None)  # n = 2 sequences (their geometric Q is unused)
    _, qs = jax.lax.scan(step, state, None, length=n_cap - 2)
    return qs


@partial(jax.jit, static_argnames=("n_cap", "method", "bins"))
def _packing_core(diameters, fractions, friction, *, n_cap, method, bins):
    dtype = diameters.dtype
    fractions = fractions / jnp.sum(fractions)
    theta = contact_angles(diameters)
    if method == "exact":
        per_size = [
            jax.vmap(lambda t0, n=n: _q_exact_n(t0, fractions, n))(theta)
            for n in range(3, n_cap + 1)
        ]
        q_geo = jnp.stack(per_size, axis=1)  # (r, n_cap-2)
    else:
        q_geo = jax.vmap(lambda t0: _q_transfer(t0, fractions, n_cap, bins))(theta)
    q2 = 4 * jnp.arctan(friction) * jnp.ones((diameters.shape[0], 1), dtype)
    q_by_size = fractions[:, None] * jnp.concatenate([q2, q_geo], axis=1)
    q = q_by_size.sum(axis=0)
    marginal = q / jnp.sum(q)
    values = jnp.arange(2, n_cap + 1, dtype=dtype)
    n_max = jnp.max(jnp.where(q > 0, jnp.arange(2, n_cap + 1), 0))
    return PackingPrior(
        values=values,
        marginal=marginal,
        mean=jnp.sum(values * marginal),
        q=q,
        q_by_size=q_by_size,
        n_max=n_max,
        truncated=q[-1] > 0,
    )


def packing_prior(
    diameters,
    fractions,
    friction,
    *,
    n_cap: int = 12,
    method: str = "auto",
    bins: int = 2048,
) -> PackingPrior:
    """Model II: P_n^II from the gaps of outer-disk sets and the squirt limit.

    Args:
      diameters: (r,) float > 0, the particle sizes (length units; only ratios matter).
      fractions: (r,) float ≥ 0, number fractions P_D of the sizes (summing to 1).
      friction: () float ≥ 0, the inter-particle friction coefficient μ.
      n_cap: static cap on n (support n = 2 … n_cap, zero-padded above n_max).
      method: "exact", "transfer", or "auto" (exact while r**n_cap ≤ 2**25).
      bins: grid points over [0, 2π] for the transfer operator.

    Returns:
      :class:`PackingPrior`. Differentiable with respect to ``diameters``, ``fractions``
      and ``friction`` (the gap is piecewise linear in the angles).

    Raises:
      ValueError: (concrete inputs) a non-positive or non-finite diameter, negative or
        non-finite fractions, fractions not summing to 1 (within 1e-6), shapes that
        differ, μ < 0 or non-finite, n_cap < 3, an unknown method, or a distribution
        truncated by n_cap (Q_{n_cap} > 0).
    """
    if method not in ("auto", "exact", "transfer"):
        raise ValueError(f"method must be 'auto', 'exact' or 'transfer', got {method!r}")
    if not isinstance(n_cap, int) or n_cap < 3:
        raise ValueError(f"n_cap must be an integer >= 3, got {n_cap!r}")
    if not isinstance(bins, int) or bins < 16:
        raise ValueError(f"bins must be an integer >= 16, got {bins!r}")
    dtype = float_dtype()
    diameters = jnp.atleast_1d(jnp.asarray(diameters, dtype))
    fractions = jnp.atleast_1d(jnp.asarray(fractions, dtype))
    friction = jnp.asarray(friction, dtype)
    if diameters.ndim != 1 or diameters.shape != fractions.shape:
        raise ValueError(
            f"diameters and fractions must be 1-D of equal length, got shapes "
            f"{diameters.shape} and {fractions.shape}"
        )
    r = diameters.shape[0]
    if method == "auto":
        method = "exact" if r**n_cap <= _EXACT_MAX_SETS else "transfer"
    concrete = is_concrete(diameters, fractions, friction)
    if concrete:
        d, f, mu = np.asarray(diameters), np.asarray(fractions), float(friction)
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ValueError(f"diameters must be finite and > 0, got {d.tolist()}")
        if not np.all(np.isfinite(f)) or np.any(f < 0):
            raise ValueError(f"fractions must be finite and >= 0, got {f.tolist()}")
        if abs(f.sum() - 1) > 1e-6:
            raise ValueError(f"fractions must sum to 1 (within 1e-6), got sum {f.sum()!r}")
        if not (np.isfinite(mu) and mu >= 0):
            raise ValueError(f"friction must be finite and >= 0, got {mu!r}")
    out = _packing_core(diameters, fractions, friction, n_cap=n_cap, method=method, bins=bins)
    if concrete and bool(out.truncated):
        raise ValueError(
            f"n_cap={n_cap} truncates Model II: Q_{n_cap} = {float(out.q[-1]):.3e} > 0 for "
            f"diameters {np.asarray(diameters).tolist()}; raise n_cap"
        )
    return out
