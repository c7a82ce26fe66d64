"""Checkpoints of a batch: everything the next step depends on, in one ``.npz`` with a
checksum (:func:`granjax.runs.save_checkpoint`), written atomically with the one it
replaces kept beside it.

Contents: every :class:`~granjax.dem.integrator.DEMState` field (``state.*``), the neighbor
list's pairs, reference positions, error code and its static shape (``nbrs.*``), the
per-assembly :class:`~granjax.dem.integrator.Params` (``params.*``, ``law.*``), a JSON
record ``info`` (the scene, the stage, the assemblies' seeds and per-assembly values, the
step, the loop step, the history rows it counts) and optional ``extra.*`` arrays.

Reading needs no engine: the list's static shape and its radius (the scene's cutoff plus
skin, from ``info``) are in the file. Fields that older checkpoints lack read as their
neutral values (no drag, an untilted cell, a monotonic stage, no final step).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from granjax import runs
from granjax.dem import cell, neighbors
from granjax.dem.contact import ContactLaw
from granjax.dem.integrator import DEMState, Params

_STATE_FIELDS = tuple(f for f in DEMState.__dataclass_fields__ if f != "neighbors")

#: Params fields that older checkpoints lack, and their values then.
_PARAM_DEFAULTS = {
    "drag": np.ones_like, "free_rate": np.zeros_like, "spin_drag": np.ones_like,
    "half_period": lambda dt: np.zeros(dt.shape, np.int32),
    "servo_axes": lambda dt: np.broadcast_to(np.asarray([0.0, 1.0], dt.dtype), dt.shape + (2,)),
    "rates": lambda dt: np.zeros(dt.shape + (3,), dt.dtype),
    "final_step": lambda dt: np.full(dt.shape, -1, np.int32)}
#: State fields that older checkpoints lack (an untilted cell), made from the box.
_STATE_DEFAULTS = {
    "tilt": lambda box: np.zeros(box.shape[:-1], box.dtype),
    "tilt0": lambda box: np.zeros(box.shape[:-1], box.dtype),
    "tilt_rate": lambda box: np.zeros(box.shape[:-1], box.dtype),
    "reference_tilt": lambda box: np.zeros(box.shape[:-1], box.dtype),
    "flips": lambda box: np.zeros(box.shape[:-1], np.int32)}


class Checkpoint(NamedTuple):
    """A checkpoint read back: the batched ``state``, its ``params``, the ``info`` record
    (dict) and the ``extra`` arrays (dict)."""

    state: DEMState
    params: Params
    info: dict
    extra: dict


def arrays_of(state: DEMState, params: Params) -> dict[str, np.ndarray]:
    """Everything the next step depends on, as host arrays (names -> arrays)."""
    out = {f"state.{f}": np.asarray(getattr(state, f)) for f in _STATE_FIELDS
           if getattr(state, f) is not None}  # a law's absent parts (no rolling) hold None
    out["nbrs.idx"] = np.asarray(state.neighbors.idx)
    out["nbrs.reference_position"] = np.asarray(state.neighbors.reference_position)
    out["nbrs.error"] = np.asarray(state.neighbors.error.code)
    for f in Params._fields:
        if f != "law":
            out[f"params.{f}"] = np.asarray(getattr(params, f))
    for f in ContactLaw._fields:
        out[f"law.{f}"] = np.asarray(getattr(params.law, f))
    spec = neighbors.spec_of(state.neighbors)
    out["nbrs.spec"] = np.asarray(json.dumps(spec._asdict()))
    return out


def write(path, state: DEMState, params: Params, info: dict,
          extra: dict[str, np.ndarray] | None = None) -> Path:
    """Atomic checkpoint of a batch: state, params, neighbor list and its spec, ``info``
    (JSON; it must hold the ``scene``), with a checksum; the checkpoint it replaces is kept
    beside it (:func:`granjax.runs.save_checkpoint`)."""
    arrays = arrays_of(state, params)
    arrays["info"] = np.asarray(json.dumps(info))
    for k, v in (extra or {}).items():
        arrays[f"extra.{k}"] = np.asarray(v)
    return runs.save_checkpoint(path, arrays)


def _list_radius(info: dict) -> float:
    from granjax.dem.scene import Scene

    scene = Scene.from_json(info["scene"])
    return float(scene.cutoff) + float(scene.skin)


def read(path, arrays: dict | None = None) -> Checkpoint:
    """Inverse of :func:`write`, the checksum verified; ``arrays``: the file's arrays if
    already loaded (:func:`granjax.runs.load_latest_checkpoint`).

    Raises:
      granjax.runs.CheckpointError: a damaged file (naming it).
    """
    data = runs.load_checkpoint(path) if arrays is None else arrays
    info = json.loads(str(data["info"]))
    spec = neighbors.NeighborSpec(**json.loads(str(data["nbrs.spec"])))
    # a checkpoint from before the Hertz law holds no law.hertz: the linear law's 0
    law = ContactLaw(**{f: jnp.asarray(data[f"law.{f}"]) if f"law.{f}" in data
                        else jnp.zeros_like(jnp.asarray(data["law.friction"]))
                        for f in ContactLaw._fields})
    params = Params(law=law, **{f: jnp.asarray(data[f"params.{f}"]) if f"params.{f}" in data
                                else jnp.asarray(_PARAM_DEFAULTS[f](data["params.dt"]))
                                for f in Params._fields if f != "law"})
    position = data["state.position"]
    list_radius = _list_radius(info)
    nbrs = neighbors.restore(neighbors.fns_for(list_radius)[1], position, list_radius, spec,
                             data["nbrs.idx"], data["nbrs.reference_position"])
    nbrs = dataclasses.replace(
        nbrs, error=dataclasses.replace(nbrs.error, code=jnp.asarray(data["nbrs.error"])))
    fields = {f: jnp.asarray(data[f"state.{f}"]) for f in _STATE_FIELDS if f"state.{f}" in data}
    if "pressure" not in fields:  # a checkpoint from before the field: p of its stress
        fields["pressure"] = cell.mean_stress(fields["stress"])
    for f, make in _STATE_DEFAULTS.items():
        fields.setdefault(f, jnp.asarray(make(np.asarray(data["state.box"]))))
    state = DEMState(neighbors=nbrs, **fields)
    extra = {k[len("extra."):]: v for k, v in data.items() if k.startswith("extra.")}
    return Checkpoint(state, params, info, extra)


def read_run(out) -> tuple[Path, Checkpoint, np.ndarray]:
    """The latest good checkpoint of a run folder (falling back to the one it replaced),
    read, and the history rows it counts: (its path, :class:`Checkpoint`, (R, C) rows).

    Raises:
      granjax.runs.CheckpointError: no readable checkpoint.
    """
    path, arrays, history = read_run_arrays(out)
    return path, read(path, arrays), history


def read_run_arrays(out) -> tuple[Path, dict, np.ndarray]:
    """:func:`read_run` before the arrays become a :class:`Checkpoint`: (its path, the
    checkpoint's host arrays, (R, C) history rows), plain data that one process can read and
    send to the others (a Checkpoint holds the neighbor lists' functions, which do not
    pickle)."""
    out = Path(out)
    path, arrays = runs.load_latest_checkpoint(out)
    if "extra.history" in arrays:  # a checkpoint that carried the rows itself
        history = np.asarray(arrays["extra.history"])
    else:  # history.csv holds them: the first history_rows (forced to disk before)
        info = json.loads(str(arrays["info"]))
        history = runs.read_history(out / runs.HISTORY)[:int(info["history_rows"])]
    return path, dict(arrays), history
