"""Contact law of one pair: a linear (Hooke) or Hertz spring-dashpot normal force, the
Cundall-Strack tangential spring, and damping given as a ratio or as a coefficient of
restitution (:func:`damping_for_restitution`).

Conventions (DESIGN.md, Snapshot format): for a pair i < j the branch vector l runs from the
centre of i to the (image of the) centre of j, n = l / |l|, t = (-n_y, n_x); the force on j
from i is ``fn n + ft t`` (fn >= 0 repulsive), the force on i is its negative.

Normal law (same kn for every pair, whatever the radii):

.. math::  f_n = \\max(0,\\; k_n \\delta - c_n \\dot\\ell_n), \\quad
           \\delta = r_i + r_j - |\\ell|, \\quad c_n = 2 \\zeta_n \\sqrt{m_{eff} k_n}

The clamp at zero is LAMMPS's ``limit_damping``: damping never makes a contact attractive.

Hertz normal law (:data:`LAWS` ``"hertz"``; LAMMPS ``pair granular hertz/material``, whose
contact of two disks is that of two spheres of their radii):

.. math::  f_n = \\max(0,\\; K \\delta^{3/2} - c_n(\\delta) \\dot\\ell_n), \\quad
           K = \\tfrac43 E^* \\sqrt{R^*}, \\quad
           c_n(\\delta) = 2 \\zeta_n \\sqrt{m_{eff}\\, k(\\delta)}, \\quad
           k(\\delta) = \\tfrac{d f_n}{d\\delta} = \\tfrac32 K \\delta^{1/2}

with R* = r_i r_j / (r_i + r_j) and E* = E / (2 (1 - nu^2)) (two disks of one material). The
dashpot on the tangent stiffness makes the coefficient of restitution independent of the
impact speed (Tsuji's scaling), so one damping ratio gives one e for every collision, as in the
linear law.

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

Mindlin's tangential law (:data:`TANGENTIAL_LAWS` ``"mindlin"``, with the Hertz normal law;
LAMMPS ``tangential mindlin NULL``): the same spring with history, its stiffness that of the
Hertz contact's tangential compliance,

.. math::  k_t(\\delta) = 8 G^* a, \\quad a = \\sqrt{R^* \\delta}, \\quad
           G^* = \\frac{E}{4 (2 - \\nu)(1 + \\nu)}, \\quad
           c_t(\\delta) = 2 \\zeta_t \\sqrt{m_{eff}\\, k_t(\\delta)}

(two disks of one material: G* = G / (2 (2 - nu)), G = E / (2 (1 + nu))), so that k_t / k_n =
2 (1 - nu) / (2 - nu) at every overlap (k_n = dfn/ddelta = 2 E* a); the Coulomb cap and the
rescaling on slip are the linear spring's, with k_t(delta) of this step.

Rolling resistance (optional; LAMMPS ``pair granular ... rolling sds``): a spring-slider on the
relative rolling, with history :math:`\\xi_r` (a length) and a cap on the rolling "force":

.. math::  \\dot\\xi_r = v_r = R^* (\\omega_i - \\omega_j), \\quad
           f_r = -k_r \\xi_r - c_r v_r, \\quad |f_r| \\le \\mu_r f_n, \\quad
           M = R^* f_r

with R* = r_i r_j / (r_i + r_j) and c_r = 2 zeta_r sqrt(m_eff k_r). M is the rolling moment on
i (counter-clockwise positive); j receives -M (a couple: no force, angular momentum
conserved). The moment is capped at mu_r R* f_n; on slip the spring is rescaled as the
tangential one, and reset when the contact opens. The pair's rolling velocity is LAMMPS's
(Wang et al. 2015): zero for a pair turning as one rigid body, 2 R* omega for two disks
counter-rotating without slip.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from granjax.dem import scene as _scene
from granjax.dem.scene import LAWS as LAWS  # the normal laws a scene may choose


class ContactLaw(NamedTuple):
    """Per-assembly constants of the contact law (each a scalar array).

    Attributes:
      friction: mu.
      normal_stiffness: kn, force per length.
      tangential_stiffness: kt, force per length.
      normal_damping: zeta_n, dimensionless damping ratio.
      tangential_damping: zeta_t, dimensionless (c_t = 2 zeta_t sqrt(m_eff kt)).
      hertz: the Hertz law's (4/3) E*, force per length^2 (K = hertz sqrt(R*)); unused by
        the linear law (0 there).
      rolling_friction: mu_r, dimensionless: the rolling moment's cap mu_r R* f_n (0: none;
        used only where the rolling part is compiled).
      rolling_stiffness: k_r, force per length (the rolling spring; > 0 where compiled).
      rolling_damping: zeta_r, dimensionless (c_r = 2 zeta_r sqrt(m_eff k_r)).
      mindlin: Mindlin's 8 G*, force per length^2 (k_t = mindlin sqrt(R* delta)); unused by
        the linear tangential spring (0 there).
    """

    friction: jnp.ndarray
    normal_stiffness: jnp.ndarray
    tangential_stiffness: jnp.ndarray
    normal_damping: jnp.ndarray
    tangential_damping: jnp.ndarray
    hertz: jnp.ndarray | float = 0.0
    rolling_friction: jnp.ndarray | float = 0.0
    rolling_stiffness: jnp.ndarray | float = 0.0
    rolling_damping: jnp.ndarray | float = 0.0
    mindlin: jnp.ndarray | float = 0.0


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
      rolling_moment: M, the rolling moment on i (force x length; j receives -M), zero when
        not touching; None without a rolling part.
      rolling_history: the updated rolling spring xi_r (length); None without one.
    """

    force_x: jnp.ndarray
    force_y: jnp.ndarray
    normal_force: jnp.ndarray
    tangential_force: jnp.ndarray
    history: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray
    rolling_moment: jnp.ndarray | None = None
    rolling_history: jnp.ndarray | None = None


class RollingPair(NamedTuple):
    """What the rolling part needs of each pair besides the law: the spins, R* =
    r_i r_j / (r_i + r_j), the dashpot c_r (:func:`rolling_damping`) and the spring xi_r of
    the previous step, each of the pairs' shape."""

    spin_i: jnp.ndarray
    spin_j: jnp.ndarray
    reduced_radius: jnp.ndarray
    damping: jnp.ndarray
    history: jnp.ndarray


# -- a user's own law parts -------------------------------------------------------------------


class PairState(NamedTuple):
    """What a user's law part (:class:`LawPart`) sees of each pair, every array of the pairs'
    shape (one assembly's (C,) slots inside the step; plain scalars when called by hand).

    Attributes:
      overlap: delta = r_i + r_j - |l| (length; <= 0 for pairs not touching: their forces
        are masked to zero after the part returns, whatever it computes there).
      normal_velocity: v_n = dl/dt . n (length per time; < 0 approaching).
      tangential_velocity: v_t, the contact point's sliding velocity along t (length per
        time), as the built-in springs advance by.
      radius_i, radius_j, reduced_radius: r_i, r_j and R* = r_i r_j / (r_i + r_j).
      damping_n, damping_t: the pair's dashpot coefficients of the linear law, 2 zeta
        sqrt(m_eff k) with k = kn and kt (force time per length): a part may use them or not.
      touching: bool, delta > 0 on a valid pair.
    """

    overlap: jnp.ndarray
    normal_velocity: jnp.ndarray
    tangential_velocity: jnp.ndarray
    radius_i: jnp.ndarray
    radius_j: jnp.ndarray
    reduced_radius: jnp.ndarray
    damping_n: jnp.ndarray
    damping_t: jnp.ndarray
    touching: jnp.ndarray


class LawPart(NamedTuple):
    """A normal or tangential law part of a user's own, registered by name
    (:func:`register_law`) and chosen by a scene like a built-in one (``Scene.law`` for a
    normal part, ``Scene.tangential_law`` for a tangential one).

    Attributes:
      name: the name a scene gives (not a built-in one).
      kind: "normal" or "tangential".
      force: for a normal part ``force(pair: PairState, law: ContactLaw) -> f_n``, the normal
        force (>= 0 repulsive; granjax clamps it at 0, as the built-in laws' dashpots are,
        and zeroes it off contact); for a tangential part ``force(pair, f_n, history, law,
        dt) -> (f_t, new_history)``, the force along t and the pair's new history (one
        number per pair, a length for a spring; reset to 0 when the contact opens), with
        f_n this step's normal force (the Coulomb cap mu f_n, ``law.friction``, is the
        part's to apply). JAX code on arrays, elementwise: no Python control flow on
        values, so that the step stays jit-, vmap- and differentiation-compatible.
      peak_stiffness: ``peak_stiffness(scene) -> float``, the part's largest tangent
        stiffness d f / d delta (normal) or d f_t / d xi (tangential) over the overlaps a
        run can reach (up to ``scene.overlap_limit`` of the smaller radius), in kn: the time
        step's stability bound uses it. Required for a normal part; a tangential part
        without one is taken as kt = ``scene.stiffness_ratio`` kn.
    """

    name: str
    kind: str
    force: object
    peak_stiffness: object = None


def register_law(part: LawPart) -> LawPart:
    """Register a user's law part, so that a scene may name it (``Scene(law=part.name)`` or
    ``Scene(tangential_law=part.name)``). Its parameters are the law's per-assembly fields
    it reads (kn, kt, mu, the damping ratios, as ``part.force``'s ``law``) and constants of
    its own (closure constants: compiled into the step).

    Raises:
      ValueError: a built-in or already registered name, another kind than "normal" or
        "tangential", or a normal part without ``peak_stiffness``.
    """
    if part.kind not in ("normal", "tangential"):
        raise ValueError(f"register_law: kind = {part.kind!r} is out of range (allowed: "
                         "'normal' or 'tangential')")
    taken = set(LAWS) | set(_scene.TANGENTIAL_LAWS) | set(_scene.USER_LAWS)
    if not isinstance(part.name, str) or not part.name or part.name in taken:
        raise ValueError(f"register_law: name = {part.name!r} is out of range (allowed: a "
                         f"new name, not one of {sorted(taken)})")
    if part.kind == "normal" and part.peak_stiffness is None:
        raise ValueError("register_law: peak_stiffness = None is out of range for a normal "
                         "part (allowed: a function of the scene giving its largest "
                         "stiffness in kn, for the time step's bound)")
    _scene.USER_LAWS[part.name] = part
    return part


def user_part(name: str, kind: str) -> LawPart | None:
    """The registered :class:`LawPart` of ``name`` and ``kind`` (None for a built-in law)."""
    part = _scene.USER_LAWS.get(name)
    return part if part is not None and part.kind == kind else None


def pair_damping(mass_i, mass_j, law: ContactLaw, hertz_k=None, mindlin_k=None):
    """Dashpot coefficients (c_n, c_t) = 2 zeta sqrt(m_eff k), m_eff = m_i m_j / (m_i + m_j)
    (constant for a pair: the integrator computes them once per neighbor-list build).

    With ``hertz_k`` (the pairs' K = (4/3) E* sqrt(R*), :func:`hertz_stiffness`) c_n is the
    Hertz law's coefficient at unit overlap, 2 zeta_n sqrt(m_eff 3/2 K): the dashpot at overlap
    delta is c_n delta^(1/4). With ``mindlin_k`` (the pairs' 8 G* sqrt(R*),
    :func:`mindlin_stiffness`) c_t is Mindlin's at unit overlap, likewise c_t delta^(1/4) at
    delta."""
    m_eff = mass_i * mass_j / (mass_i + mass_j)
    if hertz_k is None:
        c_n = 2 * law.normal_damping * jnp.sqrt(m_eff * law.normal_stiffness)
    else:
        c_n = 2 * law.normal_damping * jnp.sqrt(m_eff * 1.5 * hertz_k)
    kt = law.tangential_stiffness if mindlin_k is None else mindlin_k
    c_t = 2 * law.tangential_damping * jnp.sqrt(m_eff * kt)
    return c_n, c_t


def mindlin_stiffness(radius_i, radius_j, law: ContactLaw):
    """Mindlin's 8 G* sqrt(R*) of pairs of radii (r_i, r_j): k_t = this times sqrt(delta)."""
    return law.mindlin * jnp.sqrt(radius_i * radius_j / (radius_i + radius_j))


def rolling_damping(mass_i, mass_j, law: ContactLaw):
    """The rolling dashpot c_r = 2 zeta_r sqrt(m_eff k_r) of pairs of masses (m_i, m_j)."""
    m_eff = mass_i * mass_j / (mass_i + mass_j)
    return 2 * law.rolling_damping * jnp.sqrt(m_eff * law.rolling_stiffness)


def reduced_radius(radius_i, radius_j):
    """R* = r_i r_j / (r_i + r_j), elementwise."""
    return radius_i * radius_j / (radius_i + radius_j)


def spring_slider(history, rate, stiffness, damping, cap, dt, divisor=None):
    """(f, xi): a spring with history and its dashpot under a Coulomb-type cap, elementwise:
    the spring advances by ``rate`` dt, f = -k xi - c rate, |f| <= ``cap``; on slip f is the
    cap and the spring is rescaled to reproduce it, xi = -(f + c rate) / k (``divisor``: the
    k to divide by where k may vanish; default ``stiffness``). The tangential springs and the
    rolling part share it."""
    xi_trial = history + rate * dt
    f_trial = -stiffness * xi_trial - damping * rate
    slip = jnp.abs(f_trial) > cap
    f = jnp.where(slip, cap * jnp.sign(f_trial), f_trial)
    k = stiffness if divisor is None else divisor
    return f, jnp.where(slip, -(f + damping * rate) / k, xi_trial)


def rolling_part(fn, touching, rolling: RollingPair, law: ContactLaw, dt):
    """(M, xi_r): the rolling moment on i and the new rolling spring of pairs of normal force
    ``fn`` (>= 0), elementwise (zeros where not ``touching``)."""
    zero = jnp.zeros((), jnp.result_type(fn))
    v_r = rolling.reduced_radius * (rolling.spin_i - rolling.spin_j)
    fr, xi = spring_slider(rolling.history, v_r, law.rolling_stiffness, rolling.damping,
                           law.rolling_friction * fn, dt)
    return (jnp.where(touching, rolling.reduced_radius * fr, zero),
            jnp.where(touching, xi, zero))


def hertz_stiffness(radius_i, radius_j, law: ContactLaw):
    """K = (4/3) E* sqrt(R*) of pairs of radii (r_i, r_j), R* = r_i r_j / (r_i + r_j)."""
    return law.hertz * jnp.sqrt(radius_i * radius_j / (radius_i + radius_j))


def _normal_force(overlap, v_n, law: ContactLaw, c_n, hertz_k, zero):
    """f_n before the touching mask: linear k_n delta - c_n v_n, or Hertz K delta^(3/2) -
    c_n delta^(1/4) v_n, clamped at 0."""
    if hertz_k is None:
        return jnp.maximum(law.normal_stiffness * overlap - c_n * v_n, zero)
    delta = jnp.maximum(overlap, zero)
    root = jnp.sqrt(delta)
    return jnp.maximum(hertz_k * delta * root - c_n * jnp.sqrt(root) * v_n, zero)


def pair_law(branch_x, branch_y, rate_x, rate_y, spin_i, spin_j, radius_i, radius_j, mass_i,
             mass_j, history, valid, law: ContactLaw, dt, damping=None,
             hertz_k=None, rolling: RollingPair | None = None, mindlin_k=None,
             normal_part: LawPart | None = None,
             tangential_part: LawPart | None = None) -> PairLaw:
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
      hertz_k: None for the linear normal law; for the Hertz law the pairs' K
        (:func:`hertz_stiffness`), with ``damping`` of :func:`pair_damping` given it.
      rolling: None (no rolling part), or the pairs' :class:`RollingPair` (the rolling
        resistance of the module docstring, capped by mu_r times this step's f_n).
      mindlin_k: None for the linear tangential spring (kt of ``law``); for Mindlin's the
        pairs' 8 G* sqrt(R*) (:func:`mindlin_stiffness`), with ``damping`` of
        :func:`pair_damping` given it.
      normal_part, tangential_part: a user's :class:`LawPart` in place of the built-in
        normal law or tangential spring (None: the built-in ones).

    Returns:
      :class:`PairLaw`.
    """
    zero, nx, ny, overlap, touching = _geometry(branch_x, branch_y, radius_i, radius_j, valid)
    kt = law.tangential_stiffness
    c_n, c_t = pair_damping(mass_i, mass_j, law, hertz_k) if damping is None else damping

    v_n = rate_x * nx + rate_y * ny
    v_t = (rate_y * nx - rate_x * ny) - (radius_i * spin_i + radius_j * spin_j)

    user = None
    if normal_part is not None or tangential_part is not None:
        user = PairState(overlap, v_n, v_t, radius_i, radius_j,
                         reduced_radius(radius_i, radius_j), c_n, c_t, touching)
    if normal_part is None:
        fn = _normal_force(overlap, v_n, law, c_n, hertz_k, zero)
    else:
        fn = jnp.maximum(normal_part.force(user, law), zero)
    if tangential_part is not None:
        ft, xi = tangential_part.force(user, jnp.where(touching, fn, zero), history, law, dt)
    elif mindlin_k is not None:  # k_t = 8 G* sqrt(R* delta), its dashpot on it
        root = jnp.sqrt(jnp.maximum(overlap, zero))
        kt = mindlin_k * root
        c_t = c_t * jnp.sqrt(root)
    if tangential_part is None:
        # Mindlin's k_t = 0 at delta = 0 (a pair not touching: masked below)
        safe = None if mindlin_k is None else jnp.where(kt > 0, kt, jnp.ones_like(kt))
        ft, xi = spring_slider(history, v_t, kt, c_t, law.friction * fn, dt, safe)

    fn = jnp.where(touching, fn, zero)
    ft = jnp.where(touching, ft, zero)
    xi = jnp.where(touching, xi, zero)
    moment = rolled = None
    if rolling is not None:
        moment, rolled = rolling_part(fn, touching, rolling, law, dt)
    return PairLaw(
        force_x=fn * nx - ft * ny,
        force_y=fn * ny + ft * nx,
        normal_force=fn,
        tangential_force=ft,
        history=xi,
        overlap=overlap,
        touching=touching,
        rolling_moment=moment,
        rolling_history=rolled,
    )


def normal_law(branch_x, branch_y, rate_x, rate_y, radius_i, radius_j, valid, law: ContactLaw,
               damping_n, hertz_k=None, normal_part: LawPart | None = None) -> PairLaw:
    """The normal part of :func:`pair_law` alone (the whole law at mu = 0, where the
    tangential force is zero): elementwise over arrays of pairs, ``damping_n`` = c_n of
    :func:`pair_damping`, ``hertz_k`` and ``normal_part`` as :func:`pair_law`.
    ``tangential_force`` and ``history`` are returned as zeros."""
    zero, nx, ny, overlap, touching = _geometry(branch_x, branch_y, radius_i, radius_j, valid)
    v_n = rate_x * nx + rate_y * ny
    if normal_part is None:
        raw = _normal_force(overlap, v_n, law, damping_n, hertz_k, zero)
    else:
        zeros = jnp.zeros_like(overlap)
        pair = PairState(overlap, v_n, zeros, radius_i, radius_j,
                         reduced_radius(radius_i, radius_j), damping_n, zeros, touching)
        raw = jnp.maximum(normal_part.force(pair, law), zero)
    fn = jnp.where(touching, raw, zero)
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


# -- damping by restitution -------------------------------------------------------------------

#: damping ratios of the tabulated head-on collisions (0 .. 50, finer where e changes fast)
_ZETA_GRID = np.concatenate([np.linspace(0.0, 1.0, 401)[:-1], np.geomspace(1.0, 50.0, 200)])


@functools.lru_cache(maxsize=4)
def _restitution_table(law: str, step: float = 2e-3) -> np.ndarray:
    """(Z,) the coefficient of restitution of a head-on collision at each damping ratio of
    :data:`_ZETA_GRID`, for ``law``: the law's equation of the overlap, made dimensionless
    (m_eff = 1, stiffness 1, impact speed 1; e does not depend on them), integrated by RK4 at
    ``step`` for all ratios at once until the overlap returns to 0. The force is clamped at 0
    as in the law, so e is the exit speed at which the clamped force first vanishes."""
    zeta = _ZETA_GRID
    if law == "linear":
        def accel(y, v):
            return -np.maximum(y + 2 * zeta * v, 0.0)
    else:
        c = 2 * zeta * math.sqrt(1.5)

        def accel(y, v):
            d = np.maximum(y, 0.0)
            return -np.maximum(d * np.sqrt(d) + c * np.sqrt(np.sqrt(d)) * v, 0.0)

    y = np.zeros_like(zeta)
    v = np.ones_like(zeta)
    exit_speed = np.full_like(zeta, np.nan)
    h = step
    for _ in range(int(50 / h)):  # contact durations are ~pi (linear) and ~3.2 (Hertz)
        k1y, k1v = v, accel(y, v)
        k2y, k2v = v + 0.5 * h * k1v, accel(y + 0.5 * h * k1y, v + 0.5 * h * k1v)
        k3y, k3v = v + 0.5 * h * k2v, accel(y + 0.5 * h * k2y, v + 0.5 * h * k2v)
        k4y, k4v = v + h * k3v, accel(y + h * k3y, v + h * k3v)
        y_new = y + h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
        v_new = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        # once the clamped force vanishes (a separating contact) the speed stays constant
        ended = np.isnan(exit_speed) & ((y_new <= 0) | ((v_new < 0) & (accel(y_new, v_new) == 0)))
        exit_speed = np.where(ended, -v_new, exit_speed)
        y, v = y_new, v_new
        if not np.isnan(exit_speed).any():
            break
    return exit_speed


def damping_for_restitution(restitution, law: str = "linear") -> np.ndarray:
    """The normal damping ratio zeta_n that gives the coefficient of restitution e in a
    head-on collision under the normal law ``law`` (with its clamp at f_n = 0), elementwise.

    The same for every pair of a scene: e depends on zeta_n alone in both laws (for the
    linear law the masses and kn scale out; for the Hertz law with its dashpot on the tangent
    stiffness the impact speed does too). Without the clamp the linear law would give the
    textbook zeta = -ln e / sqrt(pi^2 + ln^2 e); the clamp ends the contact when the force
    vanishes, a little before the overlap does, so the e of a given zeta is higher and the
    zeta of a given e larger. Interpolated in a table of collisions integrated once per law
    (:func:`_restitution_table`; its error in e is below 2e-7 for the linear law, where it
    matches the closed form of the clamped oscillator, and below 1e-5 for the Hertz law, the
    change when its step is halved).

    Args:
      restitution: e, each in (0, 1] (1: no damping).
      law: one of :data:`LAWS`.

    Returns:
      zeta_n, same shape as ``restitution`` (float64).

    Raises:
      ValueError: a law not in :data:`LAWS`, or an e outside (0, 1] or below the smallest
        e the table reaches (zeta_n = 50).
    """
    if law not in LAWS:
        raise ValueError(f"damping_for_restitution: law = {law!r} is not one of {LAWS}")
    e = np.asarray(restitution, np.float64)
    table = _restitution_table(law)
    lowest = float(np.nanmin(table))
    bad = ~(np.isfinite(e) & (e > 0) & (e <= 1))
    if bad.any():
        raise ValueError(f"restitution = {e[bad].ravel()[0]} is out of range (allowed: "
                         "0 < e <= 1)")
    if (e < lowest).any():
        raise ValueError(f"restitution = {e[e < lowest].ravel()[0]} is out of range for the "
                         f"{law} law (allowed: {lowest:.4g} <= e <= 1, damping ratios up to "
                         f"{_ZETA_GRID[-1]:g})")
    # e falls monotonically with zeta: interpolate zeta(e) on the reversed table
    return np.interp(e, table[::-1], _ZETA_GRID[::-1])
