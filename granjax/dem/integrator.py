"""Velocity Verlet for translation and rotation in a deforming periodic cell, batched.

State of one assembly (:class:`DEMState`); a batch is the same pytree with a leading assembly
axis. The kernels below act on one assembly. Two ways to advance a batch
(:class:`Simulator`): ``run`` steps one assembly in a ``while_loop`` (its own rebuild
decisions, its own stop at an error; the driver maps it over a device's assemblies, the CPU
layout), and ``step`` lifts the kernels with ``jax.vmap`` (all assemblies together, one
batch-level ``lax.cond`` for the rebuilds, which every assembly adopts; the accelerator
layout, and the tests' and gradients' entry point).

One step, for each assembly (positions fractional s, peculiar velocities v = H ds/dt):

1. half kick: :math:`v \\leftarrow v + \\tfrac{dt}{2} F / m`,
   :math:`\\omega \\leftarrow \\omega + \\tfrac{dt}{2} \\tau / I`, :math:`I = m r^2 / 2`;
2. the cell: :math:`L_{n+1}` (and in a tilted stage the tilt :math:`t_{n+1}`) from the cell
   control (:mod:`granjax.dem.cell`), :math:`\\dot L = (L_{n+1} - L_n) / dt`;
3. drift: :math:`s \\leftarrow s + H_{n+1}^{-1} v\\,dt` (the affine part of the motion is the
   cell's: fractional coordinates are carried with the cell, as LAMMPS's ``remap x``); a
   tilted cell that flips to its equivalent lattice (:math:`t \\to t - k L_x`) maps
   :math:`s_x \\to s_x + k s_y` and rebuilds the lists;
4. rebuild the neighbor list where needed (:func:`granjax.dem.neighbors.needs_rebuild`);
5. contact forces at the new positions with the half-step velocities
   (:mod:`granjax.dem.contact`), the tangential springs advanced by :math:`v_t\\,dt`;
6. half kick with the new forces; stress, overlap and finiteness checks.

An assembly with an error, or a finished compaction (``done``), is frozen: its step is a
no-op, so the state at the failure stays available for the report.

Damping: contact (dashpot) damping only, normal ratio 0.37 and tangential half of it by
default, as the LAMMPS peer (Scene docs). Quasi-static flow is set by the inertial number
I = (increment / dt) d_mean sqrt(rho / p), reported in the history; with the default dt
(0.1 t_c) and the paper's increment I = 9e-4. No global (non-contact) damping by default:
it drags the peculiar velocities of rattlers; ``Scene.shear_drag`` > 0 adds a
mass-proportional one (force -gamma m v on the peculiar velocity, torque -gamma I omega)
for the studies that test it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from granjax._jaxmd import dataclasses, partition, space
from granjax.dem import cell, neighbors
from granjax.dem.contact import (
    LAWS,
    ContactLaw,
    RollingPair,
    hertz_stiffness,
    mindlin_stiffness,
    normal_law,
    pair_damping,
    pair_law,
    reduced_radius,
    rolling_damping,
    unit_normal,
    user_part,
)

# Error bits of DEMState.error.
NONFINITE = 1
OVERLAP = 2
NEIGHBOR_OVERFLOW = 4
CELL_TOO_SMALL = 8
#: Set by :meth:`Simulator.fixed` only: a disk moved far enough that the list, held fixed
#: through a differentiated chunk, may miss a contact (shorten the chunk).
STALE_LIST = 16

ERROR_NAMES = {
    NONFINITE: "non-finite state",
    OVERLAP: "overlap beyond the limit",
    NEIGHBOR_OVERFLOW: "neighbor-list overflow",
    CELL_TOO_SMALL: "cell side below twice the neighbor-list radius (minimum image invalid)",
    STALE_LIST: "neighbor list stale inside a differentiated chunk (a disk moved more than "
                "half the skin; use shorter chunks)",
}


class Params(NamedTuple):
    """Per-assembly constants (a leading assembly axis in a batch).

    Attributes:
      law: :class:`ContactLaw` (mu, kn, kt, damping ratios).
      dt: time step; time_unit: t_c = sqrt(m_min / kn).
      increment: engineering strain per step (biaxial).
      pressure_target: p0, force per length.
      gain, max_rate: servo gain (per t_c per unit relative error) and cap (per step).
      smoothing: servo filter weight per step, dt / (servo time constant).
      radius, mass, inertia: (N,) per disk.
      overlap_limit: the largest allowed overlap / smaller radius.
      affine: 1 to include the cell's affine velocity in the contacts' relative velocity,
        0 to leave it out (as LAMMPS with ``fix deform ... remap x``).
      pressure_tolerance, kinetic_tolerance: compaction stopping test (kinetic energy per
        disk in kn d_small^2).
      length_unit: d_small (for the kinetic tolerance).
      drag: velocity factor per step exp(-gamma dt) of a viscous drag on every disk's
        peculiar velocity (1: none): compaction's ``Scene.compaction_drag``, the shear
        stage's ``Scene.shear_drag`` (0 by default: a factor of exactly 1).
      spin_drag: the same for the spins (frictional kernels; 1: none): nothing else slows a
        spinning rattler, whose energy counts in compaction's rest test.
      free_rate: cap on |dL/L| per step of the isotropic servo while p < p0 / 2 (compaction:
        the sparse mixture is compressed fast until a load-bearing network forms).
      half_period: int, steps between strain reversals of a cyclic stage (0: monotonic).
      servo_axes: (2,) 1 where a side of a simple-shear or strain-path cell is servoed.
      rates: (3,) a strain path's (e_xx, e_yy, g_xy) per step (compression positive).
      final_step: int, the step at which a loading stage freezes the assembly (sets
        ``done``; -1: never), so that each assembly of a batch stops at its own strain.
    """

    law: ContactLaw
    dt: jnp.ndarray
    time_unit: jnp.ndarray
    increment: jnp.ndarray
    pressure_target: jnp.ndarray
    gain: jnp.ndarray
    max_rate: jnp.ndarray
    smoothing: jnp.ndarray
    radius: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray
    overlap_limit: jnp.ndarray
    affine: jnp.ndarray
    pressure_tolerance: jnp.ndarray
    kinetic_tolerance: jnp.ndarray
    length_unit: jnp.ndarray
    drag: jnp.ndarray
    free_rate: jnp.ndarray
    spin_drag: jnp.ndarray
    half_period: jnp.ndarray
    servo_axes: jnp.ndarray
    rates: jnp.ndarray
    final_step: jnp.ndarray


@dataclasses.dataclass
class DEMState:
    """State of one assembly (arrays; a batch adds a leading axis).

    Attributes:
      position: (N, 2) fractional coordinates in [0, 1).
      velocity: (N, 2) peculiar (non-affine) velocity, Cartesian, length per time.
      spin: (N,) angular velocity. force: (N, 2), torque: (N,) at this step.
      box: (2,) Lx, Ly. box_rate: (2,) dL/dt over the last step. box0: (2,) at stage start.
      servo_rate: (2,) the servo state (filtered relative rate per step of each side).
      reference_box: (2,) box at the last neighbor-list build.
      neighbors: jax-md OrderedSparse list, pairs sorted by (i, j).
      history: (C,) tangential springs xi, aligned with ``neighbors.idx``.
      normal_force, tangential_force: (C,) fn, ft of this step (zero off contact).
      stress: (2, 2) contact stress (:meth:`Simulator.run` computes it at its last step
        only; the steps between need only ``pressure``). porosity: 1 - disk area / cell area.
      pressure: p = (s11 + s22) / 2 of this step, computed as sum_c fn |l| / (2 A) (the
        tangential forces do no work on the trace): what the servos and the stopping test
        read.
      kinetic: kinetic energy (translation + rotation).
      max_overlap: largest overlap / smaller radius. contacts: number of pairs with fn > 0.
      step: steps done in this stage. rebuilds: neighbor-list builds so far.
      done: compaction finished (frozen). error: error bits. error_step: step of the first.
      tilt: the cell's tilt t (H = [[Lx, t], [0, Ly]]); tilt0: at the stage start;
      tilt_rate: dt/dt over the last step; flips: whole lattice flips t -> t - Lx (int);
      reference_tilt: t at the last neighbor-list build. All zero in an untilted stage.
      rolling_history: (C,) rolling springs xi_r aligned with ``neighbors.idx`` (None
        without a rolling part: the state holds only what its law uses).
      rolling_moment: (C,) rolling moment M on i of this step (zero off contact; None
        without a rolling part).
    """

    position: jnp.ndarray
    velocity: jnp.ndarray
    spin: jnp.ndarray
    force: jnp.ndarray
    torque: jnp.ndarray
    box: jnp.ndarray
    box_rate: jnp.ndarray
    box0: jnp.ndarray
    servo_rate: jnp.ndarray
    reference_box: jnp.ndarray
    neighbors: partition.NeighborList
    history: jnp.ndarray
    normal_force: jnp.ndarray
    tangential_force: jnp.ndarray
    stress: jnp.ndarray
    porosity: jnp.ndarray
    pressure: jnp.ndarray
    kinetic: jnp.ndarray
    max_overlap: jnp.ndarray
    contacts: jnp.ndarray
    step: jnp.ndarray
    rebuilds: jnp.ndarray
    done: jnp.ndarray
    error: jnp.ndarray
    error_step: jnp.ndarray
    tilt: jnp.ndarray
    tilt0: jnp.ndarray
    tilt_rate: jnp.ndarray
    flips: jnp.ndarray
    reference_tilt: jnp.ndarray
    rolling_history: jnp.ndarray | None = None
    rolling_moment: jnp.ndarray | None = None


def with_rolling(state: DEMState, rolling: bool) -> DEMState:
    """``state`` (one assembly or a batch) with the rolling fields a law with (``rolling``)
    or without a rolling part holds: zeros added where absent (springs at rest), dropped
    where not used."""
    if not rolling:
        return state.set(rolling_history=None, rolling_moment=None)
    if state.rolling_history is not None:
        return state
    zeros = jnp.zeros_like(state.history)
    return state.set(rolling_history=zeros, rolling_moment=zeros)


class Simulator(NamedTuple):
    """``init(position, velocity, spin, box, neighbors, params, tilt=None) -> DEMState`` (one
    assembly; ``tilt`` for a tilted cell control),
    ``step(state, params) -> state`` (a batch, leading assembly axis; frozen assemblies
    kept) and ``run(state, params, n_steps) -> state`` (one assembly, up to ``n_steps``
    steps, stopping after an error or ``done``); for derivatives,
    ``fixed(state, params, n_steps, remat=False) -> state`` (one assembly, exactly
    ``n_steps`` (static) steps with its neighbor list held fixed, a ``lax.scan``:
    reverse-differentiable, each step checkpointed with ``remat``; a step that would need a
    rebuild sets :data:`STALE_LIST`), ``relist(state, params) -> state`` (one assembly's
    list rebuilt, its springs carried over: a map linear in the history) and
    ``evaluate(state, params) -> state`` (one assembly's forces, stress and counts at its
    positions and velocities, the springs not advanced: a state made consistent with other
    positions or parameters)."""

    init: Callable
    step: Callable
    run: Callable
    fixed: Callable | None = None
    relist: Callable | None = None
    evaluate: Callable | None = None


class Geometry(NamedTuple):
    """Contact geometry of every pair of one assembly: (C, 2) branch l, (C, 2) int shifts."""

    branch: jnp.ndarray
    shift: jnp.ndarray


def pair_geometry(position, box, idx) -> Geometry:
    """Branch vectors l = x_j + H k - x_i (minimum image) and image shifts k for (2, C) pairs.

    Built from jax-md's raw primitives (``pairwise_displacement``, ``periodic_displacement``,
    ``raw_transform``) rather than periodic_general's ``displacement_fn``: the latter's
    ``transform`` has a custom JVP that treats fractional tangents as Cartesian (meant for
    ``shift_fn(R, force)``), which makes gradients through fractional positions wrong
    (a 0.4 % error in d(stress)/d(mu) over 3 steps). For the diagonal cell the
    minimum image is the same.
    """
    i, j = idx[0], idx[1]
    si = jnp.take(position, i, axis=0, mode="clip")
    sj = jnp.take(position, j, axis=0, mode="clip")
    h = neighbors.box_matrix(box)

    def one(a, b):
        return space.periodic_displacement(1.0, space.pairwise_displacement(a, b))

    wrapped = jax.vmap(one)(sj, si)
    branch = jax.vmap(lambda d: space.raw_transform(h, d))(wrapped)
    shift = jnp.round(wrapped - (sj - si)).astype(jnp.int32)
    return Geometry(branch, shift)


class PairCache(NamedTuple):
    """What the contact law needs of each pair slot that changes only with the list: the
    radii, the dashpot coefficients, 1 / (smaller radius) and the slot's validity, each (C,).
    Derived data, never stored: :func:`Simulator.run` computes it after every build; the
    batched step every step."""

    radius_i: jnp.ndarray
    radius_j: jnp.ndarray
    damping_n: jnp.ndarray
    damping_t: jnp.ndarray
    inv_small: jnp.ndarray
    valid: jnp.ndarray
    hertz_k: jnp.ndarray | None = None
    reduced_radius: jnp.ndarray | None = None
    damping_r: jnp.ndarray | None = None
    mindlin_k: jnp.ndarray | None = None


def pair_cache(idx, params: Params, hertz: bool = False, rolling: bool = False,
               mindlin: bool = False) -> PairCache:
    """:class:`PairCache` of a (2, C) pair list of one assembly (``hertz``, static: with the
    Hertz law's K = (4/3) E* sqrt(R*) of each slot, and its dashpot at unit overlap;
    ``rolling``, static: with each slot's R* and rolling dashpot c_r; ``mindlin``, static:
    with Mindlin's 8 G* sqrt(R*) and its dashpot at unit overlap)."""
    n = params.radius.shape[0]
    i, j = idx[0], idx[1]
    take = lambda x, k: jnp.take(x, k, axis=0, mode="clip")  # noqa: E731
    radius_i, radius_j = take(params.radius, i), take(params.radius, j)
    k = hertz_stiffness(radius_i, radius_j, params.law) if hertz else None
    mass_i, mass_j = take(params.mass, i), take(params.mass, j)
    k_t = mindlin_stiffness(radius_i, radius_j, params.law) if mindlin else None
    c_n, c_t = pair_damping(mass_i, mass_j, params.law, k, k_t)
    r_star = c_r = None
    if rolling:
        r_star = reduced_radius(radius_i, radius_j)
        c_r = rolling_damping(mass_i, mass_j, params.law)
    return PairCache(radius_i, radius_j, c_n, c_t, 1 / jnp.minimum(radius_i, radius_j),
                     (i < n) & (j < n), k, r_star, c_r, k_t)


def _forces(state: DEMState, params: Params, dt, cache: PairCache | None = None,
            frictionless: bool = False, full_stress: bool = True, tilted: bool = False,
            hertz: bool = False, rolling: bool = False, mindlin: bool = False,
            contact_point: bool = False, parts=(None, None)):
    """Contact forces of one assembly at its (predicted) positions and half-step velocities;
    the springs advance by v_t dt (dt = 0: evaluate without advancing).

    Written component by component over the (C,) pair slots (:func:`pair_law`): the branch
    vector is the minimum image of pair_geometry (jax-md's ``periodic_displacement`` on the
    fractional difference, times the diagonal cell), so its derivatives are exact as there.

    ``frictionless`` (static): the normal law alone (no tangential force, spring or torque:
    the law at mu = 0, where they are zero), for stages run without friction.
    ``full_stress`` (static): False leaves the (2, 2) stress out (None; one reduction over
    the pairs instead of four, for the steps where only p is read).
    ``tilted`` (static): the cell's tilt enters the branch vectors and the affine velocity.
    ``hertz`` (static): the Hertz normal law (else the linear one).
    ``mindlin`` (static): Mindlin's tangential law (else the linear spring).
    ``contact_point`` (static): the tangential force's torque about each centre with the
    lever arm to the contact point, r - delta / 2 (LAMMPS ``pair granular``), not r.
    ``parts`` (static): a user's normal and tangential :class:`~granjax.dem.contact.LawPart`
    (None: the built-in ones).
    ``rolling`` (static): with the rolling part (its springs advance too; its moments
    add to the torques, +M on i and -M on j).

    Returns:
      (PairLaw of the (C,) slots, (N, 2) force, (N,) torque, (2, 2) stress or None, pressure
      p, max overlap / smaller radius).
    """
    n = state.position.shape[0]
    idx = state.neighbors.idx
    i, j = idx[0], idx[1]
    if cache is None:
        cache = pair_cache(idx, params, hertz, rolling, mindlin)
    take = lambda x, k: jnp.take(x, k, axis=0, mode="clip")  # noqa: E731
    vel, box = state.velocity, state.box
    bx, by = _branches(state.position, box, i, j, state.tilt if tilted else None)
    # velocity gradient diag(dL/dt / L); affine = 0 drops it (the LAMMPS peer's contacts)
    gradient = params.affine * state.box_rate / box
    rate_x = take(vel[:, 0], j) - take(vel[:, 0], i) + bx * gradient[0]
    rate_y = take(vel[:, 1], j) - take(vel[:, 1], i) + by * gradient[1]
    if tilted:  # L = dH/dt H^-1: its xy entry (dt/dt - t dLx/dt / Lx) / Ly
        rate_x = rate_x + by * params.affine * (
            state.tilt_rate - state.tilt * state.box_rate[0] / box[0]) / box[1]
    radius_i, radius_j = cache.radius_i, cache.radius_j
    if frictionless:
        res = normal_law(bx, by, rate_x, rate_y, radius_i, radius_j, cache.valid, params.law,
                         cache.damping_n, cache.hertz_k, normal_part=parts[0])
    else:
        spin_i, spin_j = take(state.spin, i), take(state.spin, j)
        roll = None
        if rolling:
            roll = RollingPair(spin_i, spin_j, cache.reduced_radius, cache.damping_r,
                               state.rolling_history)
        res = pair_law(bx, by, rate_x, rate_y, spin_i, spin_j,
                       radius_i, radius_j, None, None, state.history, cache.valid, params.law,
                       dt, damping=(cache.damping_n, cache.damping_t), hertz_k=cache.hertz_k,
                       rolling=roll, mindlin_k=cache.mindlin_k, normal_part=parts[0],
                       tangential_part=parts[1])
    # The rows (fx, fy, ft) of the pairs, built once, scattered to their j ends and to their
    # i ends in two buffers: the force on j is +f, on i -f; the torque on either end is
    # -r ft with that disk's radius, applied after the sum. Pairs in canonical (i, j) order,
    # padding to slot n: each particle's sums add its contacts in the same order whatever
    # non-touching pairs the list holds (they add exact zeros). (One row array and two
    # buffers cost less than a negated copy of the rows, measured.)
    # With a rolling part a column M: +M on i, -M on j; with the contact-point lever arm a
    # column delta ft / 2, added at both ends (-(r - delta / 2) ft = -r ft + delta ft / 2).
    fx, fy, ft = res.force_x, res.force_y, res.tangential_force
    columns = [fx, fy] if frictionless else [fx, fy, ft]
    if rolling:
        columns.append(res.rolling_moment)
    if contact_point and not frictionless:
        columns.append(0.5 * res.overlap * ft)
    rows = jnp.stack(columns, axis=-1)
    empty = jnp.zeros((n + 1, rows.shape[1]), fx.dtype)
    on_j = empty.at[j].add(rows, mode="promise_in_bounds")[:n]
    on_i = empty.at[i].add(rows, mode="promise_in_bounds")[:n]
    force = on_j[:, :2] - on_i[:, :2]
    torque = state.torque if frictionless else -params.radius * (on_j[:, 2] + on_i[:, 2])
    if rolling:
        torque = torque + (on_i[:, 3] - on_j[:, 3])
    if contact_point and not frictionless:
        torque = torque + (on_i[:, -1] + on_j[:, -1])
    area = box[0] * box[1]
    stress = _moment(fx, fy, bx, by) / area if full_stress else None
    # p = tr(sigma) / 2 = sum_c fn |l| / (2 A): f . l = fn |l| since t is normal to l
    # (|l| = r_i + r_j - overlap; zeros off contact)
    pressure = jnp.sum(res.normal_force * (radius_i + radius_j - res.overlap)) / (2 * area)
    ratio = jnp.where(res.touching, res.overlap * cache.inv_small, jnp.zeros_like(fx))
    return res, force, torque, stress, pressure, jnp.max(ratio)


@jax.custom_jvp
def _per_mass(f, m):
    """(N, 2) f / (N,) m per disk: ``f / m[:, None]``, with a tangent rule whose transpose
    adds the two columns of the mass's cotangent where the broadcast's own transpose reduces
    over an axis of 2 (a slow library reduction on XLA's CPU, results/sensitivity/README.md);
    the values are the broadcast's, bit for bit."""
    return f / m[:, None]


@_per_mass.defjvp
def _per_mass_jvp(primals, tangents):
    f, m = primals
    df, dm = tangents
    q = f / m[:, None]
    return q, (df - q * jnp.stack([dm, dm], axis=-1)) / jnp.stack([m, m], axis=-1)


def _moment(fx, fy, bx, by):
    """sum_c f (x) l over the pair slots, (2, 2) (zeros off contact add nothing; the four
    components in one reduction)."""
    return jnp.sum(jnp.stack([fx * bx, fx * by, fy * bx, fy * by]), axis=1).reshape(2, 2)


def _branches(position, box, i, j, tilt=None):
    """Components (bx, by) of the branch vectors l of the (C,) pairs (i, j): the minimum
    image (jax-md's ``periodic_displacement`` on the fractional difference) times the cell
    (diagonal, or with the tilt t: l = (Lx wx + t wy, Ly wy))."""
    take = lambda x, k: jnp.take(x, k, axis=0, mode="clip")  # noqa: E731
    wx = space.periodic_displacement(1.0, take(position[:, 0], j) - take(position[:, 0], i))
    wy = space.periodic_displacement(1.0, take(position[:, 1], j) - take(position[:, 1], i))
    if tilt is None:
        return wx * box[0], wy * box[1]
    return wx * box[0] + wy * tilt, wy * box[1]


def contact_stress(state: DEMState, tilted: bool = False) -> jnp.ndarray:
    """The (2, 2) contact stress sum_c f (x) l / A of one assembly from its stored pair forces
    (``normal_force``, ``tangential_force``) at its positions: the stress of the step that
    computed them (what :meth:`Simulator.run` sets at its last step); ``tilted`` (static):
    with the cell's tilt."""
    idx, box = state.neighbors.idx, state.box
    bx, by = _branches(state.position, box, idx[0], idx[1], state.tilt if tilted else None)
    _, nx, ny, _ = unit_normal(bx, by)
    fn, ft = state.normal_force, state.tangential_force
    return _moment(fn * nx - ft * ny, fn * ny + ft * nx, bx, by) / (box[0] * box[1])


def _counts(state: DEMState, params: Params) -> DEMState:
    """Porosity and contact count of a state (functions of its box and normal forces)."""
    return state.set(porosity=cell.porosity(state.box, params.radius),
                     contacts=jnp.sum(state.normal_force > 0).astype(jnp.int32))


def _finite(state: DEMState):
    """Finite state, from small reductions: the kinetic energy covers every velocity and
    spin (and so every force and torque, which it has just been kicked by), the pressure
    every touching pair's normal force, the positions' sum (fractional, bounded) every
    position, and the box itself."""
    return (jnp.isfinite(state.kinetic) & jnp.isfinite(state.pressure)
            & jnp.isfinite(jnp.sum(state.position)) & jnp.all(jnp.isfinite(state.box)))


def make_simulator(scene_cutoff: float, skin: float, control: str, *,
                   force_rebuild: bool = False, compaction: bool = False,
                   frictionless: bool = False, neighbor_fns=None,
                   law: str = "linear", rolling: bool = False,
                   tangential: str = "linear", contact_point: bool = False) -> Simulator:
    """Build the (init, step) pair.

    Args:
      scene_cutoff: largest contact distance (sum of the two largest radii).
      skin: neighbor-list skin; the list radius is ``scene_cutoff + skin``.
      control: cell control, one of :data:`granjax.dem.cell.CELL_CONTROLS`.
      force_rebuild: rebuild every list every step (tests).
      compaction: stop (freeze) each assembly when |p/p0 - 1| and the kinetic energy per
        disk fall below the tolerances of its params; apply its params' ``drag``,
        ``spin_drag`` (with friction) and ``free_rate``.
      frictionless: the normal law alone, no rotation (every assembly at mu = 0: spins,
        torques and tangential springs stay zero).
      neighbor_fns: the jax-md object of the neighbor lists (default: the shared one of
        :func:`granjax.dem.neighbors.fns_for`; pass the one the lists were allocated with).
      law: the normal law, one of :data:`granjax.dem.contact.LAWS` (only its arithmetic is
        compiled).
      rolling: with the rolling-resistance part (its springs in the state's
        ``rolling_history``, its moments in ``rolling_moment``); without it neither is
        compiled nor held. Not with ``frictionless``.
      tangential: the tangential law, "linear" or "mindlin" (with ``law="hertz"``;
        :data:`granjax.dem.scene.TANGENTIAL_LAWS`).
      contact_point: the tangential torque's lever arm r - delta / 2 (LAMMPS ``pair
        granular``; :attr:`granjax.dem.Scene.contact_point_torque`), else r.

    Returns:
      :class:`Simulator`.
    """
    if control not in cell.CELL_CONTROLS:
        raise ValueError(f"control={control!r} is not one of {cell.CELL_CONTROLS}")
    parts = (user_part(law, "normal"), user_part(tangential, "tangential"))
    if law not in LAWS and parts[0] is None:
        raise ValueError(f"law={law!r} is not one of {LAWS} or a registered normal part")
    if parts[1] is None and (tangential not in ("linear", "mindlin")
                             or (tangential == "mindlin" and law != "hertz")):
        raise ValueError(f"make_simulator: tangential={tangential!r} is out of range "
                         "(allowed: 'linear', 'mindlin' with law='hertz', or a registered "
                         "tangential part)")
    mindlin = tangential == "mindlin"
    if rolling and frictionless:
        raise ValueError("make_simulator: rolling=True with frictionless=True (allowed: a "
                         "rolling part only where the disks turn)")
    tilted = control in cell.TILTED_CONTROLS
    hertz = law == "hertz"
    # the strain path's servo reads sigma_xx and sigma_yy every step
    axial = control == "path"
    list_radius = scene_cutoff + skin
    if neighbor_fns is None:
        neighbor_fns = neighbors.fns_for(float(list_radius))[1]

    def init(position, velocity, spin, box, nbrs, params: Params, tilt=None) -> DEMState:
        dtype = position.dtype
        c = nbrs.idx.shape[-1]
        zero = jnp.zeros((), dtype)
        if tilt is not None and not tilted:
            raise ValueError(f"init: a tilt for the untilted cell control {control!r}")
        t = zero if tilt is None else jnp.asarray(tilt, dtype)
        state = DEMState(
            position=neighbors.wrap(position), velocity=velocity, spin=spin,
            force=jnp.zeros_like(position), torque=jnp.zeros_like(spin),
            box=box, box_rate=jnp.zeros_like(box), box0=box, servo_rate=jnp.zeros_like(box),
            reference_box=box,
            neighbors=nbrs, history=jnp.zeros((c,), dtype),
            normal_force=jnp.zeros((c,), dtype), tangential_force=jnp.zeros((c,), dtype),
            stress=jnp.zeros((2, 2), dtype), porosity=zero, pressure=zero, kinetic=zero,
            max_overlap=zero,
            contacts=jnp.zeros((), jnp.int32), step=jnp.zeros((), jnp.int32),
            rebuilds=jnp.zeros((), jnp.int32), done=jnp.zeros((), bool),
            error=jnp.zeros((), jnp.int32), error_step=jnp.full((), -1, jnp.int32),
            tilt=t, tilt0=t, tilt_rate=zero, flips=jnp.zeros((), jnp.int32),
            reference_tilt=t,
        )
        state = with_rolling(state, rolling)
        return _correct(state, params, advance=False)

    def _predict(state: DEMState, params: Params):
        dt = params.dt
        velocity = state.velocity + _per_mass(0.5 * dt * state.force, params.mass)
        spin = state.spin if frictionless else (
            state.spin + 0.5 * dt * state.torque / params.inertia)
        max_rate = params.max_rate
        if compaction:
            sparse = state.pressure < 0.5 * params.pressure_target
            max_rate = jnp.where(sparse, jnp.maximum(params.free_rate, max_rate), max_rate)
        if not tilted:
            box, servo_rate = cell.next_box(
                control, state.box, state.box0, state.step, state.pressure, state.servo_rate,
                params.pressure_target, params.gain, max_rate, params.smoothing,
                params.increment, dt, params.time_unit, params.half_period)
            position = neighbors.wrap(state.position + velocity * dt / box)
            new = state.set(position=position, velocity=velocity, spin=spin, box=box,
                            box_rate=(box - state.box) / dt, servo_rate=servo_rate)
            need = force_rebuild | neighbors.needs_rebuild(
                position, box, state.neighbors.reference_position, state.reference_box,
                scene_cutoff, skin)
            return new, need
        box, tilt, flips, servo_rate = cell.next_tilted(
            control, state.box, state.tilt, state.box0, state.tilt0, state.flips, state.step,
            state.pressure, state.stress, state.servo_rate, params.pressure_target,
            params.gain, max_rate, params.smoothing, params.increment, dt, params.time_unit,
            params.half_period, params.servo_axes, params.rates)
        # drift s <- s + H^-1 v dt with the new cell, then the flip's s_x <- s_x + k s_y
        sy = state.position[:, 1] + velocity[:, 1] * dt / box[1]
        sx = state.position[:, 0] + (velocity[:, 0] - tilt * velocity[:, 1] / box[1]) * dt / box[0]
        flipped = flips - state.flips
        sx = sx + flipped.astype(sx.dtype) * sy
        position = neighbors.wrap(jnp.stack([sx, sy], axis=-1))
        new = state.set(position=position, velocity=velocity, spin=spin, box=box,
                        box_rate=(box - state.box) / dt, servo_rate=servo_rate, tilt=tilt,
                        tilt_rate=(tilt + flipped.astype(tilt.dtype) * box[0] - state.tilt) / dt,
                        flips=flips)
        need = force_rebuild | (flipped != 0) | neighbors.needs_rebuild(
            position, box, state.neighbors.reference_position, state.reference_box,
            scene_cutoff, skin, tilt, state.reference_tilt)
        return new, need

    def _correct(state: DEMState, params: Params, advance: bool = True,
                 cache: PairCache | None = None, lean: bool = False) -> DEMState:
        # lean: leave the stress, porosity and the contact count alone (run() sets them once
        # at its end)
        dt = params.dt
        res, force, torque, stress, pressure, max_overlap = _forces(
            state, params, dt if advance else jnp.zeros_like(dt), cache, frictionless,
            full_stress=axial or not lean, tilted=tilted, hertz=hertz, rolling=rolling,
            mindlin=mindlin, contact_point=contact_point, parts=parts)
        if advance:
            velocity = state.velocity + _per_mass(0.5 * dt * force, params.mass)
            # the viscous drag (compaction's, or the shear stage's Scene.shear_drag): a
            # factor of exactly 1 without one, so the arithmetic is unchanged bit for bit
            velocity = velocity * params.drag
            spin = state.spin if frictionless else (
                state.spin + 0.5 * dt * torque / params.inertia)
            if not frictionless:
                spin = spin * params.spin_drag
            step = state.step + 1
        else:
            velocity, spin, step = state.velocity, state.spin, state.step
        energy = params.mass * (velocity[:, 0] ** 2 + velocity[:, 1] ** 2)
        if not frictionless:
            energy = energy + params.inertia * spin**2
        kinetic = 0.5 * jnp.sum(energy)
        history = state.history if frictionless else res.history
        if rolling:
            state = state.set(rolling_history=res.rolling_history,
                              rolling_moment=res.rolling_moment)
        new = state.set(
            velocity=velocity, spin=spin, force=force, torque=torque, history=history,
            normal_force=res.normal_force, tangential_force=res.tangential_force,
            stress=state.stress if lean and not axial else stress, pressure=pressure,
            kinetic=kinetic,
            max_overlap=max_overlap, step=step)
        if not lean:
            new = _counts(new, params)
        err = jnp.where(_finite(new), 0, NONFINITE)
        err = err | jnp.where(max_overlap > params.overlap_limit, OVERLAP, 0)
        code = new.neighbors.error.code.astype(jnp.int32) & neighbors.OVERFLOW_BITS
        err = err | jnp.where(code != 0, NEIGHBOR_OVERFLOW, 0)
        if tilted:  # the nearest image needs Lx / (1 + |t| / Ly) > 2 R as well
            small = jnp.minimum(new.box[0] / (1 + jnp.abs(new.tilt) / new.box[1]), new.box[1])
        else:
            small = jnp.min(new.box)
        err = err | jnp.where(small < 2 * list_radius, CELL_TOO_SMALL, 0)
        err = err.astype(jnp.int32)
        first = (state.error == 0) & (err != 0)
        new = new.set(error=state.error | err,
                      error_step=jnp.where(first, step, state.error_step))
        if compaction:
            p = pressure
            n = state.position.shape[0]
            ke_unit = params.law.normal_stiffness * params.length_unit**2
            converged = (jnp.abs(p / params.pressure_target - 1) < params.pressure_tolerance) & (
                kinetic / n < params.kinetic_tolerance * ke_unit)
            new = new.set(done=state.done | (converged & advance))
        else:  # a loading stage: each assembly stops at its own final step
            new = new.set(done=state.done | ((params.final_step >= 0)
                                             & (step >= params.final_step)))
        return new

    def _rebuild_fields(nb, position, box, radius, tilt):
        """Rebuild one assembly's list and carry its springs over; ``nb`` = (neighbors,
        history, reference_box, rebuilds, reference_tilt, rolling_history), the only fields
        a rebuild changes."""
        nbrs, history, _, rebuilds, _, rolled = nb
        n = position.shape[0]
        new = neighbors.rebuild(neighbor_fns, nbrs, position, box, n, radius=radius,
                                skin=skin, tilt=tilt if tilted else None)
        if rolling:
            rolled = neighbors.carry_history(nbrs.idx, rolled, new.idx, n)
        return (new, neighbors.carry_history(nbrs.idx, history, new.idx, n), box,
                rebuilds + 1, tilt, rolled)

    def _fields(state):
        return (state.neighbors, state.history, state.reference_box, state.rebuilds,
                state.reference_tilt, state.rolling_history)

    def _with_fields(state, nb):
        nbrs, history, reference_box, rebuilds, reference_tilt, rolled = nb
        return state.set(neighbors=nbrs, history=history, reference_box=reference_box,
                         rebuilds=rebuilds, reference_tilt=reference_tilt,
                         rolling_history=rolled)

    def run(state: DEMState, params: Params, n_steps) -> DEMState:
        """Up to ``n_steps`` steps of one assembly, stopping after the step that sets an
        error bit or ``done`` (that state is kept: the freeze of :func:`step`). The pair
        constants (:class:`PairCache`) are computed at the start and after each rebuild
        only; the stress, porosity and the contact count once at the end (the same values)."""

        def going(c):
            k, s, _ = c
            return (k < n_steps) & (s.error == 0) & ~s.done

        def body(c):
            k, s, cache = c
            pred, need = _predict(s, params)

            def rebuilt(c):
                nb = _rebuild_fields(c[0], pred.position, pred.box, params.radius, pred.tilt)
                return nb, pair_cache(nb[0].idx, params, hertz, rolling, mindlin)

            nb, cache = lax.cond(need, rebuilt, lambda c: c, (_fields(pred), cache))
            return k + 1, _correct(_with_fields(pred, nb), params, cache=cache, lean=True), cache

        start = (jnp.zeros((), jnp.int32), state,
                 pair_cache(state.neighbors.idx, params, hertz, rolling, mindlin))
        k, end, _ = lax.while_loop(going, body, start)
        # an assembly frozen from the start keeps its stress exactly
        stress = jnp.where(k > 0, contact_stress(end, tilted), end.stress)
        return _counts(end.set(stress=stress), params)

    def step(state: DEMState, params: Params) -> DEMState:
        active = (state.error == 0) & ~state.done

        def advance(s):
            pred, need = jax.vmap(_predict)(s, params)
            need = need & active
            nb = _fields(pred)
            # one batch-level cond: where any list needs it, every list is rebuilt and every
            # assembly adopts its new one (the work is done for all of them anyway; a list
            # may always be rebuilt early, and the canonical order keeps the dynamics)
            nb = lax.cond(
                jnp.any(need),
                lambda c: jax.vmap(_rebuild_fields)(c, pred.position, pred.box,
                                                    params.radius, pred.tilt),
                lambda c: c, nb)
            return jax.vmap(_correct)(_with_fields(pred, nb), params)

        # the per-assembly freeze only when some assembly is frozen: selecting between the
        # new and the old state costs as much as a third of a step
        return lax.cond(jnp.all(active), advance,
                        lambda s: _tree_where_batch(active, advance(s), s), state)

    def fixed(state: DEMState, params: Params, n_steps: int,
              remat: bool = False) -> DEMState:
        """Exactly ``n_steps`` (a Python int) steps of one assembly with its list held fixed:
        the arithmetic of :func:`run`'s steps between rebuilds (the pair constants once, the
        stress, porosity and contact count at the end); a step whose list would need a
        rebuild sets :data:`STALE_LIST` (its forces are still exact if no pair outside the
        list touches; the run is to be refused). No freeze: the caller raises on errors.

        ``remat`` (static): each step under ``jax.checkpoint``, so that a reverse pass keeps
        only the state entering each step and recomputes the step's pair arithmetic from
        it (the same values; faster than keeping the intermediates of every step, whose
        stacking and copying cost more than the recomputation)."""
        cache = pair_cache(state.neighbors.idx, params, hertz, rolling, mindlin)

        def body(s, _):
            pred, need = _predict(s, params)
            new = _correct(pred, params, cache=cache, lean=True)
            first = (new.error == 0) & need
            new = new.set(error=new.error | jnp.where(need, STALE_LIST, 0).astype(jnp.int32),
                          error_step=jnp.where(first, new.step, new.error_step))
            return new, None

        if remat:
            body = jax.checkpoint(body)
        end, _ = lax.scan(body, state, None, length=int(n_steps))
        return _counts(end.set(stress=contact_stress(end, tilted)), params)

    def relist(state: DEMState, params: Params) -> DEMState:
        """One assembly's list rebuilt at its present positions (springs carried over)."""
        nb = _rebuild_fields(_fields(state), state.position, state.box, params.radius,
                             state.tilt)
        return _with_fields(state, nb)

    def evaluate(state: DEMState, params: Params) -> DEMState:
        return _correct(state, params, advance=False)

    return Simulator(init, step, run, fixed, relist, evaluate)


def _tree_where_batch(pred, new, old):
    """Select per assembly (pred (B,)) between two batched pytrees."""

    def sel(a, b):
        p = pred.reshape(pred.shape + (1,) * (a.ndim - 1))
        return jnp.where(p, a, b)

    return jax.tree_util.tree_map(sel, new, old)
