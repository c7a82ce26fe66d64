"""Calibrating a model parameter to a measured histogram with optax (beyond the paper)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from granjax.entropy._distance import distance
from granjax.entropy._minxent import minxent_particles
from granjax.entropy._packing import packing_prior
from granjax.entropy._solver import float_dtype

MODELS = ("model2", "model3")


class FrictionFit(NamedTuple):
    """Result of :func:`fit_friction`.

    - ``friction``: () float, the fitted effective friction μ_eff.
    - ``loss``: () float, Table 2's distance Σ P_model ln(P_model / P_DEM) at μ_eff (nats).
    - ``history``: (steps + 1,) float, the loss after each optimiser step (first: the start).
    - ``friction_history``: (steps + 1,) float, μ after each step.
    - ``marginal``: (K,) float, the model's P_n at μ_eff over n = 2 … n_cap.
    - ``converged``: () bool, the last 20 steps changed μ by less than ``tol`` (relative).
    """

    friction: float
    loss: float
    history: np.ndarray
    friction_history: np.ndarray
    marginal: np.ndarray
    converged: bool


def fit_friction(
    p_dem,
    diameters,
    fractions,
    *,
    model: str = "model2",
    mean_coordination: float | None = None,
    reading: str = "cell",
    start: float = 0.5,
    steps: int = 300,
    learning_rate: float = 0.05,
    tol: float = 1e-4,
    n_cap: int = 12,
) -> FrictionFit:
    """Fit an effective friction μ_eff (the squirt limit's) so a model's P_n matches a measurement.

    Minimises the distance of Table 2 (Eq. distance2), D(μ) = Σ_n P_n(μ) ln(P_n(μ) / P_n^DEM),
    over μ = softplus(θ) > 0 with ``optax.adam``; the gradient is exact (implicit through
    Model III's solve, direct through Model II's enumeration).

    Args:
      p_dem: (K',) float, the measured P_n over n = 2, 3, … (zero-padded to n_cap − 1).
      diameters, fractions: the size distribution (as :func:`packing_prior`).
      model: "model2" (fit P^II itself) or "model3" (fit P^III with prior P^II(μ); needs
        ``mean_coordination``).
      mean_coordination: n̄ for Model III (usually the measured one).
      reading: Model III's reading.
      start: initial μ (> 0).
      steps: optimiser steps.
      learning_rate: adam's step size on θ.
      tol: relative change of μ over the last 20 steps that counts as converged.
      n_cap: Model II's static cap.

    Returns:
      :class:`FrictionFit`.

    Raises:
      ValueError: an unknown model, a missing n̄ for Model III, start ≤ 0, a measured
        histogram that is not a distribution, or one that has zeros where the model has mass
        at the start (the distance is infinite there: such bins cannot be fitted).
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if model == "model3" and mean_coordination is None:
        raise ValueError("model='model3' needs mean_coordination")
    if not start > 0:
        raise ValueError(f"start must be > 0, got {start!r}")
    dtype = float_dtype()
    p = np.zeros(n_cap - 1)
    pd = np.asarray(p_dem, dtype=float)
    if pd.ndim != 1 or pd.size > n_cap - 1:
        raise ValueError(f"p_dem must be 1-D over n = 2 … {n_cap}, got shape {pd.shape}")
    p[: pd.size] = pd
    if np.any(p < 0) or not np.isfinite(p).all() or abs(p.sum() - 1) > 1e-6:
        raise ValueError("p_dem must be a probability distribution (≥ 0, summing to 1)")
    p_dem_j = jnp.asarray(p, dtype)

    def marginal(mu):
        prior = packing_prior(diameters, fractions, mu, n_cap=n_cap)
        if model == "model2":
            return prior.marginal
        return minxent_particles(mean_coordination, prior, reading=reading).marginal

    start_marg = np.asarray(marginal(start))
    bad = np.nonzero((start_marg > 0) & (p == 0))[0]
    if bad.size:
        raise ValueError(
            f"p_dem is zero at n = {(bad + 2).tolist()} where the model has mass: the distance "
            "is infinite there (pool more snapshots, or trim the model's support)"
        )

    def loss_fn(theta):
        return distance(marginal(jax.nn.softplus(theta)), p_dem_j)

    opt = optax.adam(learning_rate)
    theta0 = jnp.asarray(np.log(np.expm1(start)), dtype)  # softplus⁻¹(start)

    @jax.jit
    def step(theta, state):
        loss, g = jax.value_and_grad(loss_fn)(theta)
        updates, state = opt.update(g, state, theta)
        return optax.apply_updates(theta, updates), state, loss

    theta, state = theta0, opt.init(theta0)
    losses, mus = [], [float(jax.nn.softplus(theta0))]
    for _ in range(steps):
        theta, state, loss = step(theta, state)
        losses.append(float(loss))
        mus.append(float(jax.nn.softplus(theta)))
    final_loss = float(loss_fn(theta))
    losses.append(final_loss)
    mus_arr = np.asarray(mus)
    tail = mus_arr[-21:]
    converged = bool(np.all(np.abs(tail - tail[-1]) <= tol * abs(tail[-1])))
    return FrictionFit(
        friction=float(mus_arr[-1]),
        loss=final_loss,
        history=np.asarray(losses),
        friction_history=mus_arr,
        marginal=np.asarray(marginal(float(mus_arr[-1]))),
        converged=converged,
    )
