"""One loop for every loading stage: :func:`run` takes a stage, the assemblies and a list of
recorders; :func:`run_until` is the host loop beneath it (and beneath the compaction), and
:func:`advance` one checked chunk.

The recipe of a stage is written here once: the per-assembly parameters
(:func:`granjax.dem.make_params` with the assemblies' values and the stage's), the memoised
engine of the stage's cell control (frictionless where every mu is 0), the stage's start
(the cell at its start is the reference of its strain; steps from 0) and its neighbor lists
sized for its extreme (:meth:`Stage.list_sizing`). The host loop
(:func:`granjax.dem.run_until`) runs compiled chunks that end at every recorder's events;
after each chunk the recorders see the chunk's summary (:mod:`granjax.dem.recorders`).

A run with ``out`` writes what its recorders write there, holding the folder
(:func:`granjax.runs.hold`); ``resume=True`` continues from ``out``'s checkpoint (the stage
and the assemblies' values are in it).
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from granjax import __version__, distributed, runs
from granjax.dem import integrator, lists, neighbors
from granjax.dem.assemblies import Assemblies
from granjax.dem.engine import (
    DEMError,
    Engine,
    engine_for,
    make_params,
    place,
    raise_errors,
    run_chunk,
    summary_of,
)
from granjax.dem.integrator import DEMState, Params, with_rolling
from granjax.dem.scene import Scene
from granjax.dem.stages import Stage, StrainPath, stage_from_json


@dataclasses.dataclass(frozen=True)
class Run:
    """What the recorders of one run see (host values; fixed for the run).

    Attributes:
      scene, stage: the scene and the stage.
      assemblies: the :class:`Assemblies` at the start (seeds, per-assembly values).
      params: the batched :class:`Params` (device); host_params: its host copy.
      increments: (B,) per-step increments; final_steps: (B,) each assembly's last step.
      start, stop: the loop steps of this call.
      inertial: (B,) inertial numbers I = (increment / dt) d_mean sqrt(rho / p0).
      out: the run folder (or None); writes: whether this process writes it.
      resume: the run continues from a checkpoint; resumed_history: its history rows.
      info: the checkpoint record.
      version: the toolkit's version.
    """

    scene: Scene
    stage: Stage
    assemblies: Assemblies
    params: Params
    host_params: Params
    increments: np.ndarray
    final_steps: np.ndarray
    start: int
    stop: int
    inertial: np.ndarray
    out: Path | None
    writes: bool
    resume: bool
    resumed_history: np.ndarray | None
    info: dict
    version: str = __version__

    @property
    def size(self) -> int:
        return len(self.assemblies.seeds)


class RunResult(NamedTuple):
    """What :func:`run` returns: the final :class:`Assemblies`, the loop step reached, the
    :class:`Run` record and the recorders (their ``rows``, ``taken`` ...)."""

    assemblies: Assemblies
    step: int
    run: Run
    recorders: tuple


def _checked(eng: Engine, state: DEMState, new: DEMState, params: Params, n_steps: int,
             stage: str, max_reallocations: int, growth_factor: float, radius=None):
    """``new`` (the chunk run from ``state``) once its error bits are read: an overflow is
    fixed by regrowing the lists from ``state`` (pairs filtered by ``radius``, default
    ``params.radius``) and running the chunk again; any other error raises. Returns (new,
    its summary)."""
    radius = params.radius if radius is None else radius
    growth = 1.0
    for attempt in range(max_reallocations + 1):
        summary = summary_of(new)
        err = summary.error
        overflow = (err & integrator.NEIGHBOR_OVERFLOW) != 0
        if not overflow.any():
            if err.any():
                raise_errors(new, stage)
            return new, summary
        other = (err & ~integrator.NEIGHBOR_OVERFLOW) != 0
        if other.any():
            bits = jax.numpy.asarray(err & ~integrator.NEIGHBOR_OVERFLOW)
            raise_errors(new.set(error=bits), stage)
        if attempt == max_reallocations:
            break
        code = int(np.bitwise_or.reduce(neighbors.overflow_code(new.neighbors)))
        growth *= growth_factor
        state = lists.regrow(eng, state, code, attempt, growth, radius)
        new = run_chunk(eng, state, params, n_steps)
    a = int(np.nonzero(overflow)[0][0])
    step = int(np.asarray(new.error_step)[a])
    code = int(neighbors.overflow_code(new.neighbors)[a])
    raise DEMError(
        f"{stage}: assembly {a}, step {step}: neighbor-list overflow (jax-md code {code}) "
        f"not fixed by {max_reallocations} reallocations", assembly=a, step=step,
        quantity="neighbor list", value=code)


def advance(eng: Engine, state: DEMState, params: Params, n_steps: int, *, stage: str,
            max_reallocations: int = 6, growth_factor: float = 1.5) -> DEMState:
    """Advance the batch by ``n_steps`` (<= the chunk length), fixing overflows on the host.

    An overflowed list is regrown from the chunk's start and the chunk run again: the
    capacities up the ladder of :func:`granjax.dem.neighbors.rung` (x ``growth_factor``
    per try on what the state needs now), the cells for a 10 % smaller side per try after
    CELL_SIZE_TOO_SMALL, else the same cells. Each new shape compiles the chunk once per
    process.

    Raises:
      DEMError: on any error bit, or an overflow that remains after ``max_reallocations``.
    """
    new = run_chunk(eng, state, params, n_steps)
    return _checked(eng, state, new, params, n_steps, stage, max_reallocations,
                    growth_factor)[0]


def run_until(eng: Engine, state: DEMState, params: Params, stop: int, *, stage: str,
              start: int = 0, events: Sequence[int] = (), on_chunk=None, progress=None,
              max_reallocations: int = 6, growth_factor: float = 1.5) -> tuple[DEMState, int]:
    """The host loop shared by every stage: advance the batch from loop step ``start`` to
    ``stop`` in compiled chunks that end at every step of ``events`` (and at least every
    ``eng.chunk_length`` steps), keeping the engine busy.

    After each chunk the host reads one :class:`ChunkSummary` (fixing overflows as
    :func:`advance`), dispatches the next chunk (JAX's asynchronous dispatch: it runs while
    the host works), then calls ``on_chunk(k, state, summary)`` with the loop step ``k``
    reached; a true return value stops the loop there (the chunk in flight is dropped).

    Args:
      eng, state, params: the engine and the batch.
      stop: the loop step to reach; start: the loop step of ``state``.
      stage: the name used in errors.
      events: loop steps at which a chunk must end (records, snapshots).
      on_chunk: ``(k, state, summary) -> bool | None``, host work between chunks.
      progress: a tqdm-like bar (``update(n)``), or None.
      max_reallocations, growth_factor: as :func:`advance`.

    Returns:
      (the state at the last step reached, that loop step).

    Raises:
      DEMError: as :func:`advance`.
    """
    marks = sorted({int(e) for e in events if start < int(e) < stop})

    def next_end(k):
        end = min(stop, k + eng.chunk_length)
        i = bisect.bisect_right(marks, k)
        return min(end, marks[i]) if i < len(marks) else end

    k = int(start)
    if k >= stop:
        return state, k
    radius = params.radius  # as given: host-readable on every process (reallocations)
    params = place(eng, params, state.position.shape[0])  # once, not every chunk
    end = next_end(k)
    pending = run_chunk(eng, state, params, end - k)
    while True:
        new, summary = _checked(eng, state, pending, params, end - k, stage,
                                max_reallocations, growth_factor, radius)
        n_done, k, state = end - k, end, new
        if k < stop:  # the next chunk runs while the host writes this one's outputs
            end = next_end(k)
            pending = run_chunk(eng, state, params, end - k)
        if progress is not None:
            progress.update(n_done)
        if on_chunk is not None and on_chunk(k, state, summary):
            return state, k
        if k >= stop:
            return state, k


def inertial_numbers(scene: Scene, increments, normal_stiffness, pressure) -> np.ndarray:
    """(B,) I = (increment / dt) d_mean sqrt(rho / p0), p0 = pressure kn (DESIGN.md), with
    |increment| the stage's strain per step."""
    inc = np.abs(np.asarray(increments, np.float64))
    kn = np.asarray(normal_stiffness, np.float64)
    p = np.asarray(pressure, np.float64) * kn
    dt = np.array([scene.dt(float(k)) for k in kn])
    return inc / dt * scene.mean_diameter * np.sqrt(scene.density / p)


def _info(scene, stage, asm) -> dict:
    return {
        "scene": scene.to_json(), "stage": stage.to_json(), "seeds": list(asm.seeds),
        "friction": np.asarray(asm.friction).tolist(),
        "normal_stiffness": np.asarray(asm.normal_stiffness).tolist(),
        "stiffness_ratio": np.asarray(asm.stiffness_ratio).tolist(),
        "compaction_steps": np.asarray(asm.compaction_steps).tolist(),
        "pressure": np.asarray(asm.pressure).tolist(),
        "damping": np.asarray(asm.damping).tolist(),
        "tangential_damping": np.asarray(asm.tangential_damping).tolist(),
        "rolling_friction": np.asarray(asm.rolling_friction).tolist(),
        **{k: np.asarray(getattr(asm, k)).tolist() for k in ("modulus", "poisson_ratio",
                                                             "rolling_stiffness")
           if getattr(asm, k) is not None},
        "version": __version__,
    }


def prepare(stage: Stage, asm: Assemblies, *, chunk_length: int = 256,
            devices: int | None = None, layout: str = "auto", force_rebuild: bool = False):
    """The stage's recipe on a batch: (engine, params, state at the stage's start with its
    lists sized, per-assembly increments (B,), final steps (B,)).

    The state's cell becomes the stage's reference (box0, tilt0), its steps 0."""
    scene = asm.scene
    b = asm.size
    if not stage.tilted and np.any(np.asarray(asm.state.tilt) != 0):
        raise ValueError(f"{stage.name}: the assemblies' cells are tilted (t = "
                         f"{np.asarray(asm.state.tilt).tolist()}; allowed: untilted cells, or "
                         "a simple-shear or strain-path stage)")
    kwargs = stage.params(scene, b)
    inc = np.asarray(kwargs["increment"], np.float64)
    final = stage.final_steps(inc)
    if np.any(final < 1):
        raise ValueError(f"{stage.name}: the strain is below one increment for assemblies "
                         f"{np.nonzero(final < 1)[0].tolist()} (allowed: >= one step)")
    params = make_params(scene, **asm.loading(), stage="shear", final_step=final,
                                **kwargs)
    eng = engine_for(scene, stage.control, force_rebuild=force_rebuild,
                            chunk_length=chunk_length, devices=devices, layout=layout,
                            frictionless=not stage.frictional(asm.friction),
                            rolling=asm.rolling)
    st = with_rolling(asm.state, asm.rolling)
    zeros = np.zeros(b, np.int32)
    st = st.set(box0=st.box, step=zeros, done=np.zeros(b, bool), tilt0=st.tilt,
                flips=zeros)
    sizing = stage.list_sizing(np.asarray(st.box, np.float64), inc)
    st = lists.reallocate(eng, st, radius=params.radius, **sizing)
    return eng, params, st, inc, final


def _resumed(stage, out: Path):
    """(stage, Assemblies, params, state, loop step, history rows, checkpoint info) of a run
    folder's checkpoint."""
    from granjax.dem import checkpoint

    def read():
        if not ((out / runs.CHECKPOINT).exists() or (out / runs.CHECKPOINT_PREVIOUS).exists()):
            raise ValueError(f"run: resume=True but {out / runs.CHECKPOINT} does not exist")
        return checkpoint.read_run_arrays(out)

    # the writer reads the folder, every process builds the checkpoint from its arrays
    path, arrays, history = distributed.from_writer(read)
    ckpt = checkpoint.read(path, arrays)
    info = ckpt.info
    saved_stage = stage_from_json(info["stage"]) if "stage" in info else None
    if stage is None:
        stage = saved_stage
    elif saved_stage is not None and type(stage) is not type(saved_stage):
        raise runs.CheckpointError(f"{path}: the checkpoint is of a {saved_stage.name} stage "
                                   f"(the run asks for {stage.name})", path)
    if stage is None:
        raise ValueError("run: the checkpoint names no stage; give one")
    scene = Scene.from_json(info["scene"])
    b = len(info["seeds"])
    opt = {k: np.asarray(info[k]) for k in ("pressure", "damping", "tangential_damping",
                                            "rolling_friction", "modulus", "poisson_ratio",
                                            "rolling_stiffness") if k in info}
    asm = Assemblies(scene, tuple(info["seeds"]), ckpt.state, np.asarray(info["friction"]),
                     np.asarray(info["normal_stiffness"]), np.asarray(info["stiffness_ratio"]),
                     np.asarray(info["compaction_steps"]), **opt)
    loop_step = int(info.get("loop_step", int(np.asarray(ckpt.state.step)[0])))
    params = ckpt.params
    final = np.asarray(params.final_step).astype(np.int64)
    kwargs = stage.params(scene, b)
    inc = np.asarray(kwargs["increment"], np.float64)
    want = stage.final_steps(inc)
    if np.any(final < 0) or not np.array_equal(final, want):
        # a checkpoint from before per-assembly final steps, or a longer run asked for
        params = params._replace(final_step=jax.numpy.asarray(want.astype(np.int32)))
        ckpt_state = ckpt.state.set(done=np.asarray(ckpt.state.step) >= want)
    else:
        ckpt_state = ckpt.state
    return stage, asm, params, ckpt_state, loop_step, history, inc, want, path


def run(stage: Stage | None, assemblies: Assemblies | None,
        recorders: Sequence = (), *, out: str | Path | None = None, resume: bool = False,
        chunk_length: int = 256, devices: int | None = None, layout: str = "auto",
        force_rebuild: bool = False, stop_after_steps: int | None = None) -> RunResult:
    """Run a loading stage on a batch, with recorders beside the loop.

    Args:
      stage: a stage of :mod:`granjax.dem.stages` (:class:`~granjax.dem.Biaxial`,
        :class:`~granjax.dem.SimpleShear`, :class:`~granjax.dem.Isotropic`,
        :class:`~granjax.dem.StrainPath`); None with ``resume`` (the checkpoint's).
      assemblies: the batch (:class:`Assemblies`, e.g. from :func:`granjax.dem.compact` or
        :func:`granjax.dem.assemblies.from_snapshots`); None with ``resume``.
      recorders: :mod:`granjax.dem.recorders` objects (or any with their methods), called
        in this order after every chunk.
      out: the run folder the recorders write (None: nothing is written).
      resume: continue from ``out``'s checkpoint.
      chunk_length: steps per compiled chunk; devices, layout: see
        :func:`granjax.dem.engine_for`; force_rebuild: rebuild the lists every step (tests).
      stop_after_steps: stop after this many steps of this call, as if interrupted (tests
        of resume; the checkpoint is written).

    Returns:
      :class:`RunResult`.

    Raises:
      ValueError: bad arguments (before anything is compiled or written).
      DEMError: a loud failure (what was written before stays valid).
    """
    from granjax.dem.stages import Compaction

    if isinstance(stage, Compaction):
        raise ValueError("run: stage = Compaction() starts from mixtures, not a packing "
                         "(allowed: compact it with granjax.dem.compact)")
    if stage is not None and not isinstance(stage, Stage):
        raise ValueError(f"run: stage = {stage!r} is out of range (allowed: a stage of "
                         "granjax.dem.stages)")
    out = None if out is None else Path(out)
    if resume and out is None:
        raise ValueError("run: resume=True needs out (the folder with checkpoint.npz)")
    if not resume and assemblies is None:
        raise ValueError("run: assemblies is None (give Assemblies, or resume=True)")
    if not resume and stage is None:
        raise ValueError("run: stage is None (give a stage, or resume=True)")
    writes = out is not None and distributed.is_writer()
    with contextlib.ExitStack() as stack:
        distributed.from_writer(lambda: stack.enter_context(runs.hold(out)) and None
                                if writes else None)
        return _run(stage, assemblies, tuple(recorders), out=out, resume=resume,
                    chunk_length=chunk_length, devices=devices, layout=layout,
                    force_rebuild=force_rebuild, stop_after_steps=stop_after_steps,
                    writes=writes)


def _run(stage, asm, recorders, *, out, resume, chunk_length, devices, layout, force_rebuild,
         stop_after_steps, writes):
    history = None
    if resume:
        stage, asm, params, st, k0, history, inc, final, path = _resumed(stage, out)
        eng = engine_for(asm.scene, stage.control, force_rebuild=force_rebuild,
                                chunk_length=chunk_length, devices=devices, layout=layout,
                                frictionless=not stage.frictional(asm.friction),
                                rolling=asm.rolling)
        st = with_rolling(st, asm.rolling)
        if int(np.max(final)) < k0:
            raise ValueError(f"run: the stage ends at step {int(np.max(final))}, below the "
                             f"checkpoint's {k0}")
    else:
        eng, params, st, inc, final = prepare(stage, asm, chunk_length=chunk_length,
                                              devices=devices, layout=layout,
                                              force_rebuild=force_rebuild)
        k0 = 0
    scene = asm.scene
    stop = int(np.max(final))
    if stop_after_steps is not None:
        stop = min(stop, k0 + int(stop_after_steps))
    record = Run(scene=scene, stage=stage, assemblies=asm, params=params,
                 host_params=jax.device_get(params), increments=inc, final_steps=final,
                 start=k0, stop=stop,
                 inertial=inertial_numbers(scene, inc, asm.normal_stiffness, asm.pressure),
                 out=out, writes=writes, resume=resume, resumed_history=history,
                 info=_info(scene, stage, asm))
    events = set()
    for r in recorders:
        events.update(int(e) for e in getattr(r, "events", lambda run: ())(record))
    segments = stage.ends()[:-1] if isinstance(stage, StrainPath) else []
    events.update(segments)
    summary = summary_of(st)
    opened = []
    k, completed, halted = k0, False, [False]

    def on_chunk(k, state_now, summary):
        for r in recorders:
            if hasattr(r, "chunk") and r.chunk(record, k, state_now, summary):
                halted[0] = True
        return halted[0]

    try:
        for r in recorders:
            if hasattr(r, "open"):
                r.open(record, st, summary)
            opened.append(r)
        for end in sorted({e for e in segments if k0 < e < stop} | {stop}):
            if isinstance(stage, StrainPath):
                seg = int(np.searchsorted(stage.ends(), k, side="right"))
                params = _with_segment(params, stage, seg, asm.size)
            st, reached = run_until(eng, st, params, end, stage=stage.name, start=k,
                                           events=sorted(events), on_chunk=on_chunk)
            k = reached
            if halted[0]:  # a recorder stopped the run
                break
        completed = True
    finally:
        for r in reversed(opened):
            if hasattr(r, "close"):
                # the state only after a clean end (a checkpoint of it is then written)
                r.close(record, k, st if completed else None)
    # the final state free to go on (each assembly was frozen at its own final step)
    st = st.set(done=jax.numpy.zeros_like(st.done))
    return RunResult(dataclasses.replace(asm, state=st), k, record, recorders)


def _with_segment(params: Params, stage: StrainPath, seg: int, b: int) -> Params:
    """``params`` with segment ``seg``'s servo axes and rates."""
    kw = stage.segment_params(seg, b)
    dtype = params.dt.dtype
    return params._replace(
        servo_axes=jax.numpy.asarray(np.broadcast_to(np.asarray(kw["servo_axes"]),
                                                     (b, 2)).astype(dtype)),
        rates=jax.numpy.asarray(np.asarray(kw["rates"]).astype(dtype)))


__all__ = ["Run", "RunResult", "advance", "inertial_numbers", "prepare", "run", "run_until"]
