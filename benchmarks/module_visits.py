"""Module visits along the call path of one shear, from its public entry to its return.

Usage::

    python benchmarks/module_visits.py                       # this tree (granjax.dem.shear)
    PYTHONPATH=OLD_TREE python benchmarks/module_visits.py   # any other tree, counted the same
    python benchmarks/module_visits.py --entry run           # granjax.dem.run(Biaxial(...))
    python benchmarks/module_visits.py --json

How it is counted (the same for every tree):

1. A tiny scene (``--disks``, 40 by default) is compacted and sheared once *before*
   counting (same shapes, same strain, a fresh folder), so that imports, the memoised
   engine and JAX's compiled chunks are warm; with ``--cold`` nothing is warmed (the first
   shear in the process: tracing enters the engine's modules too).
2. ``sys.setprofile`` is set immediately before the entry is called and cleared right after it
   returns (main thread only; granjax.dem starts no threads). Only ``call`` events of Python
   frames count (not ``c_call``, ``return`` or ``exception`` events); each is labelled by its
   frame's ``__name__`` global, and kept only when that is ``granjax`` or ``granjax.*``
   (``granjax.dem`` itself counts as a module; the entry is resolved before counting, so
   the package's lazy ``__getattr__`` for it is not counted).
   There is no stack-depth limit: every granjax frame entered anywhere below the entry counts,
   including ones called back from JAX, numpy or the standard library (with ``--host-only``,
   granjax frames entered while a JAX frame is on the stack between them and the entry --
   tracing, ``tree_map`` callbacks -- are dropped).
3. The sequence of labels is collapsed: consecutive calls within the same module are one
   *visit* (a function calling another in its own module, a comprehension, a generator
   resumed, a return to it from a non-granjax library followed by a call in the same module:
   all one visit). The entry's own module is the first visit.
4. *visits* = the length of the collapsed sequence; *returns* = the visits to a module that
   already appears earlier in the collapsed sequence (visits - distinct modules);
   the per-module visit counts and the whole sequence are printed.

A return from a callee to its caller is not a call event, so a path A -> B -> (back in A) ->
C is visits A, B, C (3), returns 0, unless A then *calls* another of its own functions
after B returned -- that is still counted under A's visit only if no other granjax module
was entered in between; A -> B -> A (a call of A's after B) is a return.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import tempfile
from pathlib import Path


def _parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=40)
    p.add_argument("--steps", type=int, default=600,
                   help="shear steps (increment 1e-5: strain = steps x 1e-5)")
    p.add_argument("--chunk-length", type=int, default=256)
    p.add_argument("--entry", choices=("shear", "run"), default="shear",
                   help="granjax.dem.shear (default; granjax.dem.biaxial.shear in trees "
                   "before the stages) or granjax.dem.run(Biaxial(...), ...) with the same "
                   "recorders granjax.dem.shear uses")
    p.add_argument("--no-out", action="store_true", help="no run folder (nothing written)")
    p.add_argument("--cold", action="store_true", help="count the first shear in the process")
    p.add_argument("--host-only", action="store_true",
                   help="drop granjax frames entered below a JAX frame (tracing, callbacks)")
    p.add_argument("--json", action="store_true", help="print one JSON line at the end")
    return p.parse_args(argv)


def _entry(args, scene, asm, out):
    import granjax.dem as dem

    strain = args.steps * scene.increment
    snaps = (0.0, strain)
    if args.entry == "run":
        from granjax.dem import recorders as rec

        hist = rec.History(every_strain=1e-3)
        snap = rec.Snapshots(snaps)
        recs = [hist, snap, rec.Checkpoints(600.0, history=hist, snapshots=snap),
                rec.Progress(False, desc="shear")]
        return lambda: dem.run(dem.Biaxial(strain=strain, increment=scene.increment), asm,
                               recs, out=out, chunk_length=args.chunk_length)
    from granjax.dem.biaxial import shear  # = granjax.dem.shear, resolved before counting
    return lambda: shear(scene, asm, strain=strain, snapshots=snaps, out=out, progress=False,
                         chunk_length=args.chunk_length)


def _commit(tree: Path) -> str | None:
    """The short commit of the source tree granjax was imported from (None: not a git tree)."""
    import subprocess

    try:
        return subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def count(events: list[str]) -> dict:
    """Collapse consecutive same-module labels; visits, returns, per-module counts."""
    seq = []
    for m in events:
        if not seq or seq[-1] != m:
            seq.append(m)
    seen, returns = set(), 0
    for m in seq:
        if m in seen:
            returns += 1
        seen.add(m)
    return {"visits": len(seq), "returns": returns, "distinct": len(seen),
            "per_module": dict(collections.Counter(seq).most_common()), "sequence": seq,
            "calls": len(events)}


def variants(events: list[tuple]) -> dict:
    """The same count on subsets of the call events (visits, returns, distinct), so that
    other ways of counting can be compared: only ``granjax.dem.*`` frames; only the first
    entry of each function (code object: the path without its repetitions per chunk,
    per snapshot or per call of a helper); granjax call depth <= 1, 2, 3 below the entry
    (the entry is depth 0); and their combinations."""
    def sub(keep):
        c = count([e[0] for e in events if keep(e)])
        return {k: c[k] for k in ("visits", "returns", "distinct")} | {
            "per_module": c["per_module"], "sequence": c["sequence"]}

    def first(evs):
        seen, out = set(), []
        for e in evs:
            if e[1] not in seen:
                seen.add(e[1])
                out.append(e)
        return out

    dem = [e for e in events if e[0].startswith("granjax.dem")]
    out = {"all": sub(lambda e: True), "dem_only": count_of(dem),
           "first_calls": count_of(first(events)), "dem_first_calls": count_of(first(dem))}
    for d in (1, 2, 3):
        out[f"depth_le_{d}"] = sub(lambda e, d=d: e[2] <= d)
        out[f"dem_first_calls_depth_le_{d}"] = count_of(first([e for e in dem if e[2] <= d]))
    return out


def count_of(evs: list[tuple]) -> dict:
    """count() of the events' modules, with the function that opens each visit."""
    c = count([e[0] for e in evs])
    opened = [f"{e[0].removeprefix('granjax.')}:{e[4]}" for i, e in enumerate(evs)
              if i == 0 or evs[i - 1][0] != e[0]]
    return {k: c[k] for k in ("visits", "returns", "distinct", "per_module", "sequence")} | {
        "opened_by": opened}


def main(argv=None) -> int:
    args = _parse(argv)
    os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    import jax

    jax.config.update("jax_enable_x64", True)
    import granjax
    import granjax.dem as dem
    from granjax.dem import Scene

    scene = Scene(increment=1e-5).with_disks(args.disks)
    asm = dem.compact(scene, [0, 1], progress=False)
    tmp = Path(tempfile.mkdtemp(prefix="module_visits_"))

    def out(k):
        return None if args.no_out else tmp / f"run{k}"

    if not args.cold:
        _entry(args, scene, asm, out(0))()
    call = _entry(args, scene, asm, out(1))
    events: list[tuple] = []  # (module, code id, granjax depth, below JAX, function)
    entry_frame = sys._getframe()

    def prof(frame, event, arg):
        if event != "call":
            return
        name = frame.f_globals.get("__name__", "")
        if not (name == "granjax" or name.startswith("granjax.")):
            return
        depth, under_jax, f = 0, False, frame.f_back
        while f is not None and f is not entry_frame:
            caller = f.f_globals.get("__name__", "")
            if caller == "granjax" or caller.startswith("granjax."):
                depth += 1
            elif caller == "jax" or caller.startswith(("jax.", "jaxlib", "jax_md")):
                under_jax = True
            f = f.f_back
        events.append((name, id(frame.f_code), depth, under_jax, frame.f_code.co_qualname))

    sys.setprofile(prof)
    try:
        call()
    finally:
        sys.setprofile(None)
    if args.host_only:
        events = [e for e in events if not e[3]]
    result = count([e[0] for e in events])
    result["variants"] = variants(events)
    result.update(commit=_commit(Path(granjax.__file__).resolve().parents[1]),
                  entry=args.entry, cold=args.cold, host_only=args.host_only,
                  disks=args.disks, steps=args.steps, out=not args.no_out)
    print(f"{result['visits']} module visits, {result['returns']} returns to a module already "
          f"left, {result['distinct']} modules ({result['calls']} granjax frames entered)",
          file=sys.stderr)
    for m, n in result["per_module"].items():
        print(f"  {n:3d}  {m}", file=sys.stderr)
    print("path: " + " > ".join(m.removeprefix("granjax.") for m in result["sequence"]),
          file=sys.stderr)
    for k, v in result["variants"].items():
        print(f"{k:28s} {v['visits']:4d} visits {v['returns']:4d} returns "
              f"{v['distinct']:3d} modules", file=sys.stderr)
    if args.json:
        # the toolkit's JSON format version first (granjax.io.JSON_FORMAT_VERSION), written
        # as a literal since the script also counts trees from before that constant
        print(json.dumps({"format_version": 1, **result}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
