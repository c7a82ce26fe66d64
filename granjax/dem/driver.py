"""The batch driver: parameters, compiled chunks, the host loop, loud failures, checkpoints.

A chunk is one jit-compiled call of at most ``chunk_length`` steps; the number of steps it
takes is a traced argument (a loop's trip count), so one compiled chunk serves every stretch
between events (snapshots, records, checkpoints). The batch is sharded over the engine's
devices (``shard_map`` over a 1-D mesh); on each device the assemblies run one after the
other (layout ``"map"``, the CPU default) or step together (``"vmap"``). After
each chunk the host reads the error bits: a neighbor-list overflow is fixed by reallocating
from the chunk's start with larger capacities and running the chunk again; any other error,
or an overflow that stays after ``max_reallocations`` tries, raises :class:`DEMError` naming
the assembly, the step and the quantity.

Compiled chunks are memoised per static configuration (:func:`engine`), so that the CLI, the
notebooks and the tests that use the same configuration compile once.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from granjax import io
from granjax.dem import integrator, neighbors
from granjax.dem.contact import ContactLaw
from granjax.dem.integrator import DEMState, Params
from granjax.dem.scene import ACCURACY_LIMIT, Scene, TimeStepBiasWarning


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

    @property
    def sharding(self):
        """The NamedSharding of a batched array (leading assembly axis split over devices)."""
        mesh = jax.sharding.Mesh(np.asarray(self.devices), ("assembly",))
        return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("assembly"))


@functools.lru_cache(maxsize=8)
def _space(list_radius: float):
    """One periodic space and one jax-md ``neighbor_list`` object per list radius, shared by
    every engine (a list's static update function then matches whichever engine steps it)."""
    displacement_fn, _ = neighbors.make_space()
    return displacement_fn, neighbors.make_neighbor_fns(displacement_fn, list_radius)


LAYOUTS = ("auto", "map", "vmap")


def default_devices(devices: int | None = None) -> tuple:
    """The first ``devices`` of ``jax.devices()`` (all of them if None).

    On CPU, JAX sees one device unless ``XLA_FLAGS`` holds
    ``--xla_force_host_platform_device_count=N`` before JAX starts (``granjax shear`` sets it
    to the number of cores); with several hosts, ``jax.distributed.initialize()`` first.
    """
    every = tuple(jax.devices())
    if devices is None:
        return every
    if not 1 <= int(devices) <= len(every):
        raise ValueError(f"devices = {devices} is out of range (allowed: 1 .. {len(every)}, "
                         f"the devices JAX sees)")
    return every[:int(devices)]


@functools.lru_cache(maxsize=32)
def engine(cutoff: float, skin: float, control: str, compaction: bool = False,
           force_rebuild: bool = False, chunk_length: int = 256, devices: int | None = None,
           layout: str = "auto") -> Engine:
    """The memoised engine of one static configuration.

    Args:
      cutoff, skin, control, compaction, force_rebuild: as
        :func:`granjax.dem.integrator.make_simulator`.
      chunk_length: the most steps of one compiled call.
      devices: shard the batch over the first ``devices`` JAX devices (None: all).
      layout: ``"map"``, ``"vmap"`` or ``"auto"`` (``"map"`` on CPU, ``"vmap"`` elsewhere),
        see :class:`Engine`.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r} is not one of {LAYOUTS}")
    devs = default_devices(devices)
    if layout == "auto":
        layout = "map" if devs[0].platform == "cpu" else "vmap"
    displacement_fn, neighbor_fns = _space(cutoff + skin)
    list_radius = cutoff + skin
    sim = integrator.make_simulator(
        cutoff, skin, control, force_rebuild=force_rebuild, compaction=compaction,
        displacement_fn=displacement_fn, neighbor_fns=neighbor_fns)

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
                  chunk_length, devs, layout)


def engine_for(scene: Scene, control: str, compaction: bool = False,
               force_rebuild: bool = False, chunk_length: int = 256,
               devices: int | None = None, layout: str = "auto") -> Engine:
    return engine(float(scene.cutoff), float(scene.skin), control, compaction, force_rebuild,
                  int(chunk_length), None if devices is None else int(devices), layout)


def dtype_of(scene: Scene):
    if scene.dtype == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "Scene: dtype = 'float64' needs jax_enable_x64 (jax.config.update('jax_enable_x64', "
            "True) before any JAX array is made), or use dtype='float32'")
    return jnp.float64 if scene.dtype == "float64" else jnp.float32


def _per_assembly(name: str, value, default: float, b: int) -> np.ndarray:
    if value is None:
        return np.full(b, float(default))
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.size == 1:
        arr = np.full(b, float(arr[0]))
    if arr.shape != (b,):
        raise ValueError(f"{name}: {arr.size} values for {b} assemblies")
    return arr


def check_time_step(scene: Scene, stiffness_ratio: np.ndarray) -> None:
    """Loud failure for a time step above the stability limit (per assembly, step 0), and a
    :class:`~granjax.dem.scene.TimeStepBiasWarning` for one above
    :data:`~granjax.dem.scene.ACCURACY_LIMIT` (stable, but its statistics measurably biased).
    """
    for a, ratio in enumerate(np.asarray(stiffness_ratio)):
        limit = scene.stability_limit(float(ratio))
        if scene.dt_ratio > limit:
            raise DEMError(
                f"assembly {a}, step 0: time step dt = {scene.dt_ratio} t_c is above the "
                f"stability limit {limit:.4f} t_c (kt/kn = {ratio})",
                assembly=a, step=0, quantity="dt", value=scene.dt_ratio)
    if scene.dt_ratio > ACCURACY_LIMIT:
        warnings.warn(TimeStepBiasWarning(
            f"time step dt = {scene.dt_ratio} t_c is stable but above {ACCURACY_LIMIT} t_c, "
            "where the critical-state statistics are measurably biased (dt 0.4 t_c: n̄ +0.22 "
            "at the paper increment's inertial number, results/speed_accuracy); use "
            f"dt_ratio <= {ACCURACY_LIMIT} for measurements"), stacklevel=3)


def make_params(scene: Scene, *, friction, normal_stiffness, stiffness_ratio,
                stage: str) -> Params:
    """Batched :class:`Params` (leading assembly axis) for a stage ("compaction" or "shear").

    Args:
      scene: the scene.
      friction, normal_stiffness, stiffness_ratio: (B,) per assembly.
      stage: "compaction" uses the scene's compaction friction, gain and rate cap.
    """
    dtype = dtype_of(scene)
    friction = np.asarray(friction, np.float64)
    kn = np.asarray(normal_stiffness, np.float64)
    ratio = np.asarray(stiffness_ratio, np.float64)
    b = friction.shape[0]
    check_time_step(scene, ratio)
    radius = scene.radii()
    mass = scene.density * np.pi * radius**2
    t_c = np.array([scene.time_unit(k) for k in kn])
    if stage == "compaction":
        mu = np.full(b, scene.compaction_friction)
        gain, rate = scene.compaction_gain, scene.compaction_max_rate
    elif stage == "shear":
        mu, gain, rate = friction, scene.servo_gain, scene.servo_max_rate
    else:
        raise ValueError(f"stage={stage!r}")

    def arr(x):
        return jnp.asarray(np.broadcast_to(np.asarray(x, np.float64), (b,)), dtype)

    def per_disk(x):
        return jnp.asarray(np.broadcast_to(x, (b,) + x.shape), dtype)

    law = ContactLaw(
        friction=arr(mu), normal_stiffness=arr(kn), tangential_stiffness=arr(kn * ratio),
        normal_damping=arr(scene.damping_ratio),
        tangential_damping=arr(scene.damping_ratio * scene.tangential_damping))
    return Params(
        law=law, dt=arr(scene.dt_ratio * t_c), time_unit=arr(t_c),
        increment=arr(scene.increment), pressure_target=arr(scene.pressure * kn),
        gain=arr(gain), max_rate=arr(rate),
        smoothing=arr(min(1.0, scene.dt_ratio / scene.servo_time)),
        radius=per_disk(radius), mass=per_disk(mass),
        inertia=per_disk(0.5 * mass * radius**2), overlap_limit=arr(scene.overlap_limit),
        affine=arr(1.0 if scene.affine_contact_velocity else 0.0),
        pressure_tolerance=arr(scene.pressure_tolerance),
        kinetic_tolerance=arr(scene.kinetic_tolerance), length_unit=arr(scene.d_small))


def init_batch(eng: Engine, position, velocity, spin, box, params: Params, growth: float = 1.0):
    """A batched :class:`DEMState` from host arrays (B, N, 2) fractional positions etc.

    Every floating array takes the dtype of ``params`` (the scene's)."""
    dtype = params.dt.dtype
    position = jnp.asarray(position, dtype)
    box = jnp.asarray(box, dtype)
    nbrs, _ = neighbors.allocate_batch(eng.neighbor_fns, position, box, eng.list_radius,
                                       growth=growth, radius=params.radius, skin=eng.skin)
    return jax.jit(jax.vmap(eng.simulator.init))(
        position, jnp.asarray(velocity, dtype), jnp.asarray(spin, dtype), box, nbrs, params)


def reallocate(eng: Engine, state: DEMState, growth: float, spec=None,
               margin: float = 0.1, radius=None) -> DEMState:
    """New neighbor lists (capacities x ``growth``, cells sized for a cell side smaller by
    ``margin``) with the per-pair arrays carried over; with ``radius`` (B, N), only the
    pairs of :func:`granjax.dem.neighbors.pair_filter` are kept (as every step's rebuild
    does), else every pair within the list radius."""
    nbrs, _ = neighbors.allocate_batch(eng.neighbor_fns, state.position, state.box,
                                       eng.list_radius, growth=growth, margin=margin,
                                       spec=spec, radius=radius, skin=eng.skin)
    n = state.position.shape[1]
    carry = jax.jit(jax.vmap(lambda oi, ov, ni: neighbors.carry_history(oi, ov, ni, n)))
    old = state.neighbors.idx
    return state.set(
        neighbors=nbrs,
        history=carry(old, state.history, nbrs.idx),
        normal_force=carry(old, state.normal_force, nbrs.idx),
        tangential_force=carry(old, state.tangential_force, nbrs.idx),
        reference_box=state.box,
        rebuilds=state.rebuilds + 1,
    )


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


def run_chunk(eng: Engine, state: DEMState, params: Params, n_steps: int) -> DEMState:
    """One compiled chunk (``n_steps`` <= ``eng.chunk_length``) on the batch, sharded over
    ``eng.devices``: a batch that does not divide is padded with frozen copies of assembly 0
    inside the compiled chunk, dropped again before it returns (they never reach any
    output)."""
    b = state.position.shape[0]
    if len(eng.devices) > 1:
        # one placement per batch shape, so that the chunk compiles once: split over the
        # devices, or (a batch to be padded inside the chunk) replicated on all of them
        spec = jax.sharding.PartitionSpec("assembly" if b % len(eng.devices) == 0 else None)
        place = jax.sharding.NamedSharding(eng.sharding.mesh, spec)
        state, params = jax.device_put((state, params), place)
    new = eng.chunk(state, params, jnp.asarray(n_steps, jnp.int32))
    if jax.process_count() > 1:  # several hosts: every host's loop reads the whole batch
        from jax.experimental import multihost_utils

        new = jax.tree_util.tree_map(
            lambda x: jnp.asarray(multihost_utils.process_allgather(x, tiled=True)), new)
    return new


def advance(eng: Engine, state: DEMState, params: Params, n_steps: int, *, stage: str,
            max_reallocations: int = 6, growth_factor: float = 1.5) -> DEMState:
    """Advance the batch by ``n_steps`` (<= the chunk length), fixing overflows on the host.

    Raises:
      DEMError: on any error bit, or an overflow that remains after ``max_reallocations``.
    """
    growth = 1.0
    for attempt in range(max_reallocations + 1):
        new = run_chunk(eng, state, params, n_steps)
        err = np.asarray(new.error)
        overflow = (err & integrator.NEIGHBOR_OVERFLOW) != 0
        if not overflow.any():
            raise_errors(new, stage)
            return new
        other = (err & ~integrator.NEIGHBOR_OVERFLOW) != 0
        if other.any():
            raise_errors(new.set(error=jnp.asarray(err & ~integrator.NEIGHBOR_OVERFLOW)), stage)
        code = np.bitwise_or.reduce(neighbors.overflow_code(new.neighbors))
        if code & 3:  # list or cell-list capacity: grow; CELL_SIZE_TOO_SMALL alone: resize
            growth *= growth_factor
        # a cell that shrinks past the margin within one chunk: leave more room next time
        state = reallocate(eng, state, growth, margin=min(0.5, 0.1 * (attempt + 1)),
                           radius=params.radius)
    a = int(np.nonzero(overflow)[0][0])
    step = int(np.asarray(new.error_step)[a])
    code = int(neighbors.overflow_code(new.neighbors)[a])
    raise DEMError(
        f"{stage}: assembly {a}, step {step}: neighbor-list overflow (jax-md code {code}) "
        f"not fixed by {max_reallocations} reallocations", assembly=a, step=step,
        quantity="neighbor list", value=code)


# -- checkpoints -------------------------------------------------------------------------------

_STATE_FIELDS = tuple(f for f in DEMState.__dataclass_fields__ if f != "neighbors")


def checkpoint_arrays(state: DEMState, params: Params) -> dict[str, np.ndarray]:
    """Everything the next step depends on, as host arrays (names -> arrays)."""
    out = {f"state.{f}": np.asarray(getattr(state, f)) for f in _STATE_FIELDS}
    out["nbrs.idx"] = np.asarray(state.neighbors.idx)
    out["nbrs.reference_position"] = np.asarray(state.neighbors.reference_position)
    out["nbrs.error"] = np.asarray(state.neighbors.error.code)
    for f in Params._fields:
        if f != "law":
            out[f"params.{f}"] = np.asarray(getattr(params, f))
    for f in ContactLaw._fields:
        out[f"law.{f}"] = np.asarray(getattr(params.law, f))
    spec = neighbors.spec_of(jax.tree_util.tree_map(lambda x: x[0], state.neighbors))
    out["nbrs.spec"] = np.asarray(json.dumps(spec._asdict()))
    return out


def write_checkpoint(path, state: DEMState, params: Params, info: dict,
                     extra: dict[str, np.ndarray] | None = None):
    """Atomic checkpoint: state, params, neighbor list and its spec, ``info`` (JSON)."""
    arrays = checkpoint_arrays(state, params)
    arrays["info"] = np.asarray(json.dumps(info))
    for k, v in (extra or {}).items():
        arrays[f"extra.{k}"] = np.asarray(v)
    return io.atomic_savez(path, arrays)


def read_checkpoint(path, eng: Engine):
    """Inverse of :func:`write_checkpoint`: (state, params, info, extra)."""
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    spec = neighbors.NeighborSpec(**json.loads(str(data["nbrs.spec"])))
    law = ContactLaw(**{f: jnp.asarray(data[f"law.{f}"]) for f in ContactLaw._fields})
    params = Params(law=law, **{f: jnp.asarray(data[f"params.{f}"])
                                for f in Params._fields if f != "law"})
    position = data["state.position"]
    nbrs = neighbors.restore(eng.neighbor_fns, position, eng.list_radius, spec,
                             data["nbrs.idx"], data["nbrs.reference_position"])
    nbrs = dataclasses.replace(
        nbrs, error=dataclasses.replace(nbrs.error, code=jnp.asarray(data["nbrs.error"])))
    state = DEMState(neighbors=nbrs, **{f: jnp.asarray(data[f"state.{f}"])
                                        for f in _STATE_FIELDS})
    info = json.loads(str(data["info"]))
    extra = {k[len("extra."):]: v for k, v in data.items() if k.startswith("extra.")}
    return state, params, info, extra
