"""The deformable periodic cell H = [[Lx, t], [0, Ly]]: stress, porosity and the stress servos.

The columns of H are the cell vectors; t (the tilt) is zero except in simple shear and a
strain path with a shear rate.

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
  pressure/mean`` with its feed-forward target). Cyclic: the strain is
  :math:`w(n)\\,\\Delta\\varepsilon` with :func:`strain_wave` w (reversals at
  :math:`\\pm` the amplitude).
- ``simple_shear``: :math:`L_x` fixed, the tilt :math:`t = t_0 + w(n)\\,\\Delta\\gamma\\,
  L_{y0}` exactly at step n (LAMMPS ``fix deform xy erate``: :math:`\\gamma = (t - t_0) /
  L_{y0}`), folded into :math:`|t| \\le L_x / 2` by whole flips :math:`t \\to t - k L_x`
  (the same lattice; fractional :math:`s_x \\to s_x + k s_y`), and :math:`L_y` servoed on p
  (or fixed: constant volume).
- ``path``: a velocity gradient per step, :math:`H_{n+1} = (I + G) H_n` with
  :math:`G = [[g_{xx}, g_{xy}], [0, g_{yy}]]`; each axis either strain-controlled
  (:math:`g_{aa} = -e_{aa}`, compression positive) or stress-controlled (:math:`g_{aa}` the
  servo's rate on :math:`\\sigma_{aa}/p_0 - 1`); :math:`g_{xy}` the shear strain per step;
  flipped as simple shear.
"""

from __future__ import annotations

import jax.numpy as jnp

CELL_CONTROLS = ("fixed", "isotropic", "biaxial", "simple_shear", "path")
#: The controls whose cell may tilt (the engine carries the tilt in its arithmetic).
TILTED_CONTROLS = ("simple_shear", "path")


def strain_wave(step, half_period):
    """The signed strain in increments at step n: n (``half_period`` m = 0, monotonic), or
    the triangle wave 0 -> m -> -m -> 0 of period 4m (cyclic loading: reversals at steps
    m, 3m, 5m, ...), in whole numbers (no drift over any number of cycles)."""
    m = jnp.maximum(half_period, 1)
    k = jnp.mod(step, 4 * m)
    wave = jnp.where(k <= m, k, jnp.where(k <= 3 * m, 2 * m - k, k - 4 * m))
    return jnp.where(half_period > 0, wave, step)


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
             max_rate, smoothing, increment, dt, time_unit, half_period=0):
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
      half_period: steps between strain reversals (0: monotonic), :func:`strain_wave`.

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
        lx_now = box0[0] * (one - strain_wave(step, half_period) * increment)
        lx_next = box0[0] * (one - strain_wave(step + 1, half_period) * increment)
        ly_next = box[1] * (lx_now / lx_next) * (1 + rate[1])
        return jnp.stack([lx_next, ly_next]), rate.at[0].set(0)
    raise ValueError(f"cell control {control!r} is not one of {CELL_CONTROLS}")


def _servo(error, servo_rate, gain, max_rate, smoothing, dt, time_unit):
    """The filtered servo rate of :func:`next_box` for a relative stress error."""
    demand = jnp.clip(gain * (dt / time_unit) * error, -max_rate, max_rate)
    return servo_rate + smoothing * (demand - servo_rate)


def next_tilted(control: str, box, tilt, box0, tilt0, flips, step, pressure, stress,
                servo_rate, pressure_target, gain, max_rate, smoothing, increment, dt,
                time_unit, half_period, servo_axes, rates):
    """The tilted cell at step ``step + 1``: (box (2,), tilt, flips, servo_rate (2,)).

    Args:
      control: ``"simple_shear"`` or ``"path"`` (static).
      box, tilt: (2,) sides and the tilt now; box0, tilt0: at the start of the stage.
      flips: whole flips t -> t - Lx done so far (int); the caller shifts the fractional
        x by (new flips - old flips) s_y.
      step: steps done in this stage. pressure: p now. stress: (2, 2) now (path servo).
      servo_rate: (2,) the servo state; pressure_target, gain, max_rate, smoothing, dt,
        time_unit: as :func:`next_box`.
      increment: shear strain per step (simple shear).
      half_period: steps between reversals (0: monotonic), :func:`strain_wave`.
      servo_axes: (2,) 1 where the side is servoed (simple shear: y on p, or none for
        constant volume; path: on sigma_aa).
      rates: (3,) the path's (e_xx, e_yy, g_xy) per step (compression positive).
    """
    one = jnp.ones((), box.dtype)
    if control == "simple_shear":
        rate = _servo(pressure / pressure_target - 1, servo_rate, gain, max_rate, smoothing,
                      dt, time_unit)
        rate = rate.at[0].set(0) * servo_axes
        lx = box0[0]
        raw = tilt0 + strain_wave(step + 1, half_period) * increment * box0[1]
        k = jnp.round(raw / lx).astype(flips.dtype)
        new_box = jnp.stack([lx, box[1] * (one + rate[1])])
        return new_box, raw - k * lx, k, rate
    if control == "path":
        axial = jnp.stack([stress[0, 0], stress[1, 1]])
        rate = _servo(axial / pressure_target - 1, servo_rate, gain, max_rate, smoothing, dt,
                      time_unit) * servo_axes
        g = jnp.where(servo_axes > 0, rate, -rates[:2])
        lx = box[0] * (one + g[0])
        raw = (one + g[0]) * tilt + rates[2] * box[1]
        k = jnp.round(raw / lx).astype(flips.dtype)
        return jnp.stack([lx, box[1] * (one + g[1])]), raw - k * lx, flips + k, rate
    raise ValueError(f"cell control {control!r} is not one of {TILTED_CONTROLS}")
