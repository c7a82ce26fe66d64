"""Compatibility names: the batch driver of earlier versions, now split by job.

:mod:`granjax.dem.engine` (parameters, the compiled engine, placement, errors),
:mod:`granjax.dem.lists` (the lists' host lifecycle), :mod:`granjax.dem.loop` (the host loop
:func:`run_until`, :func:`advance`, and :func:`granjax.dem.run`),
:mod:`granjax.dem.checkpoint` (checkpoints). Code in granjax imports those modules; this one
keeps the old names working for scripts and notebooks.
"""

from __future__ import annotations

from granjax.dem.checkpoint import read as _read_checkpoint
from granjax.dem.checkpoint import write as write_checkpoint
from granjax.dem.engine import (
    LAYOUTS,
    ChunkSummary,
    DEMError,
    Engine,
    check_time_step,
    default_devices,
    dtype_of,
    engine,
    engine_for,
    init_batch,
    make_params,
    per_assembly,
    place,
    raise_errors,
    run_chunk,
    summary_of,
)
from granjax.dem.lists import reallocate, regrow, spec_of_batch
from granjax.dem.loop import advance, run_until

__all__ = ["LAYOUTS", "ChunkSummary", "DEMError", "Engine", "advance", "check_time_step",
           "default_devices", "dtype_of", "engine", "engine_for", "init_batch", "make_params",
           "per_assembly", "place", "raise_errors", "read_checkpoint", "reallocate", "regrow",
           "run_chunk", "run_until", "spec_of_batch", "summary_of", "write_checkpoint"]


def read_checkpoint(path, eng: Engine | None = None, arrays: dict | None = None):
    """(state, params, info, extra) of :func:`granjax.dem.checkpoint.read` (``eng`` is not
    needed: the lists' shape and radius are in the file)."""
    c = _read_checkpoint(path, arrays)
    return c.state, c.params, c.info, c.extra
