"""2D frictional-disk DEM on jax-md: linear or Hertz contacts with Cundall-Strack or Mindlin
tangential history and optional rolling resistance, a stress-controlled deformable periodic
cell, many assemblies per compiled call.

Public API (shared by the CLI, the notebooks, the experiments and the benchmarks):

- :class:`Scene` -- the frozen configuration, defaults = the paper's scene;
  :data:`COMPACTION_PROTOCOLS` -- its named compaction protocols (``Scene.with_compaction``);
- :func:`compact` -- random sparse mixtures compacted isotropically to p (a batch);
  :func:`pressure_for_indentation` -- the p at which they reach a mean contact indentation;
- :func:`shear` -- biaxial compression at constant p, snapshots, history, checkpoints;
- the engine beneath them: :func:`engine_for` (the memoised compiled engine of a scene and a
  stage), :func:`make_params` (per-assembly parameters of a stage), :func:`init_batch` and
  :func:`reallocate` (states and neighbor lists), :func:`advance` (one chunk, overflows
  fixed), :func:`run_until` (the host loop every stage uses), :class:`ChunkSummary`,
  :func:`write_checkpoint` / :func:`read_checkpoint`;
- :class:`DEMError` -- a loud failure naming the assembly, the step and the quantity;
- contact laws (:mod:`~granjax.dem.contact`): :data:`LAWS` (``Scene.law``: linear or Hertz),
  :data:`TANGENTIAL_LAWS` (``Scene.tangential_law``: linear or Mindlin), rolling resistance
  (``Scene.rolling_friction``), :func:`damping_for_restitution` (the damping ratio of a
  coefficient of restitution), :func:`register_law` (a user's own normal or tangential part,
  a :class:`LawPart` of a function of the :class:`PairState`);
- stages as values (:mod:`~granjax.dem.stages`): :class:`Compaction`, :class:`Biaxial`,
  :class:`SimpleShear`, :class:`Isotropic`, :class:`StrainPath` (of :class:`Segment`);
  :func:`run` -- one loop for all of them, with recorders beside it
  (:mod:`~granjax.dem.recorders`: :class:`History`, :class:`Snapshots`,
  :class:`Checkpoints`, :class:`Progress`, :class:`Trajectory`, :class:`Callback`);
  :class:`Checkpoint` (:mod:`~granjax.dem.checkpoint`, read without an engine).

Modules: :mod:`~granjax.dem.contact` (contact law), :mod:`~granjax.dem.cell` (cell, stress,
servos), :mod:`~granjax.dem.neighbors` (jax-md space and lists), :mod:`~granjax.dem.integrator`
(velocity Verlet with rotation), :mod:`~granjax.dem.compaction`, :mod:`~granjax.dem.biaxial`
(the standard recorders around :func:`run`), :mod:`~granjax.dem.stages`,
:mod:`~granjax.dem.loop` (the one loop), :mod:`~granjax.dem.recorders`,
:mod:`~granjax.dem.engine` (parameters, the compiled engine, errors),
:mod:`~granjax.dem.lists` (the lists' host lifecycle), :mod:`~granjax.dem.checkpoint`,
:mod:`~granjax.dem.assemblies` (batches, and batches at given packings);
:mod:`~granjax.dem.driver` keeps the earlier names.
"""

import importlib

# Public name -> module. Imported on first use, so that ``granjax.dem.Scene`` (and the CLI's
# argument checks) work without starting JAX.
_EXPORTS = {
    "HISTORY_COLUMNS": "biaxial", "ShearResult": "biaxial", "read_history": "biaxial",
    "shear": "biaxial", "Assemblies": "assemblies", "compact": "compaction",
    "random_mixture": "compaction", "ContactLaw": "contact", "pair_force": "contact",
    "damping_for_restitution": "contact", "LAWS": "scene", "TANGENTIAL_LAWS": "scene",
    "register_law": "contact", "LawPart": "contact", "PairState": "contact",
    "DEMError": "engine", "DEMState": "integrator", "Params": "integrator", "Scene": "scene",
    "TimeStepBiasWarning": "scene", "COMPACTION_PROTOCOLS": "scene",
    "Engine": "engine", "engine_for": "engine", "make_params": "engine",
    "init_batch": "engine", "reallocate": "lists", "advance": "loop",
    "run_until": "loop", "ChunkSummary": "engine", "write_checkpoint": "driver",
    "read_checkpoint": "driver", "per_assembly": "engine",
    "pressure_for_indentation": "compaction",
    "assemblies_from_lammps": "lammps",
    "run": "loop", "Run": "loop", "RunResult": "loop", "prepare": "loop",
    "inertial_numbers": "loop",
    "Stage": "stages", "Compaction": "stages", "Biaxial": "stages", "SimpleShear": "stages",
    "Isotropic": "stages", "StrainPath": "stages", "Segment": "stages",
    "stage_from_json": "stages",
    "Recorder": "recorders", "History": "recorders", "Snapshots": "recorders",
    "Checkpoints": "recorders", "Progress": "recorders", "Trajectory": "recorders",
    "Callback": "recorders", "snapshot": "recorders",
    "Checkpoint": "checkpoint", "assemble": "assemblies", "from_files": "assemblies",
    "from_snapshots": "assemblies", "from_lammps_data": "assemblies",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"granjax.dem.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'granjax.dem' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
