"""LAMMPS interop for the DEM engine: a LAMMPS packing as a granjax batch, and the peer's law.

The LAMMPS peer (``shared/peers/lammps``) runs the same scene with ``pair_style
gran/hooke/history`` in units ``lj``, ``dimension 2``, ``atom_style sphere``, ``fix nve/sphere
disc`` (disk inertia m r^2 / 2, as granjax) and ``set type * density/disc`` (m = rho pi r^2, as
granjax). Three things differ in how the two codes are parameterised; this module converts:

- **Particle order.** LAMMPS ids are interleaved by type; granjax keeps the small disks first,
  then the large (:meth:`granjax.dem.Scene.radii`). :func:`read_state` sorts the disks by
  diameter (stable in the id) and returns the ids, so per-disk arrays can be mapped back.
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

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from granjax import io
from granjax import lammps as lmp_format
from granjax.dem.scene import Scene

#: Header names -> quantities of the peer's local dumps (``shared/peers/lammps``,
#: ``tests/data/lammps_xcheck/xcheck.in``): ``compute pid all property/local patom1 patom2`` and
#: ``compute pf all pair/local fx fy fz p1 p2 p3 p4``, dumped as ``c_pid[k]`` and ``c_pf[k]``.
PEER_PAIR_COLUMNS: dict[str, str] = {
    **lmp_format.compute_columns("pid", "patom1 patom2"),
    **lmp_format.compute_columns("pf", "fx fy fz p1 p2 p3 p4"),
}


class LammpsState(NamedTuple):
    """One timestep of a LAMMPS dump in granjax's particle order (small disks first).

    Attributes:
      ids: (N,) int, the LAMMPS atom id of each granjax disk.
      radius: (N,) float, disk radii.
      box: (2,) float, side lengths Lx, Ly (hi - lo).
      position: (N, 2) float, fractional coordinates in [0, 1).
      velocity: (N, 2) float, Cartesian (peculiar) velocities (zero if not dumped).
      spin: (N,) float, angular velocity omega_z (zero if not dumped).
      force: (N, 2) float, the per-atom force fx, fy (NaN if not dumped).
      torque: (N,) float, tq_z (NaN if not dumped).
      timestep: the LAMMPS timestep.
    """

    ids: np.ndarray
    radius: np.ndarray
    box: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    spin: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    timestep: int


def read_states(path, ids: np.ndarray | None = None) -> list[LammpsState]:
    """Every timestep of a LAMMPS ``dump custom`` of a 2D orthogonal periodic box.

    Columns used: ``id``, ``diameter`` or ``radius`` (or neither, if ``ids`` gives the order and
    radii come from elsewhere), ``x y`` (or scaled ``xs ys``), optionally ``vx vy``, ``omegaz``,
    ``fx fy``, ``tqz``.

    Args:
      path: the dump file (text, or gzipped text ending in ``.gz``).
      ids: (N,) the id order to use (e.g. from an earlier :func:`read_state`); by default the
        disks are sorted by radius, stable in the id (granjax's order: small disks first).

    Returns:
      One :class:`LammpsState` per timestep, in timestep order.

    Raises:
      ValueError: a missing column, a tilted box, or ids that do not match.
    """
    out = []
    for step, block in sorted(lmp_format.read_dump(path, "ATOMS").items()):
        bounds, columns, data = block.bounds, block.columns, block.data
        col = {name: k for k, name in enumerate(columns)}
        if bounds.shape[1] > 2 and np.any(bounds[:, 2] != 0):
            raise ValueError(f"{path}: timestep {step}: tilted box (granjax's cell is diagonal)")
        if "id" not in col:
            raise ValueError(f"{path}: timestep {step}: no column 'id' in {columns}")
        lo, hi = bounds[:2, 0], bounds[:2, 1]
        box = hi - lo
        atom_id = data[:, col["id"]].astype(np.int64)
        radius = lmp_format.atom_radii(block)
        if ids is None:
            if radius is None:
                raise ValueError(f"{path}: timestep {step}: no 'radius' or 'diameter' column "
                                 "(give ids)")
            order = lmp_format.atom_order(atom_id, radius, "size")
        else:
            where = {int(a): k for k, a in enumerate(atom_id)}
            missing = [int(a) for a in ids if int(a) not in where]
            if missing or len(ids) != atom_id.size:
                raise ValueError(f"{path}: timestep {step}: ids do not match the dump's "
                                 f"({len(ids)} given, {atom_id.size} dumped)")
            order = np.array([where[int(a)] for a in ids])
        rows = data[order]

        def take(names, fill, rows=rows, col=col):
            if all(n in col for n in names):
                return rows[:, [col[n] for n in names]]
            return np.full((rows.shape[0], len(names)), fill)

        if "x" in col and "y" in col:
            frac = (rows[:, [col["x"], col["y"]]] - lo) / box
        elif "xs" in col and "ys" in col:
            frac = rows[:, [col["xs"], col["ys"]]]
        else:
            raise ValueError(f"{path}: timestep {step}: no columns 'x y' (or 'xs ys')")
        frac = frac - np.floor(frac)
        out.append(LammpsState(
            ids=atom_id[order], radius=None if radius is None else radius[order], box=box,
            position=frac, velocity=take(("vx", "vy"), 0.0), spin=take(("omegaz",), 0.0)[:, 0],
            force=take(("fx", "fy"), np.nan), torque=take(("tqz",), np.nan)[:, 0],
            timestep=int(step)))
    return out


def read_state(path, timestep: int | None = None) -> LammpsState:
    """One timestep (default: the first) of a dump; see :func:`read_states`."""
    states = read_states(path)
    if timestep is None:
        return states[0]
    for s in states:
        if s.timestep == timestep:
            return s
    raise ValueError(f"{path}: no timestep {timestep} (has {[s.timestep for s in states]})")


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
    sizes, counts = np.unique(2 * np.asarray(state.radius, np.float64), return_counts=True)
    n = int(counts.sum())
    if sizes.size > 2 or base.polydisperse:
        return dataclasses.replace(base, diameters=tuple(sizes.tolist()),
                                   fractions=tuple((counts / n).tolist()), disks=n,
                                   size_distribution="discrete", size_spread=0.0)
    d_small, d_large = float(sizes[0]), float(sizes[-1])
    n_small = int(counts[0])
    if sizes.size == 1:
        return dataclasses.replace(base, n_small=n_small, n_large=0, d_small=d_small,
                                   d_large=max(d_small, base.d_large))
    return dataclasses.replace(base, n_small=n_small, n_large=n - n_small,
                               d_small=d_small, d_large=d_large)


#: The most distinct sizes that get one LAMMPS atom type each (:func:`write_data_file`,
#: :func:`matched_damping`, as ``granjax.io.particle_types``); more sizes (a continuous
#: distribution) are all type 1, their diameters per atom.
MAX_SIZE_TYPES = 16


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

    from granjax.dem import driver
    from granjax.dem.compaction import Assemblies

    radius = scene.radii()
    if radius.shape != state.radius.shape or not np.array_equal(radius, state.radius):
        raise ValueError("assemblies_from_lammps: the scene's disks (counts, diameters) differ "
                         "from the dump's; use scene_for(state, scene)")
    mu = driver.per_assembly("friction", friction, scene.friction, 1)
    kn = np.array([scene.normal_stiffness])
    ratio = np.array([scene.stiffness_ratio])
    params = driver.make_params(scene, friction=mu, normal_stiffness=kn, stiffness_ratio=ratio,
                                stage="shear")
    eng = driver.engine_for(scene, control)
    dtype = params.dt.dtype
    if neighbors is None:
        # allocated in the state's box: the list's static shape then does not depend on
        # force_box (jax-md's list is static metadata of the compiled chunk)
        neighbors = driver.init_batch(eng, state.position[None], state.velocity[None],
                                      state.spin[None], state.box[None], params).neighbors
    at = state.box if force_box is None else force_box
    st = eng.init(
        jnp.asarray(state.position[None], dtype), jnp.asarray(state.velocity[None], dtype),
        jnp.asarray(state.spin[None], dtype), jnp.asarray(np.asarray(at)[None], dtype),
        neighbors, params)
    cell = jnp.asarray(np.asarray(state.box, np.float64)[None], dtype)
    st = st.set(box=cell, box0=cell, reference_box=cell)
    return Assemblies(scene, (int(seed),), st, mu, kn, ratio, np.array([-1]))


class PairLocal(NamedTuple):
    """Per-contact forces as LAMMPS's ``compute pair/local`` reports them (see
    :func:`pair_local_forces`), for pairs (i, j) in granjax's order, i < j.

    Attributes:
      pairs: (M, 2) int, granjax indices i < j.
      normal: (M, 2) float, the normal force on j from i (Cartesian, damping included).
      shear: (M, 2) float, the tangential (shear) force on j from i (Cartesian).
    """

    pairs: np.ndarray
    normal: np.ndarray
    shear: np.ndarray


def read_pair_local(path, ids: np.ndarray, timestep: int,
                    columns: dict[str, str] | None = None) -> PairLocal:
    """A ``dump local`` of ``patom1 patom2 fx fy [fz] p1 p2 [p3]`` (``compute pair/local fx fy
    fz p1 p2 ...``: normal and shear force on atom 1), columns found by name
    (:func:`granjax.lammps.pair_local`), as forces on j from i in granjax's indices.

    Args:
      path: the dump (text or ``.gz``); ids: (N,) LAMMPS id of each granjax disk; timestep:
        which block; columns: header name -> quantity for a header that names the computes
        (:func:`granjax.lammps.compute_columns`).

    Raises:
      ValueError: no such timestep, a missing column (named), or an unknown atom id.
    """
    blocks = lmp_format.read_dump(path, "ENTRIES")
    if timestep not in blocks:
        raise ValueError(f"{path}: no timestep {timestep}")
    rows = lmp_format.pair_local(blocks[timestep], columns, where=f"{path}: timestep {timestep}: ")
    index = np.full(int(max(ids.max(), rows.ids.max(initial=0))) + 1, -1)
    index[ids] = np.arange(ids.size)
    a, b = index[rows.ids[:, 0]], index[rows.ids[:, 1]]
    if np.any(a < 0) or np.any(b < 0):
        raise ValueError(f"{path}: timestep {timestep}: unknown atom id")
    swap = a > b
    sign = np.where(swap, 1.0, -1.0)[:, None]  # on atom 1 -> on j from i
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return PairLocal(pairs[order], (sign * rows.normal)[order], (sign * rows.shear)[order])


def pair_local_forces(position, box_force, box_output, velocity, spin, radius, mass, pairs,
                      history, *, normal_stiffness: float, tangential_stiffness: float,
                      friction: float, damping: dict) -> PairLocal:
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
    fn = np.maximum(normal_stiffness * (radius[i] + radius[j] - dist) - m_eff * gn * v_n, 0.0)
    fs = -(tangential_stiffness * spring + (m_eff * gt)[:, None] * v_t)
    mag = np.linalg.norm(fs, axis=1)
    cap = friction * fn
    scale = np.where(mag > cap, cap / np.where(mag > 0, mag, 1.0), 1.0)
    scale = np.where((mag > cap) & (history[keep] == 0), 0.0, scale)
    return PairLocal(np.stack([i, j], axis=1), fn[:, None] * n, fs * scale[:, None])


def write_data_file(path, state: LammpsState, *, density: float = 1.0,
                    title: str = "granjax") -> Path:
    """A LAMMPS data file (atom_style sphere, with Velocities) of ``state``, box origin at 0
    (:func:`granjax.lammps.write_data_file`), any number of sizes: every atom's diameter, and
    type k the k-th smallest of up to :data:`MAX_SIZE_TYPES` distinct sizes (all type 1
    beyond: a continuous distribution); at least two types are declared (the peer's input
    sets both). :func:`read_data_file` reads it back.

    Every number is written with 17 significant digits, so LAMMPS reads the very doubles that
    granjax holds (x = s L with s, L as given).
    """
    types = io.particle_types(state.radius, MAX_SIZE_TYPES)
    return lmp_format.write_data_file(
        path, box=np.asarray(state.box, np.float64), positions=state.position * state.box,
        diameters=2 * state.radius, types=types, ids=state.ids, density=density,
        velocities=state.velocity, spins=state.spin, title=title,
        n_types=max(2, int(types.max(initial=1))))


def read_data_file(path) -> LammpsState:
    """The state of a LAMMPS data file (atom_style sphere, an orthogonal periodic box) in
    granjax's order: the disks sorted by diameter, stable in the id (as :func:`read_states`);
    positions fractional in [0, 1), velocities and spins from its ``Velocities`` section
    (zero without one), forces and torques NaN, timestep 0.

    Raises:
      ValueError: a tilted box, or what :func:`granjax.lammps.read_data_file` refuses.
    """
    data = lmp_format.read_data_file(path)
    if data.box[0, 1] != 0:
        raise ValueError(f"{path}: tilted box (granjax's cell is diagonal)")
    radius = 0.5 * data.diameters
    order = lmp_format.atom_order(data.ids, radius, "size")
    box = np.diag(data.box).copy()
    frac = (data.positions[order] - data.origin) / box
    n = order.size
    return LammpsState(ids=data.ids[order], radius=radius[order], box=box,
                       position=frac - np.floor(frac), velocity=data.velocities[order],
                       spin=data.spins[order], force=np.full((n, 2), np.nan),
                       torque=np.full(n, np.nan), timestep=0)
