"""The engine of a configuration: per-assembly parameters, the memoised compiled chunk, the
batch's placement on devices, loud failures.

A chunk is one jit-compiled call of at most ``chunk_length`` steps; the number of steps it
takes is a traced argument (a loop's trip count), so one compiled chunk serves every stretch
between events (snapshots, records, checkpoints). The batch is sharded over the engine's
devices (``shard_map`` over a 1-D mesh); on each device the assemblies run one after the
other (layout ``"map"``, the CPU default) or step together (``"vmap"``). Errors are data in
the state (:mod:`granjax.dem.integrator`); :func:`raise_errors` turns them into a
:class:`DEMError` naming the assembly, the step and the quantity.

Compiled chunks are memoised per static configuration (:func:`engine`), so that the CLI, the
notebooks and the tests that use the same configuration compile once.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from granjax.dem import cell, integrator, neighbors
from granjax.dem.contact import ContactLaw
from granjax.dem.integrator import DEMState, Params
from granjax.dem.scene import ACCURACY_LIMIT, Scene, TimeStepBiasWarning

#: The mean stress (units of kn) at which ``Scene.servo_gain`` is the shear stage's gain; at
#: another target p0 the gain is ``servo_gain * p0 / SERVO_PRESSURE`` (:func:`make_params`).
SERVO_PRESSURE = 2e-4


class DEMError(RuntimeError):
    """A run stopped loudly: ``assembly``, ``step`` and ``quantity`` say where and what."""

    def __init__(self, message: str, assembly: int | None = None, step: int | None = None,
                 quantity: str | None = None, value=None):
        super().__init__(message)
        self.assembly, self.step, self.quantity, self.value = assembly, step, quantity, value


class Engine(NamedTuple):
    """Static pieces of one configuration: jax-md objects, the simulator, the chunk.

    Attributes:
      cutoff, skin, list_radius: contact distance, skin, their sum.
      displacement_fn, neighbor_fns: the jax-md objects the lists are allocated with.
      simulator: :class:`granjax.dem.integrator.Simulator`.
      chunk: ``(state, params, n_active) -> state``, jit-compiled; the batch (a multiple of
        ``devices``) sharded over the devices; use :func:`advance`, which pads.
      chunk_length: the most steps one chunk call takes.
      devices: the devices the batch is sharded over (a 1-D mesh, axis ``"assembly"``).
      layout: ``"map"`` (each device runs its assemblies one after the other, each for the
        whole chunk: the CPU default) or ``"vmap"`` (all of a device's assemblies step
        together: the accelerator default).
      init: ``jax.jit(jax.vmap(simulator.init))``, compiled once per engine.
      frictionless: the normal law alone (every assembly at mu = 0).
      tilted: the cell control may tilt the cell (its arithmetic carries the tilt).
      control: the cell control (:data:`granjax.dem.cell.CELL_CONTROLS`).
      law: the normal contact law (:data:`granjax.dem.contact.LAWS`).
      rolling: with the rolling-resistance part (some assembly's mu_r > 0).
      tangential: the tangential law (:data:`granjax.dem.scene.TANGENTIAL_LAWS`).
      contact_point: the tangential torque's lever arm r - delta / 2 (else r).
    """

    cutoff: float
    skin: float
    list_radius: float
    displacement_fn: object
    neighbor_fns: object
    simulator: integrator.Simulator
    chunk: object
    chunk_length: int
    devices: tuple
    layout: str
    init: object = None
    frictionless: bool = False
    tilted: bool = False
    control: str = "biaxial"
    law: str = "linear"
    rolling: bool = False
    tangential: str = "linear"
    contact_point: bool = False

    @property
    def sharding(self):
        """The NamedSharding of a batched array (leading assembly axis split over devices)."""
        mesh = jax.sharding.Mesh(np.asarray(self.devices), ("assembly",))
        return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("assembly"))


LAYOUTS = ("auto", "map", "vmap")


def default_devices(devices: int | None = None) -> tuple:
    """The first ``devices`` of ``jax.devices()`` (all of them if None); with several
    processes (:mod:`granjax.distributed`), the first ``devices`` local devices of every
    process, in the order of the processes.

    On CPU, JAX sees one device unless ``XLA_FLAGS`` holds
    ``--xla_force_host_platform_device_count=N`` before JAX starts (``granjax shear`` sets it
    to the number of cores); with several processes, ``jax.distributed.initialize()`` first.
    """
    every = tuple(jax.devices())
    if jax.process_count() == 1:
        if devices is None:
            return every
        if not 1 <= int(devices) <= len(every):
            raise ValueError(f"devices = {devices} is out of range (allowed: 1 .. "
                             f"{len(every)}, the devices JAX sees)")
        return every[:int(devices)]
    by_process: dict[int, list] = {}
    for d in every:
        by_process.setdefault(d.process_index, []).append(d)
    fewest = min(len(v) for v in by_process.values())
    n = fewest if devices is None else int(devices)
    if not 1 <= n <= fewest:
        raise ValueError(f"devices = {devices} is out of range (allowed: 1 .. {fewest}, the "
                         "devices of each process)")
    return tuple(d for p in sorted(by_process) for d in by_process[p][:n])


@functools.lru_cache(maxsize=32)
def engine(cutoff: float, skin: float, control: str, compaction: bool = False,
           force_rebuild: bool = False, chunk_length: int = 256, devices: int | None = None,
           layout: str = "auto", frictionless: bool = False, law: str = "linear",
           rolling: bool = False, tangential: str = "linear",
           contact_point: bool = False) -> Engine:
    """The memoised engine of one static configuration.

    Args:
      cutoff, skin, control, compaction, force_rebuild: as
        :func:`granjax.dem.integrator.make_simulator`.
      chunk_length: the most steps of one compiled call.
      devices: shard the batch over the first ``devices`` JAX devices (None: all).
      layout: ``"map"``, ``"vmap"`` or ``"auto"`` (``"map"`` on CPU, ``"vmap"`` elsewhere),
        see :class:`Engine`.
      frictionless: the normal law alone, no rotation (a stage where every mu is 0).
      law: the normal contact law (:data:`granjax.dem.contact.LAWS`; only its arithmetic is
        compiled).
      rolling: with the rolling-resistance part (compiled only then; not with
        ``frictionless``).
      tangential: the tangential law (:data:`granjax.dem.scene.TANGENTIAL_LAWS`; only its
        arithmetic is compiled).
      contact_point: the tangential torque's lever arm r - delta / 2 (else r).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r} is not one of {LAYOUTS}")
    devs = default_devices(devices)
    if layout == "auto":
        layout = "map" if devs[0].platform == "cpu" else "vmap"
    list_radius = cutoff + skin
    displacement_fn, neighbor_fns = neighbors.fns_for(list_radius)
    sim = integrator.make_simulator(
        cutoff, skin, control, force_rebuild=force_rebuild, compaction=compaction,
        frictionless=frictionless, neighbor_fns=neighbor_fns, law=law, rolling=rolling,
        tangential=tangential, contact_point=contact_point)

    def local(state, params, n_active):
        # the assemblies of one device; n_active <= chunk_length steps each
        n_active = jnp.minimum(n_active, chunk_length)
        if layout == "map":
            # one assembly after the other, each for the whole chunk (its state stays in
            # cache; its rebuilds and its stop at an error are its own)
            return lax.map(lambda sp: sim.run(sp[0], sp[1], n_active), (state, params))
        return lax.fori_loop(0, n_active, lambda k, s: sim.step(s, params), state)

    if len(devs) == 1:
        chunk = jax.jit(local)
    else:
        mesh = jax.sharding.Mesh(np.asarray(devs), ("assembly",))
        batch = jax.sharding.PartitionSpec("assembly")
        sharded = jax.shard_map(
            local, mesh=mesh, in_specs=(batch, batch, jax.sharding.PartitionSpec()),
            out_specs=batch, check_vma=False)

        def padded(state, params, n_active):
            # a batch that does not divide: frozen copies of assembly 0 are appended and
            # dropped inside the compiled call (one dispatch per chunk, no host-side copies)
            b = state.position.shape[0]
            pad = (-b) % len(devs)
            if not pad:
                return sharded(state, params, n_active)
            out = sharded(_pad(state, pad, frozen=True), _pad(params, pad), n_active)
            return jax.tree_util.tree_map(lambda x: x[:b], out)

        chunk = jax.jit(padded)

    return Engine(cutoff, skin, list_radius, displacement_fn, neighbor_fns, sim, chunk,
                  chunk_length, devs, layout, jax.jit(jax.vmap(sim.init)), bool(frictionless),
                  control in cell.TILTED_CONTROLS, control, law, bool(rolling), tangential,
                  bool(contact_point))


def engine_for(scene: Scene, control: str, compaction: bool = False,
               force_rebuild: bool = False, chunk_length: int = 256,
               devices: int | None = None, layout: str = "auto",
               frictionless: bool = False, rolling: bool = False) -> Engine:
    """The memoised :func:`engine` of ``scene``'s contact distance and skin.

    Args:
      scene: the scene (its cutoff, skin and contact law).
      control, compaction, force_rebuild, chunk_length, devices, layout: as :func:`engine`.
      frictionless, rolling: as :func:`engine` (``rolling`` wins over ``frictionless``: the
        disks of a rolling part turn).
    """
    return engine(float(scene.cutoff), float(scene.skin), control, compaction, force_rebuild,
                  int(chunk_length), None if devices is None else int(devices), layout,
                  bool(frictionless) and not rolling, scene.law, bool(rolling),
                  scene.tangential_law, scene.contact_point_torque)


def dtype_of(scene: Scene):
    if scene.dtype == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "Scene: dtype = 'float64' needs jax_enable_x64 (jax.config.update('jax_enable_x64', "
            "True) before any JAX array is made), or use dtype='float32'")
    return jnp.float64 if scene.dtype == "float64" else jnp.float32


def per_assembly(name: str, value, default: float, b: int) -> np.ndarray:
    """(B,) float64 per-assembly values: ``default`` for None, a scalar broadcast, or B values.

    Raises:
      ValueError: another number of values than ``b`` (naming ``name``).
    """
    if value is None:
        return np.full(b, float(default))
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.size == 1:
        arr = np.full(b, float(arr[0]))
    if arr.shape != (b,):
        raise ValueError(f"{name}: {arr.size} values for {b} assemblies")
    return arr


def check_time_step(scene: Scene, stiffness_ratio: np.ndarray,
                    dt_ratio: float | None = None, rolling=None, scenes=None) -> None:
    """Loud failure for a time step above the stability limit (per assembly, step 0), and a
    :class:`~granjax.dem.scene.TimeStepBiasWarning` for one above
    :data:`~granjax.dem.scene.ACCURACY_LIMIT` (stable, but its statistics measurably biased).
    ``rolling``: (B,) bool, the assemblies with a rolling part (None: none); ``scenes``: each
    assembly's scene where its law's constants differ (:func:`law_scenes`; None: ``scene``).
    """
    dt_ratio = scene.dt_ratio if dt_ratio is None else float(dt_ratio)
    ratios = np.asarray(stiffness_ratio)
    rolls = np.zeros(ratios.shape, bool) if rolling is None else np.asarray(rolling, bool)
    for a, ratio in enumerate(ratios):
        own = scene if scenes is None else scenes[a]
        limit = own.stability_limit(float(ratio), bool(rolls[a]))
        if dt_ratio > limit:
            raise DEMError(
                f"assembly {a}, step 0: time step dt = {dt_ratio} t_c is above the "
                f"stability limit {limit:.4f} t_c (kt/kn = {ratio}"
                + ("" if own.law == "linear" else
                   f"; the {own.law} law's stiffness at the overlap limit "
                   f"{own.peak_normal_stiffness():.4g} kn")
                + (f"; rolling k_r/kn = {own.rolling_stiffness_ratio}" if rolls[a] else "")
                + ")",
                assembly=a, step=0, quantity="dt", value=dt_ratio)
    if scene.dt_ratio > ACCURACY_LIMIT:
        warnings.warn(TimeStepBiasWarning(
            f"time step dt = {scene.dt_ratio} t_c is stable but above {ACCURACY_LIMIT} t_c, "
            "where the critical-state statistics are measurably biased (dt 0.4 t_c: n̄ +0.22 "
            "at the paper increment's inertial number, results/speed_accuracy); use "
            f"dt_ratio <= {ACCURACY_LIMIT} for measurements"), stacklevel=3)


#: The law constants an assembly may hold apart from its scene's (Scene fields; the
#: per-assembly keyword of :func:`make_params` and :class:`~granjax.dem.Assemblies` is the
#: key).
LAW_CONSTANTS = {"modulus": "modulus", "poisson_ratio": "poisson_ratio",
                 "rolling_stiffness": "rolling_stiffness_ratio"}


def law_scenes(scene: Scene, b: int, **values) -> list[Scene]:
    """Each of ``b`` assemblies' scene: ``scene`` with its own modulus, Poisson's ratio and
    rolling stiffness (``values`` of :data:`LAW_CONSTANTS`, one or (B,) each; None: the
    scene's), checked by the Scene (a bad value is refused naming the field and range)."""
    own = {}
    for key, field in LAW_CONSTANTS.items():
        v = values.get(key)
        if v is None:
            continue
        if getattr(scene, field) is None:
            raise ValueError(f"{key}: per-assembly values for a scene without one (allowed: "
                             f"None{' with the linear law' if key != 'rolling_stiffness' else ''}"
                             ")")
        arr = per_assembly(key, v, getattr(scene, field), b)
        if np.any(arr != getattr(scene, field)):  # the scene's own values need no copies
            own[field] = arr
    if not own:
        return [scene] * b
    return [dataclasses.replace(scene, **{f: float(v[a]) for f, v in own.items()})
            for a in range(b)]


def make_params(scene: Scene, *, friction, normal_stiffness, stiffness_ratio,
                stage: str, seeds: Sequence[int] | None = None, pressure=None,
                increment=None, damping=None, tangential_damping=None, half_period=None,
                servo_axes=None, rates=None, final_step=None,
                rolling_friction=None, modulus=None, poisson_ratio=None,
                rolling_stiffness=None) -> Params:
    """Batched :class:`Params` (leading assembly axis) for a stage ("compaction" or "shear").

    The disks' radii, masses and inertias are those of :meth:`Scene.radii` of each
    assembly's seed (any size distribution; a continuous one samples every assembly's
    sizes from its seed); the time unit t_c = sqrt(m_min / kn) is the smallest disk's
    (:attr:`Scene.min_mass`).

    Args:
      scene: the scene.
      friction, normal_stiffness, stiffness_ratio: (B,) per assembly.
      stage: "compaction" uses the scene's compaction friction, gain and rate cap.
      seeds: (B,) the assemblies' seeds (needed by a continuous distribution; the other
        forms give every assembly the same disks and ignore them).
      pressure: (B,) target mean stress p0 / kn of each assembly (default the scene's).
      increment: (B,) strain per step of each assembly (default the scene's).
      damping, tangential_damping: (B,) normal damping ratio and the tangential one as a
        fraction of it (defaults the scene's).
      half_period: (B,) int steps between strain reversals (0: monotonic).
      servo_axes: (B, 2) 1 where a side of a tilted cell is servoed (default: y).
      rates: (B, 3) a strain path's (e_xx, e_yy, g_xy) per step (default 0).
      final_step: (B,) int, the step at which each assembly stops (default -1: never).
      rolling_friction: (B,) mu_r of each assembly in the shear stage (default the scene's;
        compaction: 0, no rolling part); the rolling spring k_r = scene.rolling_stiffness_ratio
        kn, its damping ratio scene.rolling_damping times the normal one.
      modulus, poisson_ratio: (B,) the Hertz law's E (kn / d_small) and nu of each assembly
        (default the scene's; the Hertz law only); rolling_stiffness: (B,) k_r / kn
        (default ``scene.rolling_stiffness_ratio``). Each assembly's time step is checked
        against its own bound.

    Raises:
      ValueError: a stage other than the two, ``seeds`` missing for a continuous
        distribution or not one per assembly.
    """
    dtype = dtype_of(scene)
    friction = np.asarray(friction, np.float64)
    kn = np.asarray(normal_stiffness, np.float64)
    ratio = np.asarray(stiffness_ratio, np.float64)
    b = friction.shape[0]
    if scene.polydisperse and scene.size_distribution != "discrete" and seeds is None:
        raise ValueError(f"make_params: seeds = None is out of range for a "
                         f"{scene.size_distribution} size distribution (allowed: the {b} "
                         "assemblies' seeds, which sample their sizes)")
    if seeds is not None and len(seeds) != b:
        raise ValueError(f"make_params: seeds = {list(seeds)} is out of range (allowed: one "
                         f"seed per assembly, {b})")
    mu_r = per_assembly("rolling_friction", rolling_friction, scene.rolling_friction, b)
    own = law_scenes(scene, b, modulus=modulus, poisson_ratio=poisson_ratio,
                     rolling_stiffness=rolling_stiffness)
    # the compaction's step: the smallest of the assemblies' (one step for the batch)
    compaction_dt = min(sc.compaction_time_step() for sc in own)
    check_time_step(scene, ratio, compaction_dt if stage == "compaction" else scene.dt_ratio,
                    rolling=None if stage == "compaction" else mu_r > 0, scenes=own)
    radius = scene.radii() if seeds is None else scene.batch_radii(seeds)
    mass = scene.density * np.pi * radius**2
    t_c = np.array([scene.time_unit(k) for k in kn])
    dt_ratio, drag, free_rate = scene.dt_ratio, 0.0, 0.0
    p0 = per_assembly("pressure", pressure, scene.pressure, b)
    if stage == "compaction":
        mu_r = np.zeros(b)
        mu = np.full(b, scene.compaction_friction)
        gain, rate = scene.compaction_gain, scene.compaction_max_rate
        dt_ratio = compaction_dt
        drag, free_rate = scene.compaction_drag, scene.compaction_free_rate
    elif stage == "shear":
        # the gain per unit relative error, in proportion to p0: the stress a strain of the
        # cell makes is the contacts' (~ kn), not p0's, so a fixed relative gain would be
        # SERVO_PRESSURE / p0 times faster at a lower p0 and turn the filtered servo into a
        # period-2 oscillation (seen at p0 = 5e-5 kn with both sides servoed); the gain is
        # the scene's at the paper's p0 (a factor of exactly 1 there)
        mu, rate = friction, scene.servo_max_rate
        gain = scene.servo_gain * (p0 / SERVO_PRESSURE)
        drag = scene.shear_drag  # 0 by default: exp(0) = 1 exactly, no drag
    else:
        raise ValueError(f"make_params: stage = {stage!r} is not 'compaction' or 'shear'")

    def arr(x):
        return jnp.asarray(np.broadcast_to(np.asarray(x, np.float64), (b,)).astype(dtype))

    def per_disk(x):  # (N,) the same for every assembly, or (B, N)
        return jnp.asarray(np.broadcast_to(x, (b,) + x.shape[-1:]).astype(dtype))

    zeta = per_assembly("damping", damping, scene.damping_ratio, b)
    zeta_t = per_assembly("tangential_damping", tangential_damping, scene.tangential_damping, b)
    inc = per_assembly("increment", increment, scene.increment, b)
    law = ContactLaw(
        friction=arr(mu), normal_stiffness=arr(kn), tangential_stiffness=arr(kn * ratio),
        normal_damping=arr(zeta), tangential_damping=arr(zeta * zeta_t),
        hertz=arr([sc.hertz_prefactor() for sc in own] * kn),
        mindlin=arr([sc.mindlin_prefactor() for sc in own] * kn),
        rolling_friction=arr(mu_r),
        rolling_stiffness=arr([sc.rolling_stiffness_ratio for sc in own] * kn),
        rolling_damping=arr(zeta * scene.rolling_damping))
    axes = np.broadcast_to(np.asarray([0.0, 1.0] if servo_axes is None else servo_axes,
                                      np.float64), (b, 2))
    path = np.broadcast_to(np.asarray(np.zeros(3) if rates is None else rates, np.float64),
                           (b, 3))
    period = np.broadcast_to(np.asarray(0 if half_period is None else half_period, np.int64),
                             (b,))
    return Params(
        law=law, dt=arr(dt_ratio * t_c), time_unit=arr(t_c),
        increment=arr(inc), pressure_target=arr(p0 * kn),
        gain=arr(gain), max_rate=arr(rate),
        smoothing=arr(min(1.0, dt_ratio / scene.servo_time)),
        radius=per_disk(radius), mass=per_disk(mass),
        inertia=per_disk(scene.inertia_factor * 0.5 * mass * radius**2),
        overlap_limit=arr(scene.overlap_limit),
        affine=arr(1.0 if scene.affine_contact_velocity else 0.0),
        pressure_tolerance=arr(scene.pressure_tolerance),
        kinetic_tolerance=arr(scene.kinetic_tolerance), length_unit=arr(scene.d_small),
        drag=arr(np.exp(-drag * dt_ratio)), free_rate=arr(free_rate),
        spin_drag=arr(np.exp(-drag * dt_ratio)),
        half_period=jnp.asarray(period.astype(np.int32)),
        servo_axes=jnp.asarray(axes.astype(dtype)), rates=jnp.asarray(path.astype(dtype)),
        final_step=jnp.asarray(np.broadcast_to(
            np.asarray(-1 if final_step is None else final_step, np.int64), (b,)).astype(np.int32)))


def init_batch(eng: Engine, position, velocity, spin, box, params: Params, growth: float = 1.0,
               *, spec: neighbors.NeighborSpec | None = None, min_side: float | None = None,
               density: float = 1.0, pairs_per_disk: float = 0.0, tilt=None,
               tilt_ratio: float = 0.0) -> DEMState:
    """A batched :class:`DEMState` from host arrays: (B, N, 2) fractional positions, (B, N, 2)
    velocities, (B, N) spins, (B, 2) sides.

    The lists take ``spec``, or one sized by :func:`granjax.dem.neighbors.stage_spec` for
    the stage's smallest side ``min_side``, largest number density ``density`` (x the
    present one) and ``pairs_per_disk``. Every floating array takes the dtype of
    ``params`` (the scene's). ``tilt`` (B,): the cells' tilts (a tilted engine only; the
    cells of its lists sized for ``tilt_ratio``, the largest |t| / Ly)."""
    dtype = params.dt.dtype
    position = jnp.asarray(np.asarray(position).astype(dtype))
    box = jnp.asarray(np.asarray(box).astype(dtype))
    nbrs, _ = neighbors.allocate_batch(eng.neighbor_fns, position, box, eng.list_radius,
                                       growth=growth, radius=params.radius, skin=eng.skin,
                                       spec=spec, min_side=min_side, density=density,
                                       pairs_per_disk=pairs_per_disk,
                                       tilts=None if tilt is None else np.asarray(tilt),
                                       tilt_ratio=tilt_ratio)
    args = (position, jnp.asarray(np.asarray(velocity).astype(dtype)),
            jnp.asarray(np.asarray(spin).astype(dtype)), box, nbrs, params)
    if tilt is None:
        return eng.init(*args)
    if not eng.tilted:
        raise ValueError(f"init_batch: tilt for the untilted cell control {eng.control!r}")
    return _tilted_init(eng.simulator)(*args, jnp.asarray(np.asarray(tilt), dtype))


@functools.lru_cache(maxsize=16)
def _tilted_init(simulator):
    """``jax.jit(jax.vmap(simulator.init))`` with the tilt argument, once per simulator."""
    return jax.jit(jax.vmap(simulator.init))


def raise_errors(state: DEMState, stage: str) -> None:
    """Raise :class:`DEMError` for the first assembly whose error bits are set."""
    err = np.asarray(state.error)
    bad = np.nonzero(err)[0]
    if bad.size == 0:
        return
    a = int(bad[0])
    bits = int(err[a])
    step = int(np.asarray(state.error_step)[a])
    if bits & integrator.NONFINITE:
        quantity = "state"
        for name in ("position", "velocity", "spin", "force", "torque", "box", "stress",
                     "history"):
            if not np.all(np.isfinite(np.asarray(getattr(state, name)[a]))):
                quantity = name
                break
        raise DEMError(f"{stage}: assembly {a}, step {step}: non-finite {quantity}",
                       assembly=a, step=step, quantity=quantity)
    if bits & integrator.OVERLAP:
        value = float(np.asarray(state.max_overlap)[a])
        raise DEMError(
            f"{stage}: assembly {a}, step {step}: overlap = {value:.4g} of the smaller radius "
            f"exceeds the limit", assembly=a, step=step, quantity="overlap", value=value)
    if bits & integrator.CELL_TOO_SMALL:
        box = np.asarray(state.box)[a].tolist()
        raise DEMError(
            f"{stage}: assembly {a}, step {step}: cell {box} is smaller than twice the "
            f"neighbor-list radius", assembly=a, step=step, quantity="box", value=box)
    raise DEMError(f"{stage}: assembly {a}, step {step}: {integrator.ERROR_NAMES.get(bits, bits)}",
                   assembly=a, step=step, quantity="neighbor list", value=bits)


def _pad(tree, pad: int, frozen: bool = False):
    """Append ``pad`` copies of assembly 0 (marked done, so that they stay frozen)."""
    def one(x):
        return jnp.concatenate([x, jnp.broadcast_to(x[:1], (pad,) + x.shape[1:])])

    out = jax.tree_util.tree_map(one, tree)
    if frozen:
        out = out.set(done=out.done.at[-pad:].set(True))
    return out


def place(eng: Engine, tree, b: int):
    """``tree`` (batched arrays, leading axis ``b``) placed as the compiled chunk takes it: on
    several devices split over them, or (a batch to be padded inside the chunk) replicated on
    all, one placement per batch shape so that the chunk compiles once. Arrays already placed
    so are kept; host arrays and single-device arrays move from the host (no compiled
    slicing); others are resharded on the devices."""
    if len(eng.devices) == 1:
        return tree
    spec = jax.sharding.PartitionSpec("assembly" if b % len(eng.devices) == 0 else None)
    where = jax.sharding.NamedSharding(eng.sharding.mesh, spec)

    def put(x):
        if isinstance(x, jax.Array):
            if x.sharding == where:
                return x
            if len(x.sharding.device_set) > 1:
                return jax.device_put(x, where)
        return jax.device_put(np.asarray(x), where)

    return jax.tree_util.tree_map(put, tree)


def run_chunk(eng: Engine, state: DEMState, params: Params, n_steps: int) -> DEMState:
    """One compiled chunk (``n_steps`` <= ``eng.chunk_length``) on the batch, sharded over
    ``eng.devices`` (:func:`place`): a batch that does not divide is padded with frozen
    copies of assembly 0 inside the compiled chunk, dropped again before it returns (they
    never reach any output)."""
    state, params = place(eng, (state, params), state.position.shape[0])
    new = eng.chunk(state, params, jnp.asarray(n_steps, jnp.int32))
    if jax.process_count() > 1:  # several processes: every one's loop reads the whole batch
        from jax.experimental import multihost_utils

        new = jax.tree_util.tree_map(
            lambda x: jnp.asarray(multihost_utils.process_allgather(x, tiled=True)), new)
    return new


class ChunkSummary(NamedTuple):
    """Host copies (numpy) of the small per-assembly fields after a chunk, fetched in one
    transfer: ``step``, ``done``, ``error`` (B,), ``stress`` (B, 2, 2), ``porosity``,
    ``contacts``, ``kinetic`` (B,), the cell ``box``, ``box0`` (B, 2), ``tilt``, ``tilt0``
    and ``flips`` (B,)."""

    step: np.ndarray
    done: np.ndarray
    error: np.ndarray
    stress: np.ndarray
    porosity: np.ndarray
    contacts: np.ndarray
    kinetic: np.ndarray
    box: np.ndarray
    box0: np.ndarray
    tilt: np.ndarray
    tilt0: np.ndarray
    flips: np.ndarray


def summary_of(state: DEMState) -> ChunkSummary:
    """The :class:`ChunkSummary` of a batched state (one device-to-host transfer)."""
    return ChunkSummary(*jax.device_get((state.step, state.done, state.error, state.stress,
                                         state.porosity, state.contacts, state.kinetic,
                                         state.box, state.box0, state.tilt, state.tilt0,
                                         state.flips)))
