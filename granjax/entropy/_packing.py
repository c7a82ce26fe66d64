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
    - ``mean_deficit``: (r,) float, radians: the mean deficit 2π − Σθ of the neighbour sets
      around each inner size, weighted as the model weights them (for n = 2 the geometric
      deficit 2π − 2θ of a set whose weight is the squirt gap 4 arctan μ).
    - ``tilt``: (r,) float, the multiplier η per inner size (0 without pre-knowledge).
    - ``deficit_residual``: (r,) float, relative error of the constrained mean deficits.
    """

    values: Array
    marginal: Array
    mean: Array
    q: Array
    q_by_size: Array
    n_max: Array
    truncated: Array
    mean_deficit: Array
    tilt: Array
    deficit_residual: Array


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


def _q_exact_n(theta0: Array, fractions: Array, n: int, eta=None) -> Array:
    """Moments of the gap over all r^n ordered sets S around one inner size (θ0 = θ[i0]).

    Returns (3,): Σ_S α_S^j Π P e^{−η α_S}, j = 1, 2, 3 (η = 0 when ``eta`` is None):
    Q_n itself, then the gap-weighted sums that give the mean and spread of the deficit.
    """
    r = fractions.shape[0]
    total = r**n
    dtype = theta0.dtype
    two_pi = jnp.asarray(2 * math.pi, dtype)
    tol = _zero_tol(dtype)
    log_f = jnp.log(fractions)
    eta = jnp.zeros((), dtype) if eta is None else eta
    powers = jnp.asarray([r**j for j in range(n)], dtype=jnp.int64 if total > 2**31 else jnp.int32)

    def chunk_sum(idx):
        valid = idx < total
        digits = (idx[:, None] // powers[None, :]) % r  # sizes of D1 … Dn
        nxt = jnp.roll(digits, -1, axis=1)
        gap = two_pi - theta0[digits, nxt].sum(axis=1)
        gap = jnp.where((gap > tol) & valid, gap, 0)
        w = gap * jnp.exp(log_f[digits].sum(axis=1) - eta * gap)
        return jnp.stack([jnp.sum(w), jnp.sum(w * gap), jnp.sum(w * gap * gap)])

    if total <= _CHUNK:
        return chunk_sum(jnp.arange(total, dtype=powers.dtype))
    n_chunks = -(-total // _CHUNK)
    offsets = jnp.arange(_CHUNK, dtype=powers.dtype)

    def body(carry, c):
        return carry + chunk_sum(c * _CHUNK + offsets), None

    chunks = jnp.arange(n_chunks, dtype=powers.dtype)
    out, _ = jax.lax.scan(body, jnp.zeros(3, dtype), chunks)
    return out


def _two_neighbour_moments(theta0: Array, fractions: Array, friction, eta) -> Array:
    """n = 2 around one inner size: weight 4 arctan μ P_a P_b, deficit 2π − 2θ(a, b).

    The squirt limit sets the weight (paper Fig. Squirt); the deficit that a measurement of
    the neighbour set sees is the geometric one, 2π minus the two touching-pair angles.
    Returns (3,): Σ w δ^j e^{−η δ}, j = 0, 1, 2.
    """
    delta = 2 * math.pi - 2 * theta0
    w = 4 * jnp.arctan(friction) * fractions[:, None] * fractions[None, :] * jnp.exp(-eta * delta)
    return jnp.stack([jnp.sum(w), jnp.sum(w * delta), jnp.sum(w * delta * delta)])


def _q_transfer(theta0: Array, fractions: Array, n_cap: int, bins: int) -> Array:
    """(n_cap − 2, 3) gap moments Σ α^j Π P, j = 1, 2, 3, for n = 3 … n_cap around one
    inner size, by the summed-angle transfer operator (the first column is Q_n)."""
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
        wg = new * close_gap
        return new, jnp.stack([jnp.sum(wg), jnp.sum(wg * close_gap), jnp.sum(wg * close_gap**2)])

    # state[s1, sj, :]: weight of sequences that start at size s1 and end at sj.
    state = jnp.zeros((r, r, bins + 1), dtype)
    state = state.at[jnp.arange(r), jnp.arange(r), 0].set(fractions)
    # After placing D1 (state), each step places one more disk: n = 2, 3, …; keep n ≥ 3.
    state, _ = step(state, None)  # n = 2 sequences (their geometric Q is unused)
    _, qs = jax.lax.scan(step, state, None, length=n_cap - 2)
    return qs


def _size_moments(theta0, fractions, friction, eta, *, n_cap, method, bins):
    """(n_cap − 1, 3): Σ w δ^j e^{−η δ}, j = 0, 1, 2, for n = 2 … n_cap around one inner
    size, with w the Model II weight (α Π P) and δ the deficit of the set."""
    two = _two_neighbour_moments(theta0, fractions, friction, eta)
    if method == "exact":
        geo = jnp.stack([_q_exact_n(theta0, fractions, n, eta) for n in range(3, n_cap + 1)])
    else:
        geo = _q_transfer(theta0, fractions, n_cap, bins)
    return jnp.concatenate([two[None, :], geo], axis=0)


def _solve_tilt(theta0, fractions, friction, target, *, n_cap, method, bins):
    """η with E[δ | D0] = target under P(S | D0) ∝ w_S e^{−η δ_S} (MinXEnt, one moment).

    Damped Newton on the convex dual F(η) = log T0(η) + η·target (F' = target − mean,
    F'' = variance), implicit derivative through ``lax.custom_root``. Returns (η, residual).
    """
    moments = partial(
        _size_moments, theta0, fractions, friction, n_cap=n_cap, method=method, bins=bins
    )

    def stats(eta):
        t = moments(eta).sum(axis=0)
        mean = t[1] / t[0]
        return jnp.log(t[0]), mean, t[2] / t[0] - mean**2

    def mean_eq(eta):
        return stats(eta)[1] - target

    def solve(_f, eta0):
        tgt = jax.lax.stop_gradient(target)

        def dual(eta):
            return stats(eta)[0] + eta * tgt

        def cond(c):
            eta, it, res = c
            return (it < 60) & (res > 1e-13 * tgt)

        def body(c):
            eta, it, _ = c
            _, mean, var = stats(eta)
            step = (mean - tgt) / jnp.maximum(var, 1e-300)
            f0 = dual(eta)

            def ls_cond(a):
                return (dual(eta + a * step) > f0 + 1e-12 * (1 + jnp.abs(f0))) & (a > 1e-12)

            alpha = jax.lax.while_loop(ls_cond, lambda a: a * 0.5, jnp.ones_like(eta))
            eta = eta + alpha * step
            return eta, it + 1, jnp.abs(stats(eta)[1] - tgt)

        eta, _, _ = jax.lax.while_loop(cond, body, (eta0, 0, jnp.abs(mean_eq(eta0))))
        return eta

    eta = jax.lax.custom_root(mean_eq, jnp.zeros_like(target), solve, lambda g, y: y / g(1.0))
    return eta, jnp.abs(mean_eq(eta)) / target


@partial(jax.jit, static_argnames=("n_cap", "method", "bins"))
def _packing_core(diameters, fractions, friction, deficit_target, *, n_cap, method, bins):
    dtype = diameters.dtype
    fractions = fractions / jnp.sum(fractions)
    theta = contact_angles(diameters)
    kw = dict(n_cap=n_cap, method=method, bins=bins)
    if deficit_target is None:
        eta = jnp.zeros(diameters.shape[0], dtype)
        deficit_residual = jnp.zeros(diameters.shape[0], dtype)
    else:
        eta, deficit_residual = jax.vmap(
            lambda t0, tgt: _solve_tilt(t0, fractions, friction, tgt, **kw)
        )(theta, deficit_target)
    m = jax.vmap(lambda t0, e: _size_moments(t0, fractions, friction, e, **kw))(theta, eta)
    q_by_size = fractions[:, None] * m[:, :, 0]  # (r, n_cap − 1)
    q = q_by_size.sum(axis=0)
    marginal = q / jnp.sum(q)
    values = jnp.arange(2, n_cap + 1, dtype=dtype)
    n_max = jnp.max(jnp.where(q > 0, jnp.arange(2, n_cap + 1), 0))
    totals = m.sum(axis=1)  # (r, 3)
    return PackingPrior(
        values=values,
        marginal=marginal,
        mean=jnp.sum(values * marginal),
        q=q,
        q_by_size=q_by_size,
        n_max=n_max,
        truncated=q[-1] > 0,
        mean_deficit=totals[:, 1] / totals[:, 0],
        tilt=eta,
        deficit_residual=deficit_residual,
    )


def packing_prior(
    diameters,
    fractions,
    friction,
    *,
    n_cap: int = 12,
    method: str = "auto",
    bins: int = 2048,
    mean_deficit=None,
) -> PackingPrior:
    """Model II: P_n^II from the gaps of outer-disk sets and the squirt limit.

    With ``mean_deficit`` (the pre-knowledge the paper suggests at the end of Section 3:
    measured mean deficits, 162° and 172° for its small and large disks), the neighbour
    sets around each inner size D0 are reweighted by MinXEnt with that one moment,
    P(S | D0) ∝ α_S Π P_Dk · exp(−η_{D0} δ_S), η_{D0} chosen so that E[δ | D0] equals the
    measured mean; the inner-size fractions are kept. δ_S = 2π − Σθ_j is the deficit of
    the set (for n = 2 the geometric 2π − 2θ, whose weight stays the squirt gap).

    Args:
      diameters: (r,) float > 0, the particle sizes (length units; only ratios matter).
      fractions: (r,) float ≥ 0, number fractions P_D of the sizes (summing to 1).
      friction: () float ≥ 0, the inter-particle friction coefficient μ.
      n_cap: static cap on n (support n = 2 … n_cap, zero-padded above n_max).
      method: "exact", "transfer", or "auto" (exact while r**n_cap ≤ 2**25).
      bins: grid points over [0, 2π] for the transfer operator.
      mean_deficit: optional (r,) float, radians, the mean deficit to impose per size
        (in (0, 2π)); needs ``method="exact"`` (or "auto" choosing it).

    Returns:
      :class:`PackingPrior`. Differentiable with respect to ``diameters``, ``fractions``
      and ``friction`` (the gap is piecewise linear in the angles).

    Raises:
      ValueError: (concrete inputs) a non-positive or non-finite diameter, negative or
        non-finite fractions, fractions not summing to 1 (within 1e-6), shapes that
        differ, μ < 0 or non-finite, n_cap < 3, an unknown method, or a distribution
        truncated by n_cap (Q_{n_cap} > 0), or a ``mean_deficit`` of the wrong shape,
        outside (0, 2π), or with the transfer method.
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
    deficit = None
    if mean_deficit is not None:
        if method != "exact":
            raise ValueError("mean_deficit needs method='exact' (the transfer method has no tilt)")
        deficit = jnp.atleast_1d(jnp.asarray(mean_deficit, dtype))
        if deficit.shape != diameters.shape:
            raise ValueError(
                f"mean_deficit needs one value per diameter: shape {deficit.shape} for "
                f"{diameters.shape[0]} diameters"
            )
        if is_concrete(deficit):
            dv = np.asarray(deficit)
            if not np.all(np.isfinite(dv)) or np.any(dv <= 0) or np.any(dv >= 2 * math.pi):
                raise ValueError(f"mean_deficit must lie in (0, 2π) radians, got {dv.tolist()}")
            if concrete:
                # the largest deficit a set can have: two neighbours at the smallest angle
                th = np.asarray(contact_angles(diameters))
                top = 2 * math.pi - 2 * th.min(axis=(1, 2))
                if np.any(dv >= top):
                    raise ValueError(
                        f"mean_deficit {dv.tolist()} must stay below the largest deficit per "
                        f"size, {top.tolist()} radians (two neighbours at the smallest angle)"
                    )
    out = _packing_core(
        diameters, fractions, friction, deficit, n_cap=n_cap, method=method, bins=bins
    )
    if deficit is not None and concrete and is_concrete(deficit):
        ok = np.asarray(out.deficit_residual) <= 1e-9  # False for NaN too
        if not np.all(ok) or not np.all(np.isfinite(np.asarray(out.tilt))):
            raise RuntimeError(
                f"mean_deficit {np.asarray(deficit).tolist()} could not be met: relative "
                f"residuals {np.asarray(out.deficit_residual).tolist()} (a target beyond "
                f"the deficits the sets can have)"
            )
    if concrete and bool(out.truncated):
        raise ValueError(
            f"n_cap={n_cap} truncates Model II: Q_{n_cap} = {float(out.q[-1]):.3e} > 0 for "
            f"diameters {np.asarray(diameters).tolist()}; raise n_cap"
        )
    return out
