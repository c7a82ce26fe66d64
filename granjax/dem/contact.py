"""Contact law of one pair: linear spring-dashpot normal force, Cundall-Strack tangential spring.

Conventions (DESIGN.md, Snapshot format): for a pair i < j the branch vector l runs from the
centre of i to the (image of the) centre of j, n = l / |l|, t = (-n_y, n_x); the force on j
from i is ``fn n + ft t`` (fn >= 0 repulsive), the force on i is its negative.

Normal law (same kn for every pair, whatever the radii):

.. math::  f_n = \\max(0,\\; k_n \\delta - c_n \\dot\\ell_n), \\quad
           \\delta = r_i + r_j - |\\ell|, \\quad c_n = 2 \\zeta_n \\sqrt{m_{eff} k_n}

The clamp at zero is LAMMPS's ``limit_damping``: damping never makes a contact attractive.

Tangential law (Cundall & Strack 1979) with history :math:`\\xi` (a signed length along t,
which in 2D is the spring kept in the tangent plane as the contact rotates):

.. math::  \\dot\\xi = v_t = \\dot\\ell \\cdot t - (r_i \\omega_i + r_j \\omega_j), \\quad
           f_t = -k_t \\xi - c_t v_t, \\quad |f_t| \\le \\mu f_n

with :math:`\\dot\\ell = v_j - v_i + \\dot H H^{-1} \\ell`: the peculiar velocities plus the affine
velocity of the homogeneously deforming cell. For a contact across the periodic boundary the
latter contains :math:`\\dot H k` (k the image shift), the affine velocity of the image. On slip
the spring is rescaled so that the capped force is reproduced:
:math:`\\xi = -(f_t^{cap} + c_t v_t) / k_t` (as LAMMPS ``gran/hooke/history``). The history is
reset to zero when the contact opens.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class ContactLaw(NamedTuple):
    """Per-assembly constants of the contact law (each a scalar array).

    Attributes:
      friction: mu.
      normal_stiffness: kn, force per length.
      tangential_stiffness: kt, force per length.
      normal_damping: zeta_n, dimensionless damping ratio.
      tangential_damping: zeta_t, dimensionless (c_t = 2 zeta_t sqrt(m_eff kt)).
    """

    friction: jnp.ndarray
    normal_stiffness: jnp.ndarray
    tangential_stiffness: jnp.ndarray
    normal_damping: jnp.ndarray
    tangential_damping: jnp.ndarray


class ContactResult(NamedTuple):
    """What the law returns for one pair (scalars unless stated).

    Attributes:
      force: (2,) force on j from i (zero when not touching).
      torque_i: torque on i; torque_j: torque on j (both -r ft).
      normal_force: fn >= 0; tangential_force: ft along t (zero when not touching).
      history: the updated spring xi (zero when not touching).
      overlap: delta (may be negative: a gap).
      touching: bool, delta > 0 on a valid pair.
    """

    force: jnp.ndarray
    torque_i: jnp.ndarray
    torque_j: jnp.ndarray
    normal_force: jnp.ndarray
    tangential_force: jnp.ndarray
    history: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray


def pair_force(
    branch: jnp.ndarray,
    branch_rate: jnp.ndarray,
    spin_i: jnp.ndarray,
    spin_j: jnp.ndarray,
    radius_i: jnp.ndarray,
    radius_j: jnp.ndarray,
    mass_i: jnp.ndarray,
    mass_j: jnp.ndarray,
    history: jnp.ndarray,
    valid: jnp.ndarray,
    law: ContactLaw,
    dt: jnp.ndarray,
) -> ContactResult:
    """The contact law for one pair, one time step.

    Args:
      branch: (2,) l, centre of i to centre of (the image of) j, length units.
      branch_rate: (2,) dl/dt (peculiar plus affine), length per time.
      spin_i, spin_j: angular velocities (counter-clockwise positive), 1/time.
      radius_i, radius_j, mass_i, mass_j: disk radii and masses.
      history: xi from the previous step (length), aligned with this pair.
      valid: bool, False for padding pairs of the neighbor list.
      law: :class:`ContactLaw`.
      dt: time step; the spring advances by v_t dt.

    Returns:
      :class:`ContactResult`.
    """
    res = pair_law(branch[..., 0], branch[..., 1], branch_rate[..., 0], branch_rate[..., 1],
                   spin_i, spin_j, radius_i, radius_j, mass_i, mass_j, history, valid, law, dt)
    return ContactResult(
        force=jnp.stack([res.force_x, res.force_y], axis=-1),
        torque_i=-radius_i * res.tangential_force,
        torque_j=-radius_j * res.tangential_force,
        normal_force=res.normal_force,
        tangential_force=res.tangential_force,
        history=res.history,
        overlap=res.overlap,
        touching=res.touching,
    )


class PairLaw(NamedTuple):
    """What :func:`pair_law` returns, one array per component (each of the pairs' shape).

    Attributes:
      force_x, force_y: force on j from i (zero when not touching).
      normal_force, tangential_force, history, overlap, touching: as :class:`ContactResult`.
    """

    force_x: jnp.ndarray
    force_y: jnp.ndarray
    normal_force: jnp.ndarray
    tangential_force: jnp.ndarray
    history: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray


def pair_damping(mass_i, mass_j, law: ContactLaw):
    """Dashpot coefficients (c_n, c_t) = 2 zeta sqrt(m_eff k), m_eff = m_i m_j / (m_i + m_j)
    (constant for a pair: the integrator computes them once per neighbor-list build)."""
    m_eff = mass_i * mass_j / (mass_i + mass_j)
    c_n = 2 * law.normal_damping * jnp.sqrt(m_eff * law.normal_stiffness)
    c_t = 2 * law.tangential_damping * jnp.sqrt(m_eff * law.tangential_stiffness)
    return c_n, c_t


def pair_law(branch_x, branch_y, rate_x, rate_y, spin_i, spin_j, radius_i, radius_j, mass_i,
             mass_j, history, valid, law: ContactLaw, dt, damping=None) -> PairLaw:
    """The contact law of :func:`pair_force`, elementwise over arrays of pairs.

    The same arithmetic, written component by component (x and y separate, no length-2
    vector axis): every argument is an array of the pairs' shape (e.g. (C,), or scalars), the
    fields of ``law`` and ``dt`` broadcast. This is the form the integrator uses: XLA turns
    vmapped 2-vector dot products into tiny batched matrix products, and a trailing axis of 2
    into strided memory; plain elementwise arithmetic fuses into one loop over the pairs.

    Args:
      branch_x, branch_y: components of l (length).
      rate_x, rate_y: components of dl/dt (length per time).
      spin_i, spin_j, radius_i, radius_j, mass_i, mass_j, history, valid, law, dt: as
        :func:`pair_force`.
      damping: (c_n, c_t) of :func:`pair_damping` if already known (the masses are then
        not used).

    Returns:
      :class:`PairLaw`.
    """
    zero, nx, ny, overlap, touching = _geometry(branch_x, branch_y, radius_i, radius_j, valid)
    kn, kt = law.normal_stiffness, law.tangential_stiffness
    c_n, c_t = pair_damping(mass_i, mass_j, law) if damping is None else damping

    v_n = rate_x * nx + rate_y * ny
    v_t = (rate_y * nx - rate_x * ny) - (radius_i * spin_i + radius_j * spin_j)

    fn = jnp.maximum(kn * overlap - c_n * v_n, zero)
    xi_trial = history + v_t * dt
    ft_trial = -kt * xi_trial - c_t * v_t
    cap = law.friction * fn
    slip = jnp.abs(ft_trial) > cap
    ft = jnp.where(slip, cap * jnp.sign(ft_trial), ft_trial)
    xi = jnp.where(slip, -(ft + c_t * v_t) / kt, xi_trial)

    fn = jnp.where(touching, fn, zero)
    ft = jnp.where(touching, ft, zero)
    xi = jnp.where(touching, xi, zero)
    return PairLaw(
        force_x=fn * nx - ft * ny,
        force_y=fn * ny + ft * nx,
        normal_force=fn,
        tangential_force=ft,
        history=xi,
        overlap=overlap,
        touching=touching,
    )


def normal_law(branch_x, branch_y, rate_x, rate_y, radius_i, radius_j, valid, law: ContactLaw,
               damping_n) -> PairLaw:
    """The normal part of :func:`pair_law` alone (the whole law at mu = 0, where the
    tangential force is zero): elementwise over arrays of pairs, ``damping_n`` = c_n of
    :func:`pair_damping`. ``tangential_force`` and ``history`` are returned as zeros."""
    zero, nx, ny, overlap, touching = _geometry(branch_x, branch_y, radius_i, radius_j, valid)
    v_n = rate_x * nx + rate_y * ny
    fn = jnp.where(touching, jnp.maximum(law.normal_stiffness * overlap - damping_n * v_n, zero),
                   zero)
    zeros = jnp.zeros_like(fn)
    return PairLaw(force_x=fn * nx, force_y=fn * ny, normal_force=fn, tangential_force=zeros,
                   history=zeros, overlap=overlap, touching=touching)


def unit_normal(branch_x, branch_y):
    """(|l|, n_x, n_y, |l| > 0) of pairs with branch components (bx, by), elementwise;
    n = 0 and |l| = 1 where l = 0 (gradient-safe: no sqrt or division at zero distance, as
    for coincident centres and padding slots)."""
    dtype = jnp.result_type(branch_x)
    d2 = branch_x * branch_x + branch_y * branch_y
    positive = d2 > 0
    dist = jnp.sqrt(jnp.where(positive, d2, jnp.ones((), dtype)))
    inv = jnp.where(positive, 1 / dist, jnp.zeros((), dtype))
    return dist, branch_x * inv, branch_y * inv, positive  # t = (-ny, nx)


def _geometry(branch_x, branch_y, radius_i, radius_j, valid):
    """(zero, n_x, n_y, overlap, touching) of pairs with branch components (bx, by)."""
    zero = jnp.zeros((), jnp.result_type(branch_x))
    dist, nx, ny, positive = unit_normal(branch_x, branch_y)
    overlap = radius_i + radius_j - dist
    touching = valid & positive & (overlap > 0)
    return zero, nx, ny, overlap, touching
