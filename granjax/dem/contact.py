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
    dtype = branch.dtype
    zero = jnp.zeros((), dtype)
    d2 = jnp.sum(branch * branch)
    positive = d2 > 0
    # Gradient-safe: no sqrt or division at zero distance (coincident centres, padding).
    dist = jnp.sqrt(jnp.where(positive, d2, jnp.ones((), dtype)))
    n = jnp.where(positive, branch / dist, jnp.zeros_like(branch))
    t = jnp.stack([-n[1], n[0]])
    overlap = radius_i + radius_j - dist
    touching = valid & positive & (overlap > 0)

    m_eff = mass_i * mass_j / (mass_i + mass_j)
    kn, kt = law.normal_stiffness, law.tangential_stiffness
    c_n = 2 * law.normal_damping * jnp.sqrt(m_eff * kn)
    c_t = 2 * law.tangential_damping * jnp.sqrt(m_eff * kt)

    v_n = jnp.dot(branch_rate, n)
    v_t = jnp.dot(branch_rate, t) - (radius_i * spin_i + radius_j * spin_j)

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
    force = fn * n + ft * t
    return ContactResult(
        force=force,
        torque_i=-radius_i * ft,
        torque_j=-radius_j * ft,
        normal_force=fn,
        tangential_force=ft,
        history=xi,
        overlap=overlap,
        touching=touching,
    )
