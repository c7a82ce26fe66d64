"""The neighbor lists' lifecycle on the host: a batch's lists allocated (sized for a
stage's extreme), regrown after an overflow, their per-pair arrays carried over.

Inside a step the lists are rebuilt and the springs carried by the integrator
(:func:`granjax.dem.neighbors.rebuild`, :func:`granjax.dem.neighbors.carry_history`); the
host side is here: :func:`reallocate` (new static shapes, the springs, forces and the
rebuild count carried by (i, j) ids) and :func:`regrow` (the policy after an overflow: the
capacities up the ladder of :func:`granjax.dem.neighbors.rung`, the cells for a smaller side
after CELL_SIZE_TOO_SMALL).
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from granjax.dem import neighbors
from granjax.dem.engine import Engine
from granjax.dem.integrator import DEMState


@functools.partial(jax.jit, static_argnames=("n",))
def _carry_batch(old_idx, new_idx, values, rebuilds, n: int):
    """Per-pair arrays (a tuple of (B, C_old)) re-aligned with the new (B, 2, C) lists, and
    the rebuild counts plus one."""
    return tuple(jax.vmap(lambda oi, v, ni: neighbors.carry_history(oi, v, ni, n))(
        old_idx, v, new_idx) for v in values), rebuilds + 1


def reallocate(eng: Engine, state: DEMState, growth: float = 1.0,
               spec: neighbors.NeighborSpec | None = None, margin: float = 0.1, radius=None,
               *, min_side: float | None = None, density: float = 1.0,
               least: neighbors.NeighborSpec | None = None,
               tilt_ratio: float = 0.0) -> DEMState:
    """New neighbor lists with the per-pair arrays carried over (by (i, j) ids).

    The static shape is ``spec``, or one sized by
    :func:`granjax.dem.neighbors.stage_spec` (``growth``, ``margin``, ``min_side``,
    ``density``, ``least``) on the ladder of capacities. With ``radius`` (B, N), only the
    pairs of :func:`granjax.dem.neighbors.pair_filter` are kept (as every step's rebuild
    does), else every pair within the list radius. A tilted engine's lists use the states'
    tilts, the cells sized for ``tilt_ratio`` (the largest |t| / Ly of the stage)."""
    tilts = state.tilt if eng.tilted else None
    if spec is None:
        spec = neighbors.stage_spec(
            np.asarray(state.position), np.asarray(state.box), eng.list_radius,
            radius=None if radius is None else np.asarray(radius), skin=eng.skin,
            min_side=min_side, density=density, growth=growth, margin=margin, least=least,
            tilts=None if tilts is None else np.asarray(tilts), tilt_ratio=tilt_ratio)
    nbrs, _ = neighbors.allocate_batch(eng.neighbor_fns, state.position, state.box,
                                       eng.list_radius, spec=spec, radius=radius,
                                       skin=eng.skin, tilts=tilts)
    values = (state.history, state.normal_force, state.tangential_force)
    if state.rolling_history is not None:
        values += (state.rolling_history, state.rolling_moment)
    carried, rebuilds = _carry_batch(state.neighbors.idx, nbrs.idx, values, state.rebuilds,
                                     state.position.shape[1])
    history, fn, ft = carried[:3]
    rolled = {} if len(carried) == 3 else {"rolling_history": carried[3],
                                           "rolling_moment": carried[4]}
    return state.set(neighbors=nbrs, history=history, normal_force=fn, tangential_force=ft,
                     reference_box=state.box, rebuilds=rebuilds, reference_tilt=state.tilt,
                     **rolled)


def spec_of_batch(state: DEMState) -> neighbors.NeighborSpec:
    """The :class:`~granjax.dem.neighbors.NeighborSpec` of a batched state's lists."""
    return neighbors.spec_of(state.neighbors)


def regrow(eng: Engine, state: DEMState, code: int, attempt: int, growth: float,
           radius) -> DEMState:
    """The lists of ``state`` regrown after an overflow (jax-md's bits ``code`` of the chunk
    run from it) at try ``attempt`` (0, 1, ...): every capacity at least the present one,
    times ``growth``, on the ladder; the cells for a side 10 % smaller per try after
    CELL_SIZE_TOO_SMALL (bit 4), else the same cells. ``radius`` (B, N): the pair filter's."""
    old = spec_of_batch(state)
    min_side = None
    if not code & 4 and old.cell_size > 0:  # else the same cells
        min_side = (round(1.0 / old.cell_size) + 0.5) * eng.list_radius
    return reallocate(eng, state, growth, margin=min(0.5, 0.1 * (attempt + 1)),
                      radius=radius, least=old, min_side=min_side)
