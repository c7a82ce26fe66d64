"""The deformable periodic cell H = diag(Lx, Ly): stress, porosity and the stress servos.

Stress from the contacts (DESIGN.md), compression positive, force per length:

.. math::  \\sigma = \\frac{1}{A} \\sum_c f_c \\otimes \\ell_c, \\quad A = L_x L_y, \\quad
           p = (\\sigma_{11} + \\sigma_{22}) / 2, \\quad q = (\\sigma_{11} - \\sigma_{22}) / 2

Cell controls (one assembly; ``p`` is the pressure of the previous step):

- ``fixed``: H constant (tests).
- ``isotropic``: both sides follow :math:`dL/L = \\mathrm{clip}(g_c\\,(dt/t_c)(p/p_0 - 1),
  \\pm r_{max})` per step, filtered (see :func:`next_box`) (the LAMMPS peer's ``fix
  deform/pressure ... pressure/mean``).
- ``biaxial``: :math:`L_x = L_{x0} (1 - n\\,\\Delta\\varepsilon)` exactly at step n (engineering
  strain, no drift), and :math:`L_y` follows the isochoric feed-forward
  :math:`L_{x,n} / L_{x,n+1}` times the proportional servo
  :math:`1 + \\mathrm{clip}(g_s (dt/t_c)(p/p_0 - 1), \\pm r_{max})` (the peer's ``y
  pressure/mean`` with its feed-forward target).
"""

from __future__ import annotations

import jax.numpy as jnp

CELL_CONTROLS = ("fixed", "isotropic", "biaxial")


def mean_stress(stress: jnp.ndarray) -> jnp.ndarray:
    """p = (s11 + s22) / 2 of a (..., 2, 2) stress."""
    return 0.5 * (stress[..., 0, 0] + stress[..., 1, 1])


def stress_ratio(stress: jnp.ndarray) -> jnp.ndarray:
    """q / p = (s11 - s22) / (s11 + s22); zero where p = 0 (no contacts)."""
    s = stress[..., 0, 0] + stress[..., 1, 1]
    safe = jnp.where(s != 0, s, jnp.ones_like(s))
    return jnp.where(s != 0, (stress[..., 0, 0] - stress[..., 1, 1]) / safe, jnp.zeros_like(s))


def porosity(box: jnp.ndarray, radius: jnp.ndarray) -> jnp.ndarray:
    """1 - (sum of disk areas) / (Lx Ly); box (2,), radius (N,)."""
    return 1 - jnp.pi * jnp.sum(radius * radius) / (box[0] * box[1])


def next_box(control: str, box, box0, step, pressure, servo_rate, pressure_target, gain,
             max_rate, smoothing, increment, dt, time_unit):
    """The side lengths (2,) at step ``step + 1`` and the new servo state.

    The servo's relative rate per step is a first-order filter of the proportional demand,
    ``r <- r + a (clip(g (dt/t_c)(p/p0 - 1), +-r_max) - r)`` with ``a = smoothing``: the
    contact dashpots respond to the cell's rate within one step, and an unfiltered servo
    then flips its rate every step (a period-2 instability, seen at a 40-disk scale).

    Args:
      control: one of :data:`CELL_CONTROLS` (static).
      box: (2,) now; box0: (2,) at the start of the stage (biaxial reference).
      step: int, steps done in this stage.
      pressure: p at this step (force per length).
      servo_rate: (2,) the servo state: relative rate per step of each side.
      pressure_target: p0, force per length.
      gain: servo gain per t_c per unit relative stress error.
      max_rate: cap on the servo's |dL/L| per step.
      smoothing: filter weight a in (0, 1] (dt / servo time constant).
      increment: engineering strain per step (biaxial).
      dt, time_unit: the time step and t_c.

    Returns:
      (box (2,), servo_rate (2,)).
    """
    if control == "fixed":
        return box, servo_rate
    error = pressure / pressure_target - 1
    demand = jnp.clip(gain * (dt / time_unit) * error, -max_rate, max_rate)
    rate = servo_rate + smoothing * (demand - servo_rate)
    if control == "isotropic":
        return box * (1 + rate), rate
    if control == "biaxial":
        one = jnp.ones((), box.dtype)
        lx_now = box0[0] * (one - step * increment)
        lx_next = box0[0] * (one - (step + 1) * increment)
        ly_next = box[1] * (lx_now / lx_next) * (1 + rate[1])
        return jnp.stack([lx_next, ly_next]), rate.at[0].set(0)
    raise ValueError(f"cell control {control!r} is not one of {CELL_CONTROLS}")
