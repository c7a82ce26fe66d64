"""LAMMPS interop for the DEM engine: a LAMMPS packing as a granjax batch, and the peer's law.

The files (dumps, ``dump local``, data files, :class:`~granjax.lammps.LammpsState` in granjax's
particle order) are read and written by :mod:`granjax.lammps`; this module holds the parts that
need the engine: :func:`scene_for`, :func:`matched_damping`, :func:`assemblies_from_lammps` and
:func:`pair_local_forces`; for the Hertz law :func:`tsuji_alpha` and
:func:`tsuji_damping_ratio` (``pair_style granular ... damping tsuji``).

The LAMMPS peer (``shared/peers/lammps``) runs the same scene with ``pair_style
gran/hooke/history`` in units ``lj``, ``dimension 2``, ``atom_style sphere``, ``fix nve/sphere
disc`` (disk inertia m r^2 / 2, as granjax) and ``set type * density/disc`` (m = rho pi r^2, as
granjax). Three things differ in how the two codes are parameterised; this module converts:

- **Particle order.** LAMMPS ids are interleaved by type; granjax keeps the small disks first,
  then the large (:meth:`granjax.dem.Scene.radii`). :func:`granjax.lammps.read_state` sorts
  the disks by diameter (stable in the id) and returns the ids, so per-disk arrays can be
  mapped back.
- **Coordinates.** LAMMPS stores Cartesian x in [lo, hi); granjax stores fractional
  s = (x - lo) / L in the diagonal cell (L = hi - lo) and peculiar velocities (``fix deform
  ... remap x`` also leaves the velocities peculiar).
- **Damping.** gran/hooke/history damps with ``m_eff gamma_n v_n`` (one gamma_n for every
  pair); granjax with ``2 zeta_n sqrt(m_eff kn) v_n`` (one damping ratio for every pair,
  :mod:`granjax.dem.contact`). One gamma cannot reproduce one ratio for the three species
  pairs, so :func:`matched_damping` gives the gamma of each type pair,
  gamma_n = 2 zeta_n sqrt(kn / m_eff), gamma_t = 2 zeta_t sqrt(kt / m_eff), for a ``pair_style
  hybrid`` with one gran/hooke/history per type pair (``tests/data/lammps_xcheck/xcheck.in``).

Tangential history: a LAMMPS data file or dump does not carry the springs (only a binary
restart does), so :func:`assemblies_from_lammps` starts every contact with zero spring, and
LAMMPS read from a data file does the same. After the peer's frictionless compaction that is
the right state once the disks are at rest: with mu = 0 the stored spring is rescaled every
step to -c_t v_t / kt, the image of the tangential dashpot (about 1e-6 for the velocities of
1e-5 left at the end of compaction, 1 % of the overlap), not a loaded spring, and it vanishes
with the velocities (the cross-check sets them to zero).

Two differences of the laws remain (measured in ``experiments/dem_crosscheck.py``,
results/dem_crosscheck/README.md):

- gran/hooke/history keeps the spring as a vector and projects it onto the new tangent plane
  every step (its length shrinks by cos dtheta, dtheta the contact's rotation in the step);
  granjax's signed spring along t turns with the contact. Second order in dtheta per step:
  1e-7 p0 after 2,000 steps at a strain increment of 1e-5, round-off level at 1e-6.
- LAMMPS's run setup evaluates forces without advancing the springs; a contact with a zero
  spring whose tangential damping force alone exceeds mu fn gets a zero tangential force there,
  where granjax caps it (and stores the spring of the cap). Start a cross-check at rest.

What LAMMPS's ``compute pair/local`` reports (:func:`pair_local_forces`): it does not return the
forces of the step. It calls the pair style's ``single()`` at output time, after the fixes'
``end_of_step`` -- so with the positions already remapped into the next step's box by ``fix
deform`` and with the end-of-step velocities -- and with the stored spring vector as it is
(no increment, no projection), capped at mu |fn|. :func:`pair_local_forces` evaluates the same
quantities on a granjax state, so that the two codes can be compared contact by contact.
"""

from __future__ import annotations

import math

import numpy as np

from granjax import io
from granjax.dem.scene import Scene

# the LAMMPS formats these functions take and give (granjax.lammps owns them; imported here by
# the names the engine-side callers used)
from granjax.lammps import MAX_SIZE_TYPES as MAX_SIZE_TYPES
from granjax.lammps import PEER_PAIR_COLUMNS as PEER_PAIR_COLUMNS
from granjax.lammps import LammpsState as LammpsState
from granjax.lammps import PairLocal as PairLocal
from granjax.lammps import read_pair_local as read_pair_local
from granjax.lammps import read_state as read_state
from granjax.lammps import read_states as read_states


def scene_for(state: LammpsState, base: Scene | None = None) -> Scene:
    """``base`` (default: the paper's Scene) with the disks of ``state``.

    One or two sizes give the bidisperse form (``n_small`` disks of ``d_small``, the rest of
    ``d_large``); more sizes, or a ``base`` of the size distribution form, give a discrete
    size distribution of every distinct diameter of ``state`` in its number fraction
    (``Scene(diameters=..., fractions=..., disks=N)``). Either way the scene's
    :meth:`~granjax.dem.Scene.radii` are ``state.radius``, bit for bit (what
    :func:`assemblies_from_lammps` asks): a state of a continuous distribution (many
    distinct radii) becomes the discrete distribution of its own sample, not a continuous
    scene, whose samples are drawn anew per seed.

    Raises:
      ValueError: a state without radii.
    """
    base = Scene() if base is None else base
    if state.radius is None:
        raise ValueError("scene_for: the state has no radii (a dump without a 'radius' or "
                         "'diameter' column)")
    from granjax.dem.assemblies import scene_for_radii

    return scene_for_radii(state.radius, base)


def _scene_sizes(scene: Scene) -> np.ndarray:
    """(k,) the scene's distinct diameters, ascending (type k + 1 is the k-th)."""
    if not scene.polydisperse:
        return np.array([scene.d_small, scene.d_large])
    if scene.size_distribution != "discrete":
        raise ValueError(f"matched_damping: scene.size_distribution = "
                         f"{scene.size_distribution!r} is out of range (allowed: 'discrete' "
                         "or the bidisperse form: one gamma per type pair matches the damping "
                         "ratio of a few sizes, not of a continuous distribution)")
    return np.sort(np.asarray(scene.diameters, np.float64))


def matched_damping(scene: Scene) -> dict[tuple[int, int], tuple[float, float]]:
    """gran/hooke/history's (gamma_n, gamma_t) per type pair that reproduce granjax's damping.

    .. math::  \\gamma_n = 2 \\zeta_n \\sqrt{k_n / m_{eff}}, \\quad
               \\gamma_t = 2 \\zeta_t \\sqrt{k_t / m_{eff}}, \\quad \\zeta_t = \\zeta_n\\,
               \\mathrm{tangential\\_damping}

    Returns:
      {(a, b): (gn, gt)} for every type pair a <= b; type k is the k-th smallest diameter
      (the bidisperse form: 1 = small, 2 = large disks; a discrete distribution: its sizes).

    Raises:
      ValueError: a continuous distribution, or a discrete one of more than
        :data:`MAX_SIZE_TYPES` sizes.
    """
    kn = scene.normal_stiffness
    kt = kn * scene.stiffness_ratio
    zn = scene.damping_ratio
    zt = scene.damping_ratio * scene.tangential_damping
    sizes = _scene_sizes(scene)
    if sizes.size > MAX_SIZE_TYPES:
        raise ValueError(f"matched_damping: {sizes.size} sizes is out of range (allowed: at "
                         f"most {MAX_SIZE_TYPES}, one atom type each)")
    mass = {k + 1: scene.density * math.pi * (0.5 * float(d)) ** 2
            for k, d in enumerate(sizes)}
    out = {}
    for a in mass:
        for b in mass:
            if a <= b:
                m_eff = mass[a] * mass[b] / (mass[a] + mass[b])
                out[(a, b)] = (2 * zn * math.sqrt(kn / m_eff), 2 * zt * math.sqrt(kt / m_eff))
    return out


def tsuji_alpha(restitution: float) -> float:
    """LAMMPS's ``damping tsuji`` coefficient alpha(e) of ``pair_style granular`` (the sixth-order
    polynomial of the restitution coefficient e given to the normal model, in the order and with
    the powers of ``GranSubModDampingTsuji::init``): the dashpot is alpha sqrt(m_eff F_e / delta)
    with F_e the elastic normal force."""
    t = float(restitution)
    sq, t4 = t * t, (t * t) * (t * t)  # MathSpecial square, powint(t, 4)
    damp = 1.2728 - 4.2783 * t + 11.087 * sq
    damp += -22.348 * (t * t * t) + 27.467 * t4
    damp += -18.022 * (t * t4) + 4.8218 * (sq * t4)
    return damp


def tsuji_damping_ratio(restitution: float) -> float:
    """granjax's Hertz damping ratio zeta_n that is LAMMPS's ``hertz/material E e nu ... damping
    tsuji`` dashpot: LAMMPS damps with alpha sqrt(m_eff K delta^(1/2)) (F_e / delta = K
    delta^(1/2)), granjax with 2 zeta_n sqrt(m_eff 3/2 K) delta^(1/4) (:mod:`granjax.dem.contact`),
    so zeta_n = alpha / (2 sqrt(3/2)), alpha = :func:`tsuji_alpha` (e)."""
    return tsuji_alpha(restitution) / (2.0 * math.sqrt(1.5))


def granular_law(modulus: float, poisson_ratio: float, restitution: float,
                 tangential_law: str = "linear", rolling_friction: float = 0.0,
                 rolling_stiffness: float = 1.0) -> dict:
    """The Scene fields that make granjax's law LAMMPS's ``pair_style granular hertz/material
    E e nu tangential linear_history|mindlin ... [rolling sds k_r 0 mu_r] damping tsuji
    limit_damping`` (:func:`granular_variables`): the Hertz law with zeta_n =
    :func:`tsuji_damping_ratio` (e), no tangential or rolling dashpot (LAMMPS scales the tangential
    one by the normal one's, a form granjax's c_t does not take), the tangential torque with
    the lever arm to the contact point (``contact_point_torque``), the tangential law and the
    rolling part as given (``rolling_stiffness``: k_r / kn)."""
    return {"law": "hertz", "modulus": modulus, "poisson_ratio": poisson_ratio,
            "damping_ratio": tsuji_damping_ratio(restitution), "tangential_damping": 0.0,
            "contact_point_torque": True, "tangential_law": tangential_law,
            "rolling_friction": rolling_friction, "rolling_stiffness_ratio": rolling_stiffness,
            "rolling_damping": 0.0}


def granular_variables(scene: Scene, restitution: float) -> dict:
    """The LAMMPS variables of the ``pair_style granular`` line of a :func:`granular_law`
    scene (``tests/data/lammps_xcheck/xcheck_hertz.in``'s ``modulus restitution nu tangential
    kt mu extra``, and ``kroll muroll`` with a rolling part): E in force / length^2 (the
    Scene's is in kn / d_small), ``kt`` NULL for Mindlin (8 G* a from E and nu), ``extra`` the
    keywords after the tangential model."""
    v = {"modulus": scene.modulus * scene.normal_stiffness / scene.d_small,
         "nu": scene.poisson_ratio, "restitution": restitution,
         "kt": scene.normal_stiffness * scene.stiffness_ratio, "mu": scene.friction,
         "tangential": "linear_history"}
    if scene.tangential_law == "mindlin":
        v.update(tangential="mindlin", kt="NULL")
    extra = "damping tsuji limit_damping"
    if scene.rolling_friction > 0:
        v.update(kroll=scene.rolling_stiffness_ratio * scene.normal_stiffness,
                 muroll=scene.rolling_friction)
        extra = f"rolling sds {v['kroll']!r} 0.0 {v['muroll']!r} " + extra
    v["extra"] = extra
    return v


def assemblies_from_lammps(scene: Scene, state: LammpsState, *, seed: int = -1,
                           friction=None, control: str = "biaxial", force_box=None,
                           neighbors=None):
    """A one-assembly batch (:class:`granjax.dem.Assemblies`) at a LAMMPS state.

    Positions, velocities and spins are taken as they are; the tangential springs start at
    zero (see the module docstring); forces are evaluated once at the given positions (as
    LAMMPS's setup), with the shear-stage law of ``scene``.

    Args:
      scene: the scene; its disk counts and diameters must match ``state`` (see
        :func:`scene_for`).
      state: from :func:`read_state`.
      seed: recorded as the assembly's seed.
      friction: the shear-stage mu (default ``scene.friction``).
      control: cell control of the engine used to allocate the state (the state itself does
        not depend on it).
      force_box: (2,) side lengths at which the initial forces are evaluated (default: the
        state's box). LAMMPS computes the forces that the first half kick uses in its run
        setup, i.e. in the box as it is then (after a ``change_box``, say), while the cell of
        the granjax state stays ``state.box``.
      neighbors: a stacked neighbor list already allocated for these positions (e.g. the
        ``state.neighbors`` of an earlier call with the same ``state``): each jax-md allocation
        carries new static functions, so reusing one avoids compiling the chunk again.

    Returns:
      :class:`granjax.dem.Assemblies` of one assembly.

    Raises:
      ValueError: if the scene does not match the state.
    """
    import jax.numpy as jnp

    from granjax.dem import engine
    from granjax.dem.assemblies import Assemblies

    radius = scene.radii()
    if radius.shape != state.radius.shape or not np.array_equal(radius, state.radius):
        raise ValueError("assemblies_from_lammps: the scene's disks (counts, diameters) differ "
                         "from the dump's; use scene_for(state, scene)")
    mu = engine.per_assembly("friction", friction, scene.friction, 1)
    kn = np.array([scene.normal_stiffness])
    ratio = np.array([scene.stiffness_ratio])
    params = engine.make_params(scene, friction=mu, normal_stiffness=kn, stiffness_ratio=ratio,
                                stage="shear")
    eng = engine.engine_for(scene, control, rolling=scene.rolling_friction > 0)
    dtype = params.dt.dtype
    if neighbors is None:
        # allocated in the state's box: the list's static shape then does not depend on
        # force_box (jax-md's list is static metadata of the compiled chunk)
        neighbors = engine.init_batch(eng, state.position[None], state.velocity[None],
                                      state.spin[None], state.box[None], params).neighbors
    at = state.box if force_box is None else force_box
    st = eng.init(
        jnp.asarray(state.position[None], dtype), jnp.asarray(state.velocity[None], dtype),
        jnp.asarray(state.spin[None], dtype), jnp.asarray(np.asarray(at)[None], dtype),
        neighbors, params)
    cell = jnp.asarray(np.asarray(state.box, np.float64)[None], dtype)
    st = st.set(box=cell, box0=cell, reference_box=cell)
    return Assemblies(scene, (int(seed),), st, mu, kn, ratio, np.array([-1]))


def pair_local_forces(position, box_force, box_output, velocity, spin, radius, mass, pairs,
                      history, *, normal_stiffness: float, tangential_stiffness: float,
                      friction: float, damping: dict, hertz=None) -> PairLocal:
    """What ``compute pair/local`` (gran/hooke/history ``single()``) reports, from a granjax state.

    LAMMPS evaluates at output time, with the positions of the step remapped into the next
    box (fractional coordinates kept, ``box_output``), the end-of-step velocities, and the
    spring vector stored by the step: granjax's scalar spring xi along the step's tangent
    t = (-n_y, n_x) (``box_force``) as the vector xi t. Then

    .. math::  f_n = \\max(0, k_n \\delta - m_{eff} \\gamma_n v_n)\\, n, \\quad
               f_s = -(k_t \\xi t + m_{eff} \\gamma_t v_{t}), \\quad
               f_s \\leftarrow f_s\\, \\min(1, \\mu |f_n| / |f_s|)

    with v_t the tangential relative velocity at the contact (rotation included) along the
    output geometry; forces on j from i.

    Args:
      position: (N, 2) fractional; box_force, box_output: (2,) side lengths at the step's force
        evaluation and at output; velocity: (N, 2); spin: (N,); radius, mass: (N,).
      pairs: (M, 2) int, i < j (granjax's neighbor pairs, e.g. all with non-zero spring or
        overlap); history: (M,) the springs xi of these pairs.
      normal_stiffness, tangential_stiffness, friction: kn, kt, mu.
      damping: {(type_i, type_j): (gamma_n, gamma_t)}, type k the k-th smallest radius
        (:func:`matched_damping`).
      hertz: None (gran/hooke/history), or (prefactor, alpha) for ``pair_style granular
        hertz/material ... damping tsuji limit_damping`` (its ``single()``): f_n = max(0,
        K delta^(3/2) - alpha sqrt(m_eff K delta^(1/2)) v_n), K = prefactor sqrt(R*),
        prefactor = (4/3) E*; ``normal_stiffness`` and the gamma_n of ``damping`` are then
        not used (gamma_t still is: 0 for the tangential ``linear_history kt 0 mu``).

    Returns:
      :class:`PairLocal` of the pairs that overlap at output.
    """
    i, j = pairs[:, 0], pairs[:, 1]

    def branch(box):
        d = position[j] - position[i]
        d = d - np.round(d)
        return d * box

    n_old = branch(box_force)
    n_old = n_old / np.linalg.norm(n_old, axis=1, keepdims=True)
    t_old = np.stack([-n_old[:, 1], n_old[:, 0]], axis=1)
    ell = branch(box_output)
    dist = np.linalg.norm(ell, axis=1)
    keep = dist < radius[i] + radius[j]
    i, j, ell, dist = i[keep], j[keep], ell[keep], dist[keep]
    spring = history[keep, None] * t_old[keep]
    n = ell / dist[:, None]
    kind = io.particle_types(radius, MAX_SIZE_TYPES)
    gn = np.empty(i.size)
    gt = np.empty(i.size)
    for (a, b), (g_n, g_t) in damping.items():
        sel = ((kind[i] == a) & (kind[j] == b)) | ((kind[i] == b) & (kind[j] == a))
        gn[sel], gt[sel] = g_n, g_t
    m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
    rel = velocity[j] - velocity[i]
    v_n = np.einsum("ca,ca->c", rel, n)
    rot = radius[i] * spin[i] + radius[j] * spin[j]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    v_t = rel - v_n[:, None] * n - rot[:, None] * t
    delta = radius[i] + radius[j] - dist
    if hertz is None:
        fn = np.maximum(normal_stiffness * delta - m_eff * gn * v_n, 0.0)
    else:
        prefactor, alpha = hertz
        k = prefactor * np.sqrt(radius[i] * radius[j] / (radius[i] + radius[j]))
        elastic = k * np.sqrt(delta) * delta
        fn = np.maximum(elastic - alpha * np.sqrt(m_eff * elastic / delta) * v_n, 0.0)
    fs = -(tangential_stiffness * spring + (m_eff * gt)[:, None] * v_t)
    mag = np.linalg.norm(fs, axis=1)
    cap = friction * fn
    scale = np.where(mag > cap, cap / np.where(mag > 0, mag, 1.0), 1.0)
    scale = np.where((mag > cap) & (history[keep] == 0), 0.0, scale)
    return PairLocal(np.stack([i, j], axis=1), fn[:, None] * n, fs * scale[:, None])


