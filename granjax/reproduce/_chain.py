"""The DEM side of ``granjax reproduce``: a plan of runs, its cost, and the resumable stages.

Stages (each writes under ``DIR`` and is skipped by ``resume=True`` once finished):

1. ``compaction``: the packings (seeds 0 … P − 1) are compacted in chunks of at most
   ``chunk`` assemblies; right after each chunk, every shear run (or run part) that uses its
   packings is initialised on disk (``DIR/runs/<run>/part_NNN/checkpoint.npz`` at strain 0,
   written by :func:`granjax.dem.shear` with ``stop_after_steps=0``), so the packings are
   never held only in memory. Marker: ``DIR/compaction/chunk_NNN.json`` (the packings'
   summary).
2. one stage per run part: :func:`granjax.dem.shear` with ``resume=True`` to the final
   strain (an interrupted part continues from its last checkpoint). Marker:
   ``part_NNN/done.json``; a part that fails loudly (:class:`granjax.dem.DEMError`) leaves
   ``part_NNN/failed.json`` and the chain goes on (the main run's failure stops it).
3. ``merge``: the parts of a run are joined into ``DIR/runs/<run>/history.csv`` and
   ``DIR/runs/<run>/snapshots/`` (hard links), the layout of one :func:`granjax.dem.shear`
   folder, with assemblies renumbered in plan order (:func:`granjax.runs.merge`).

With several processes (:mod:`granjax.distributed`, started before): every process runs the
compaction and shear calls (each batch sharded over all of them), process 0 alone reads and
writes ``DIR`` (markers, checkpoints, snapshots, the merge) and decides which stages are
finished, for all (:func:`granjax.distributed.from_writer`); :func:`start` records the plan,
:func:`end_processes` ends the processes' collaboration after the DEM.

Runs: ``main`` (the scale's assemblies at its increment, μ = 0.5; or an existing shear folder
given as ``main_run``), ``sweep`` (the friction sweep: ONE batch, ``sweep_assemblies``
packings repeated once per μ of ``Scale.friction_sweep``, via ``Assemblies.select`` and
``Assemblies.with_friction``), and ``limit_<increment>`` (the inertial-number series:
``limit_assemblies`` packings at each increment of ``Scale.limit_increments`` other than the
main run's). The sweep and the series reuse the first packings of the main run.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from granjax import distributed
from granjax.runs import CHECKPOINT, HISTORY, MERGED, SNAPSHOTS, WINDOW, merge, read_run_info
from granjax.scales import Scale

#: Compaction steps of one batch, for the cost estimate: the slowest assembly of each phase
#: sets it (the fast protocol, 8 x 676 disks, seeds 0-7: 16,880-28,243 steps per packing;
#: larger batches wait longer).
COMPACTION_STEPS = 40_000
#: Particle-steps per second assumed by the estimate: ``granjax shear`` at batch 8 or more on
#: two host devices of a 2-core machine, snapshots and records included (1.6-1.7e7 measured in
#: both scales' shear stages, BENCHMARKS.md); a little below it, for the batches of 2 and the
#: analysis. Override with ``rate=`` (``--rate``).
RATE = 1.5e7
DISKS = 676


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One shear run of the plan.

    Attributes:
      name: folder name under ``DIR/runs`` ("main", "sweep", "limit_2e-05").
      packings: (B,) indices of the compacted packings (seeds), in assembly order.
      friction: (B,) shear-stage μ of each assembly.
      increment: strain per step.
      snapshots: snapshot strains.
      external: an existing shear folder used as this run (nothing is simulated).
    """

    name: str
    packings: tuple[int, ...]
    friction: tuple[float, ...]
    increment: float
    snapshots: tuple[float, ...]
    external: str | None = None

    @property
    def assemblies(self) -> int:
        return len(self.packings)


@dataclasses.dataclass(frozen=True)
class Plan:
    """The runs of one reproduction and what they cost.

    Attributes:
      scale: the :class:`~granjax.scales.Scale`.
      disks: disks per assembly (the paper: 676).
      packings: packings compacted (seeds 0 … packings − 1).
      runs: the :class:`RunSpec` list; ``runs[0]`` is the main run.
      chunk: largest batch of one compaction or shear call.
    """

    scale: Scale
    disks: int
    packings: int
    runs: tuple[RunSpec, ...]
    chunk: int

    @property
    def main(self) -> RunSpec:
        return self.runs[0]

    def scene(self, increment: float | None = None, snapshots=None):
        """The paper's :class:`granjax.dem.Scene` at this plan's settings."""
        from granjax.dem.scene import Scene

        inc = self.scale.increment if increment is None else increment
        snaps = self.scale.snapshots if snapshots is None else tuple(snapshots)
        return Scene(increment=inc, strain=self.scale.strain, snapshot_strains=snaps,
                     dt_ratio=self.scale.dt_ratio, dtype=self.scale.dtype).with_disks(
            self.disks)

    def parts(self, run: RunSpec) -> list[tuple[int, ...]]:
        """Positions (into ``run.packings``) of each part of a run (<= ``chunk`` each; the
        friction sweep is always one part: ONE batch, one μ per assembly)."""
        idx = list(range(run.assemblies))
        if run.name == "sweep":
            return [tuple(idx)]
        return [tuple(idx[k:k + self.chunk]) for k in range(0, len(idx), self.chunk)]

    def cost(self) -> dict:
        """Particle-steps per stage (compaction: :data:`COMPACTION_STEPS` per batch chunk)."""
        n_chunks = -(-self.packings // self.chunk) if self.packings else 0
        out = {"compaction": float(n_chunks * COMPACTION_STEPS * min(self.chunk, self.packings)
                                   * self.disks)}
        for r in self.runs:
            if r.external is None:
                out[r.name] = float(r.assemblies * self.disks * round(
                    self.scale.strain / r.increment))
        return out

    def estimate(self, rate: float = RATE) -> str:
        """A printable cost estimate (particle-steps and wall time at ``rate``)."""
        cost = self.cost()
        total = sum(cost.values())
        lines = [f"granjax reproduce --scale {self.scale.name}: {self.disks} disks, "
                 f"{self.packings} packings to compact, runs:"]
        for r in self.runs:
            i = self.scene(r.increment).inertial_number()
            what = f"existing run {r.external}" if r.external else (
                f"{cost[r.name]:.2e} particle-steps")
            lines.append(f"  {r.name:14s} {r.assemblies:4d} assemblies, increment "
                         f"{r.increment:g} (I = {i:.2g}), μ {sorted(set(r.friction))}: {what}")
        lines.append(f"  compaction     {cost['compaction']:.2e} particle-steps (about "
                     f"{COMPACTION_STEPS} steps per batch)")
        lines.append(f"  total {total:.2e} particle-steps: about {total / rate / 60:.0f} min at "
                     f"{rate:.1e} particle-steps/s (plus compilation and analysis)")
        return "\n".join(lines)


def plan(scale: Scale, *, main_run: str | os.PathLike | None = None, disks: int = DISKS,
         chunk: int | None = None) -> Plan:
    """The runs of a reproduction at ``scale``.

    Args:
      scale: :data:`granjax.scales.SCALES` entry.
      main_run: an existing :func:`granjax.dem.shear` folder (history.csv, snapshots/,
        checkpoint.npz) to use as the main run; its increment joins the inertial-number
        series and is not rerun.
      disks: disks per assembly (the paper's 676).
      chunk: largest batch per compaction/shear call (default 32; the friction sweep must fit
        one call: it is ONE batch).

    Raises:
      ValueError: bad arguments (naming the parameter and the allowed range).
    """
    if disks < 16:
        raise ValueError(f"plan: disks = {disks} must be >= 16")
    external = None
    main_inc = scale.increment
    main_b = scale.assemblies
    if main_run is not None:
        main_run = Path(main_run)
        for need in (HISTORY, SNAPSHOTS):
            if not (main_run / need).exists():
                raise ValueError(f"plan: main_run = {main_run} has no {need} (not a granjax "
                                 "shear folder)")
        info = read_run_info(main_run)
        main_inc, main_b, disks = info["increment"], info["assemblies"], info["disks"]
        external = str(main_run)
    chunk = 32 if chunk is None else int(chunk)
    if chunk < 1:
        raise ValueError(f"plan: chunk = {chunk} must be >= 1")
    if scale.limit_assemblies > chunk:
        raise ValueError(f"plan: scale.limit_assemblies = {scale.limit_assemblies} must be <= "
                         f"chunk ({chunk})")
    if scale.sweep_assemblies > chunk:
        raise ValueError(f"plan: scale.sweep_assemblies = {scale.sweep_assemblies} must be <= "
                         f"chunk ({chunk})")
    window = tuple(s for s in scale.snapshots if WINDOW[0] - 1e-9 <= s <= WINDOW[1] + 1e-9)
    runs = [RunSpec("main", tuple(range(main_b)), (0.5,) * main_b, main_inc, scale.snapshots,
                    external)]
    sb = scale.sweep_assemblies
    mus = tuple(float(m) for m in scale.friction_sweep)
    if mus:
        runs.append(RunSpec("sweep", tuple(k for _ in mus for k in range(sb)),
                            tuple(m for m in mus for _ in range(sb)),
                            scale.increment if scale.sweep_increment is None
                            else scale.sweep_increment, window))
    for inc in scale.limit_increments:
        if np.isclose(inc, main_inc, rtol=1e-9):
            continue
        lb = scale.limit_assemblies
        runs.append(RunSpec(f"limit_{inc:g}", tuple(range(lb)), (0.5,) * lb, float(inc),
                            window))
    used = [r.packings for r in runs if r.external is None]
    packings = max((max(p) + 1 for p in used), default=0)
    return Plan(scale, int(disks), packings, tuple(runs), chunk)


# --- stages ------------------------------------------------------------------------------------

def _part_dir(out: Path, run: RunSpec, k: int) -> Path:
    return out / "runs" / run.name / f"part_{k:03d}"


def _write_json(path: Path, doc) -> None:
    """Write ``doc`` (process 0 alone)."""
    from granjax import io

    if distributed.is_writer():
        io.atomic_write_json(path, doc)


WALL_FILE = "wall.json"


def wall_record(out: Path) -> dict:
    """``out/wall.json``: {"calls": seconds of each finished or interrupted call,
    "interrupted": indices of the calls that ended before their report, "open": seconds of
    the call running now (or killed), to its last finished stage part} (empty if absent)."""
    f = Path(out) / WALL_FILE
    doc = json.loads(f.read_text()) if f.exists() else {}
    return {"calls": list(doc.get("calls", [])), "interrupted": list(doc.get("interrupted", [])),
            **({"open": doc["open"]} if "open" in doc else {})}


def open_call(out: Path) -> None:
    """At a call's start: a call that left an ``open`` entry (killed before its report) joins
    ``calls`` as interrupted, its time counted to its last finished part (process 0)."""
    doc = wall_record(out)
    if "open" in doc:
        doc["calls"].append(doc.pop("open"))
        doc["interrupted"].append(len(doc["calls"]) - 1)
        _write_json(Path(out) / WALL_FILE, doc)


def mark_call(out: Path, t_start: float) -> None:
    """After each finished compaction chunk or run part: this call's seconds so far as
    ``open`` (what a later call counts if this one is killed; process 0)."""
    doc = wall_record(out)
    doc["open"] = time.monotonic() - t_start
    _write_json(Path(out) / WALL_FILE, doc)


def _on_writer(test):
    """``test()`` (a check of the folder) as process 0 finds it, on every process."""
    return distributed.from_writer(test)


def run_folder(out: str | os.PathLike, run: RunSpec) -> Path:
    """The (merged) shear folder of ``run``."""
    return Path(run.external) if run.external else Path(out) / "runs" / run.name


def stage_compaction(p: Plan, out: Path, *, progress: bool, log, devices=None,
                     mark=lambda: None) -> None:
    """Stage 1 (see the module docstring)."""
    from granjax.dem import compact, shear

    for c0 in range(0, p.packings, p.chunk):
        c1 = min(p.packings, c0 + p.chunk)
        marker = out / "compaction" / f"chunk_{c0 // p.chunk:03d}.json"
        if _on_writer(marker.exists):
            continue
        t0 = time.monotonic()
        scene = p.scene()
        packed = compact(scene, list(range(c0, c1)), progress=progress, devices=devices)
        for run in p.runs:
            if run.external:
                continue
            for k, part in enumerate(p.parts(run)):
                pk = [run.packings[j] for j in part]
                if not all(c0 <= q < c1 for q in pk):
                    if any(c0 <= q < c1 for q in pk):
                        raise ValueError(f"plan: run {run.name} part {k} spans two compaction "
                                         "chunks")
                    continue
                folder = _part_dir(out, run, k)
                if _on_writer((folder / CHECKPOINT).exists):
                    continue
                if distributed.is_writer() and folder.exists():
                    shutil.rmtree(folder)
                asm = packed.select([q - c0 for q in pk]).with_friction(
                    [run.friction[j] for j in part])
                shear(p.scene(run.increment, run.snapshots), asm, out=folder,
                      stop_after_steps=0, progress=False, devices=devices)
        summary = packed.summary()
        for s in summary:
            s["assembly"] += c0
        _write_json(marker, {"wall_seconds": time.monotonic() - t0, "packings": summary})
        mark()
        log(f"compaction: packings {c0}-{c1 - 1} in {time.monotonic() - t0:.0f} s "
            f"({max(s['steps'] for s in summary)} steps)")


def stage_shear(p: Plan, out: Path, *, progress: bool, log, devices=None,
                mark=lambda: None) -> None:
    """Stage 2: every unfinished run part to the final strain (resumes its checkpoint)."""
    from granjax.dem import DEMError, shear

    for run in p.runs:
        if run.external:
            continue
        for k, _ in enumerate(p.parts(run)):
            folder = _part_dir(out, run, k)
            if _on_writer(lambda f=folder: (f / "done.json").exists()
                          or (f / "failed.json").exists()):
                continue
            t0 = time.monotonic()
            try:
                shear(p.scene(run.increment, run.snapshots), None, out=folder, resume=True,
                      progress=progress, devices=devices)
            except DEMError as e:
                _write_json(folder / "failed.json", {"error": str(e), "assembly": e.assembly,
                                                     "step": e.step})
                log(f"shear {run.name} part {k}: FAILED: {e}")
                if run.name == "main":
                    raise
                continue
            wall = time.monotonic() - t0
            _write_json(folder / "done.json", {"wall_seconds": wall})
            mark()
            log(f"shear {run.name} part {k}: {wall:.0f} s")


def stage_merge(p: Plan, out: Path, log) -> None:
    """Stage 3: join the parts of each run into one shear-folder layout
    (:func:`granjax.runs.merge`, ``merged.json`` the plan's record of the run); process 0
    alone."""
    if not distributed.is_writer():
        return
    for run in p.runs:
        if run.external:
            continue
        dest = out / "runs" / run.name
        if (dest / MERGED).exists():
            continue
        parts = [_part_dir(out, run, k) for k, _ in enumerate(p.parts(run))]
        if any((q / "failed.json").exists() for q in parts):
            _write_json(dest / MERGED, {"failed": True})
            continue
        scene = p.scene(run.increment, run.snapshots)
        merge(parts, dest, assemblies=[len(part) for part in p.parts(run)], record={
            "packings": list(run.packings), "friction": list(run.friction),
            "increment": run.increment, "inertial_number": scene.inertial_number(),
            "dt": scene.dt(), "scene": json.loads(scene.to_json())})
        log(f"merged {run.name}: {len(parts)} part(s), {run.assemblies} assemblies")


def run_failed(out: str | os.PathLike, run: RunSpec) -> str | None:
    """The failure message of a run (None if it finished)."""
    if run.external:
        return None
    root = Path(out) / "runs" / run.name
    for f in sorted(root.glob("part_*/failed.json")):
        return json.loads(f.read_text())["error"]
    return None


def start(p: Plan, out: str | os.PathLike, record: dict, *, resume: bool) -> None:
    """Check ``out`` against the plan and record it in ``out/plan.json`` (process 0 alone;
    its error raised on every process).

    Args:
      p: the plan.
      out: the reproduction's folder.
      record: what identifies the reproduction ({"scale", "main_run", "disks"}); a resumed
        folder must hold the same.
      resume: continue the reproduction in ``out``.

    Raises:
      ValueError: ``out`` holding a reproduction without ``resume``, or ``resume`` with none
        (or another) there.
    """
    from granjax import io

    out = Path(out)
    plan_file = out / "plan.json"

    def write():
        if plan_file.exists() and not resume:
            raise ValueError(f"reproduce: {out} already holds a reproduction (plan.json); pass "
                             "resume=True (--resume) to continue it, or choose another out")
        if resume:
            if not plan_file.exists():
                raise ValueError(f"reproduce: resume=True but {plan_file} does not exist "
                                 "(nothing to resume; run without --resume first)")
            old = json.loads(plan_file.read_text())
            if {k: old.get(k) for k in record} != record:
                raise ValueError(f"reproduce: {out} was started with {old}, not {record}")
        out.mkdir(parents=True, exist_ok=True)
        io.atomic_write_json(plan_file, dict(record, runs=[
            {"name": r.name, "assemblies": r.assemblies, "increment": r.increment,
             "friction": sorted(set(r.friction)), "external": r.external} for r in p.runs],
            cost_particle_steps=p.cost()))

    distributed.from_writer(write)


def end_processes() -> bool:
    """After the DEM stages: with several processes, end their collaboration
    (:func:`granjax.distributed.finish`); returns whether this process goes on to the
    analysis (process 0; always true alone)."""
    return distributed.finish("granjax-reproduce-dem")


def simulate(p: Plan, out: str | os.PathLike, *, progress: bool = True, log=print,
             devices: int | None = None, t_start: float | None = None) -> dict:
    """Stages 1-3; returns wall seconds per stage (0 where skipped as finished).

    ``devices``: shard each batch over the first N JAX devices (None: every device JAX sees;
    the results do not depend on it). ``t_start``: the call's start (``time.monotonic()``;
    None: now), from which each finished part records the call's time in ``out/wall.json``
    (:func:`mark_call`), so that a killed call's time is not lost."""
    out = Path(out)
    t_start = time.monotonic() if t_start is None else t_start
    times = {}
    open_call(out)
    kw = {"progress": progress, "log": log, "devices": devices,
          "mark": lambda: mark_call(out, t_start)}
    for name, fn in (("compaction", lambda: stage_compaction(p, out, **kw)),
                     ("shear", lambda: stage_shear(p, out, **kw)),
                     ("merge", lambda: stage_merge(p, out, log))):
        t0 = time.monotonic()
        fn()
        times[name] = time.monotonic() - t0
    return times
