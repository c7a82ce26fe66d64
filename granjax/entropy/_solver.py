"""One exponential-family solver for every entropy model of the paper.

The support is the set of pairs (k, ΔM) with k = k_min … k_max and ΔM = 1 … k − 1
(paper Table 1: k is the void valence l or the coordination number n). A prior weight
``prior[k]`` multiplies every cell of column k, and the distribution is

.. math:: P_{k,\\Delta M} = \\frac{w_k}{Z(\\lambda)} \\exp(-\\lambda_1 k - \\lambda_2 \\Delta M)

(paper Eqs. PlDeltaM, Partition, PlDeltaMIII, PartitionIII), with the two multipliers
fixed by the moment targets (⟨k⟩, ⟨ΔM⟩). The multipliers minimise the convex dual

.. math:: f(\\lambda) = \\log Z(\\lambda) + \\lambda \\cdot t

whose gradient is t − E_λ[(k, ΔM)] and whose Hessian is the covariance of (k, ΔM) under
P_λ. It is evaluated with centred features, log Σ w exp(−λ·(x − t)), so that large
multipliers do not overflow.

Methods (static ``method`` argument), used by the stability map:

- ``"newton"`` (default): Newton steps from JAX's gradient and Hessian with a
  backtracking (Armijo) line search on f; where the Newton step is not a descent direction
  (an indefinite rounded Hessian far from the solution) or not finite, the step is −∇f.
- ``"newton-undamped"``: full Newton steps, no line search, no safeguard.
- ``"gradient"``: gradient descent on f with the fixed step 1/L, where L bounds the largest
  eigenvalue of the covariance (Var k + Var ΔM ≤ ((k_max−k_min)² + (k_max−2)²)/4), so
  every step decreases f; it converges linearly and is here to be mapped, not used.

The iteration stops on the relative constraint residual
``max|E[x] − t| / max|t| ≤ tol``: ``tol = 1e-12`` in float64 and ``1e-5`` in float32
(float32 carries ~7 digits and the moments are sums of up to ~100 terms).

Gradients of the result with respect to the targets and the prior are exact: the
multipliers come out of :func:`jax.lax.custom_root`, whose derivative is the implicit
function theorem applied to the moment equations E_λ[x] = t, not the unrolled iterations.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

Array = jax.Array

#: The solver's methods (``method=``): damped Newton (the default), undamped Newton, gradient
#: descent.
METHODS = ("newton", "newton-undamped", "gradient")
_MAX_HALVINGS = 60  # backtracking: step 2**-60 is below any float64 resolution of f


class Solution(NamedTuple):
    """Solution of an exponential-family moment problem over (k, ΔM) pairs.

    Fields (K = k_max − k_min + 1 columns, D = k_max − 1 values of ΔM):

    - ``values``: (K,) float, k = k_min … k_max (valence l or coordination n).
    - ``delta_m``: (D,) float, ΔM = 1 … k_max − 1.
    - ``joint``: (K, D) float, P over the (k, ΔM) support; zero outside it
      (ΔM > k − 1, or a column whose prior weight is zero).
    - ``marginal``: (K,) float, P over k (paper Eqs. PastlDeltaM, PnIII).
    - ``mean``: () float, ⟨k⟩.
    - ``mean_delta_m``: () float, ⟨ΔM⟩.
    - ``entropy``: () float, −Σ P ln P of the joint, in nats (paper Eq. Hl).
    - ``divergence``: () float, Σ P ln(P / w̃), the directed distance from the normalised
      cell prior w̃ (paper Eq. HIII); ln(#cells) − entropy for a uniform prior.
    - ``multipliers``: (2,) float, (λ1, λ2).
    - ``residual``: () float, max|E[(k, ΔM)] − t| / max|t| at the returned multipliers.
    - ``iterations``: () int, accepted iterations (Newton or gradient steps).
    - ``evaluations``: () int, evaluations of (f, ∇f, ∇²f): steps plus line-search halvings.
    - ``converged``: () bool, residual ≤ tol with finite outputs.
    - ``feasible``: () bool, targets strictly inside the convex hull of the support.
    - ``max_value``: () float, the largest k with mass (n_max of the support).
    """

    values: Array
    delta_m: Array
    joint: Array
    marginal: Array
    mean: Array
    mean_delta_m: Array
    entropy: Array
    divergence: Array
    multipliers: Array
    residual: Array
    iterations: Array
    evaluations: Array
    converged: Array
    feasible: Array
    max_value: Array


def default_tol(dtype) -> float:
    """Residual tolerance for a dtype: 1e-12 for float64, 1e-5 for float32/lower."""
    return 1e-12 if jnp.dtype(dtype) == jnp.float64 else 1e-5


def float_dtype():
    """The default floating dtype (float64 when ``jax_enable_x64`` is on)."""
    return jnp.result_type(float)


def _support(k_min: int, k_max: int, dtype):
    """Column values k, ΔM values, and the flat list of support cells (static).

    Returns ks (K,), dms (D,) and cells = (col, row, k_cell, dm_cell): numpy arrays giving
    each of the C cells' column index, ΔM index, k and ΔM (numpy, so that they enter the
    compiled code as constants rather than as gathers).
    """
    ks = jnp.arange(k_min, k_max + 1, dtype=dtype)
    dms = jnp.arange(1, k_max, dtype=dtype)
    col = np.concatenate([np.full(k - 1, k - k_min) for k in range(k_min, k_max + 1)])
    row = np.concatenate([np.arange(k - 1) for k in range(k_min, k_max + 1)])
    return ks, dms, (col, row, (col + k_min).astype(float), (row + 1).astype(float))


def _expand_columns(x: Array, col: np.ndarray) -> Array:
    """(K,) per-column values -> (C,) per-cell values, by static broadcasts (no gather:
    gathers of batched arrays are slow on CPU). ``col`` is the static column of each cell."""
    sizes = np.bincount(col)
    return jnp.concatenate([jnp.broadcast_to(x[i], (int(n),)) for i, n in enumerate(sizes)])


def _to_grid(p: Array, col: np.ndarray, d: int) -> Array:
    """(C,) flat cells -> (K, D) grid, zero where ΔM > k − 1, by static slices and pads."""
    rows, start = [], 0
    for n in (int(n) for n in np.bincount(col)):
        rows.append(jnp.pad(p[start : start + n], (0, d - n)))
        start += n
    return jnp.stack(rows)


def _safe_log(w: Array) -> Array:
    """log w with −inf where w == 0, and a zero (not NaN) derivative there."""
    pos = w > 0
    return jnp.where(pos, jnp.log(jnp.where(pos, w, 1)), -jnp.inf)


def _logits(lam, log_w, targets, ks, dms, cells):
    """Flat (C,) logits of the C support cells, −inf where the column has no prior mass."""
    col, _, k_cell, dm_cell = cells
    lw = _expand_columns(log_w, col)
    k_cell = jnp.asarray(k_cell, ks.dtype)
    dm_cell = jnp.asarray(dm_cell, ks.dtype)
    a = lw - lam[0] * (k_cell - targets[0]) - lam[1] * (dm_cell - targets[1])
    return jnp.where(jnp.isfinite(lw), a, -jnp.inf)


def _dual_by_columns(lam, log_w, targets, ks, dms, cells):
    """The dual f(λ) = log Σ_cells w exp(−λ·(x − t)) = log Z(λ) + λ·t, summed column by
    column: fewer exponentials for the Newton loop than a logsumexp of :func:`_logits`.

    The prior depends on k only, so Σ_cells = Σ_k w_k e^{−λ1 (k − t1)} S_k with
    S_k = Σ_{ΔM=1}^{k−1} e^{b(ΔM)}, b(ΔM) = −λ2 (ΔM − t2). The exponent is linear in ΔM, so
    factor out its largest term: for λ2 ≥ 0 that is ΔM = 1, for λ2 < 0 it is ΔM = k − 1,
    and what is left is G_{k−1}(|λ2|) with G_n(x) = Σ_{j<n} e^{−x j}, a prefix sum of terms
    ≤ 1 that starts at 1 (no overflow, no underflow to log 0). Each branch is the same
    analytic function of λ2, so the ``where`` keeps exact derivatives at λ2 = 0.
    Costs D exponentials and K logarithms instead of one exponential per cell.
    """
    col = cells[0]
    sizes = [int(n) for n in np.bincount(col)]  # k − 1 cells in column k
    lam2 = lam[1]
    pos = lam2 >= 0
    x = jnp.where(pos, lam2, -lam2)
    j = jnp.arange(dms.shape[0], dtype=dms.dtype)
    log_g = jnp.log(jnp.cumsum(jnp.exp(-x * j)))
    log_g = jnp.stack([log_g[n - 1] for n in sizes])
    b_first = -lam2 * (1 - targets[1])
    b_last = -lam2 * (jnp.asarray(sizes, dms.dtype) - targets[1])
    log_s = jnp.where(pos, b_first, b_last) + log_g
    a = log_w - lam[0] * (ks - targets[0]) + log_s
    return jax.nn.logsumexp(a)


def _moments(lam, log_w, targets, ks, dms, cells):
    _, _, k_cell, dm_cell = cells
    logits = _logits(lam, log_w, targets, ks, dms, cells)
    p = jnp.exp(logits - jax.nn.logsumexp(logits))
    return jnp.stack([jnp.sum(p * k_cell), jnp.sum(p * dm_cell)])


def _relative_residual(moments, targets):
    return jnp.max(jnp.abs(moments - targets)) / jnp.max(jnp.abs(targets))


def feasibility(w: Array, targets: Array, k_min: int, k_max: int) -> Array:
    """Whether ``targets`` lie strictly inside the convex hull of the weighted support.

    The support's columns with w_k > 0 span k_lo … k_hi; every column has ΔM from 1 up to
    k − 1, so the hull is {k_lo ≤ x ≤ k_hi, 1 ≤ y ≤ x − 1} and a finite solution exists
    exactly for k_lo < t1 < k_hi and 1 < t2 < t1 − 1.

    Args:
      w: (K,) prior weights over k = k_min … k_max, ≥ 0.
      targets: (2,) (⟨k⟩, ⟨ΔM⟩).

    Returns:
      () bool (traceable).
    """
    ks = jnp.arange(k_min, k_max + 1, dtype=targets.dtype)
    has = w > 0
    k_lo = jnp.min(jnp.where(has, ks, jnp.inf))
    k_hi = jnp.max(jnp.where(has, ks, -jnp.inf))
    t1, t2 = targets[0], targets[1]
    finite = jnp.all(jnp.isfinite(targets)) & jnp.all(jnp.isfinite(w)) & jnp.all(w >= 0)
    return finite & (t1 > k_lo) & (t1 < k_hi) & (t2 > 1) & (t2 < t1 - 1)


def _solve_2x2(h: Array, g: Array) -> Array:
    """h⁻¹ g for a 2×2 h by Cramer's rule (batched LAPACK calls on tiny matrices are slow)."""
    det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
    return jnp.stack([h[1, 1] * g[0] - h[0, 1] * g[1], h[0, 0] * g[1] - h[1, 0] * g[0]]) / det


def _newton_solve(lam0, log_w, targets, ks, dms, cells, *, method: str, max_iter: int, tol: float):
    """The iteration itself (no derivative rules here; see :func:`_solve_core`).

    One loop, one evaluation of f, ∇f and ∇²f per trip (XLA shares the exponential pass
    between them). A trip tries λ + α d; if the damped method's Armijo test rejects it,
    the next trip halves α along the same direction (backtracking spread over trips, so
    the common full step costs no inner loop under vmap). ``iterations`` counts accepted
    steps (bounded by ``max_iter``), ``evaluations`` counts trips (steps plus halvings).
    """
    dual = partial(_dual_by_columns, log_w=log_w, targets=targets, ks=ks, dms=dms, cells=cells)
    # Two unknowns: forward mode for both derivatives (measured 4x faster under vmap on
    # CPU than jax.hessian's forward-over-reverse).
    grad = jax.jacfwd(dual)
    hess = jax.jacfwd(grad)
    dtype = lam0.dtype
    eps = jnp.finfo(dtype).eps
    want_hess = method != "gradient"
    span_k = ks[-1] - ks[0]
    span_m = dms[-1] - dms[0]
    lipschitz = (span_k**2 + span_m**2) / 4
    min_alpha = 0.5**_MAX_HALVINGS

    def evaluate(lam):
        h = hess(lam) if want_hess else jnp.zeros((2, 2), dtype)
        return dual(lam), grad(lam), h

    def residual_of(g):
        # ∇f = t − E[x], so the constraint residual is |∇f| relative to |t|.
        return jnp.max(jnp.abs(g)) / jnp.max(jnp.abs(targets))

    def direction(g, h):
        if method == "gradient":
            return -g / lipschitz
        if method == "newton-undamped":
            return -_solve_2x2(h, g)
        reg = 1e-14 * (1 + jnp.trace(h))
        d = -_solve_2x2(h + reg * jnp.eye(2, dtype=dtype), g)
        # Far from the solution the mass sits on one corner cell, the covariance is ~0 and
        # its rounding can make it indefinite: then the Newton direction is not a descent
        # direction and the steepest-descent direction −∇f is taken instead.
        descent = jnp.all(jnp.isfinite(d)) & (jnp.dot(g, d) < 0)
        return jnp.where(descent, d, -g)

    def cond(state):
        lam, _, g, _, _, _, it, _, stalled = state
        # stop at tol/2: the moments recomputed from the returned P must still meet tol
        going = (residual_of(g) > tol / 2) & ~stalled & jnp.all(jnp.isfinite(lam))
        return (it < max_iter) & going

    def body(state):
        lam, f0, g, h, d, alpha, it, trips, _ = state
        trial = lam + alpha * d
        ft, gt, ht = evaluate(trial)
        if method == "newton":
            slope = jnp.dot(g, d)
            slack = 16 * eps * (1 + jnp.abs(f0))
            negligible = jnp.all(jnp.abs(alpha * d) <= 4 * eps * (1 + jnp.abs(lam)))
            ok = (jnp.isfinite(ft) & (ft <= f0 + 1e-4 * alpha * slope + slack)) | negligible
        else:
            ok = jnp.asarray(True)

        def pick(new, old):
            return jnp.where(ok, new, old)

        lam_n, f_n, g_n, h_n = pick(trial, lam), pick(ft, f0), pick(gt, g), pick(ht, h)
        d_n = jnp.where(ok, direction(gt, ht), d)
        alpha_n = jnp.where(ok, jnp.ones_like(alpha), alpha * 0.5)
        stalled = ~ok & (alpha_n < min_alpha)
        return lam_n, f_n, g_n, h_n, d_n, alpha_n, it + ok, trips + 1, stalled

    f0, g0, h0 = evaluate(lam0)
    zero = jnp.asarray(0)
    state = (
        lam0,
        f0,
        g0,
        h0,
        direction(g0, h0),
        jnp.asarray(1.0, dtype),
        zero,
        zero,
        jnp.asarray(False),
    )
    lam, _, g, _, _, _, it, trips, _ = lax.while_loop(cond, body, state)
    # custom_root's JVP rule wants float aux outputs: the counts travel as floats.
    return lam, (it.astype(dtype), trips.astype(dtype))


@partial(jax.jit, static_argnames=("k_min", "k_max", "method", "max_iter", "tol"))
def _solve_core(w, targets, initial, *, k_min, k_max, method, max_iter, tol):
    """Jitted solve, compiled once per (support size, method, max_iter, tol, dtype)."""
    dtype = targets.dtype
    ks, dms, cells = _support(k_min, k_max, dtype)
    w = w.astype(dtype)
    feasible = feasibility(w, targets, k_min, k_max)
    # An infeasible problem is not iterated (traced inputs cannot raise): solve a stand-in
    # problem (uniform weights, central targets) so every output stays finite.
    safe_w = jnp.where(feasible, w, jnp.ones_like(w))
    center = jnp.asarray([(k_min + k_max) / 2, (k_min + k_max) / 4], dtype)
    safe_t = jnp.where(feasible, targets, center)
    log_w = _safe_log(safe_w)

    def moment_eq(lam):
        return _moments(lam, log_w, safe_t, ks, dms, cells) - safe_t

    def solve(_f, lam0):
        return _newton_solve(
            lam0,
            lax.stop_gradient(log_w),
            lax.stop_gradient(safe_t),
            ks,
            dms,
            cells,
            method=method,
            max_iter=max_iter,
            tol=tol,
        )

    def tangent_solve(g, y):
        return _solve_2x2(jax.jacobian(g)(y), y)

    lam0 = jnp.where(feasible, initial.astype(dtype), jnp.zeros(2, dtype))
    lam, (iterations, evaluations) = lax.custom_root(
        moment_eq, lam0, solve, tangent_solve, has_aux=True
    )

    col, _, k_cell, dm_cell = cells
    logits = _logits(lam, log_w, safe_t, ks, dms, cells)
    log_p = logits - jax.nn.logsumexp(logits)
    on = jnp.isfinite(logits)
    log_p0 = jnp.where(on, log_p, 0)
    p = jnp.where(on, jnp.exp(log_p0), 0)
    joint = _to_grid(p, col, dms.shape[0])
    marginal = joint.sum(axis=1)
    mean = jnp.sum(p * jnp.asarray(k_cell, dtype))
    mean_dm = jnp.sum(p * jnp.asarray(dm_cell, dtype))
    entropy = -jnp.sum(p * log_p0)
    # Directed distance from the normalised cell prior w̃ over the same support.
    log_cell = jnp.where(on, _expand_columns(log_w, col), -jnp.inf)
    log_cell = jnp.where(on, log_cell - jax.nn.logsumexp(log_cell), 0)
    divergence = jnp.sum(p * (log_p0 - log_cell))
    residual = _relative_residual(jnp.stack([mean, mean_dm]), safe_t)
    finite = jnp.all(jnp.isfinite(p)) & jnp.all(jnp.isfinite(lam)) & jnp.isfinite(entropy)
    converged = feasible & finite & (residual <= tol)
    max_value = jnp.max(jnp.where(marginal > 0, ks, -jnp.inf))
    return Solution(
        values=ks,
        delta_m=dms,
        joint=joint,
        marginal=marginal,
        mean=mean,
        mean_delta_m=mean_dm,
        entropy=entropy,
        divergence=divergence,
        multipliers=lam,
        residual=residual,
        iterations=iterations.astype(jnp.int32),
        evaluations=evaluations.astype(jnp.int32),
        converged=converged,
        feasible=feasible,
        max_value=max_value,
    )


def is_concrete(*xs) -> bool:
    """True when none of the inputs is a JAX tracer (so host checks and raising are possible)."""
    leaves = jax.tree_util.tree_leaves(xs)
    return not any(isinstance(x, jax.core.Tracer) for x in leaves)


def solve_exponential_family(
    prior,
    targets,
    *,
    k_min: int,
    k_max: int,
    initial=None,
    method: str = "newton",
    max_iter: int = 100,
    tol: float | None = None,
    throw: bool = True,
) -> Solution:
    """Solve the moment problem P ∝ prior(k) exp(−λ1 k − λ2 ΔM), (⟨k⟩, ⟨ΔM⟩) = targets.

    Args:
      prior: (K,) float ≥ 0, weight of every (k, ΔM) cell of column k = k_min … k_max
        (K = k_max − k_min + 1). Zeros remove the column from the support.
      targets: (2,) float, (⟨k⟩, ⟨ΔM⟩), dimensionless counts.
      k_min, k_max: static support range (compiled once per pair).
      initial: (2,) float, starting multipliers (default 0: the prior itself).
      method: "newton" (damped, default), "newton-undamped" or "gradient".
      max_iter: iteration bound.
      tol: relative residual tolerance (default :func:`default_tol` of the dtype).
      throw: raise if the solve fails. With concrete inputs the failure is a ``ValueError``
        before any iteration (infeasible targets or prior) or a ``RuntimeError`` after it
        (not converged), naming the targets; inside jit/vmap/grad a traced check
        (``equinox.error_if``) raises at run time. With ``throw=False`` the result carries
        ``converged=False`` and finite outputs.

    Returns:
      A :class:`Solution`.

    Raises:
      ValueError: concrete targets outside the support's hull, a non-finite value, or a
        prior with no mass or negative entries.
      RuntimeError: concrete inputs for which the iteration did not converge.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not (isinstance(k_min, int) and isinstance(k_max, int) and 2 <= k_min < k_max):
        raise ValueError(f"support must satisfy 2 <= k_min < k_max, got {k_min}, {k_max}")
    if max_iter < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter}")
    dtype = float_dtype()
    targets = jnp.asarray(targets, dtype)
    prior = jnp.asarray(prior, dtype)
    if prior.shape != (k_max - k_min + 1,):
        raise ValueError(
            f"prior must have shape ({k_max - k_min + 1},) for k = {k_min}..{k_max}, "
            f"got {prior.shape}"
        )
    if targets.shape != (2,):
        raise ValueError(f"targets must have shape (2,), got {targets.shape}")
    initial = jnp.zeros(2, dtype) if initial is None else jnp.asarray(initial, dtype)
    tol = default_tol(dtype) if tol is None else float(tol)
    concrete = is_concrete(prior, targets, initial)
    if concrete:
        _check_concrete(np.asarray(prior), np.asarray(targets), k_min, k_max)
    sol = _solve_core(
        prior,
        targets,
        initial,
        k_min=k_min,
        k_max=k_max,
        method=method,
        max_iter=max_iter,
        tol=tol,
    )
    if throw:
        if concrete:
            if not bool(sol.converged):
                raise RuntimeError(
                    f"exponential-family solve did not converge for targets "
                    f"(<k>, <dM>) = ({float(targets[0])!r}, {float(targets[1])!r}) on "
                    f"k = {k_min}..{k_max} with method={method!r}: residual "
                    f"{float(sol.residual):.3e} > tol {tol:.1e} after "
                    f"{int(sol.iterations)} iterations"
                )
        else:
            # Attached to every field, so the check survives whichever output is used.
            sol = eqx.error_if(
                sol,
                ~sol.converged,
                "granjax.entropy: exponential-family solve did not converge (targets "
                "outside the support, a prior without mass, or max_iter reached); "
                "call with throw=False to inspect `converged`/`residual`",
            )
    return sol


def _check_concrete(prior: np.ndarray, targets: np.ndarray, k_min: int, k_max: int) -> None:
    if not np.all(np.isfinite(prior)) or np.any(prior < 0):
        raise ValueError(f"prior must be finite and >= 0, got {prior.tolist()}")
    if not np.any(prior > 0):
        raise ValueError("prior has no mass: every weight is zero")
    if not np.all(np.isfinite(targets)):
        raise ValueError(f"targets must be finite, got {targets.tolist()}")
    ks = np.arange(k_min, k_max + 1)
    k_lo, k_hi = ks[prior > 0].min(), ks[prior > 0].max()
    t1, t2 = float(targets[0]), float(targets[1])
    if not (k_lo < t1 < k_hi):
        raise ValueError(
            f"target <k> = {t1!r} is outside the open range ({k_lo}, {k_hi}) spanned by the "
            f"support's columns with prior mass"
        )
    if not (1 < t2 < t1 - 1):
        raise ValueError(
            f"target <dM> = {t2!r} is outside the open range (1, <k> - 1) = (1, {t1 - 1!r})"
        )
