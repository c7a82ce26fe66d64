"""Short-horizon derivatives through the DEM: forward mode (``jax.jvp``) of the shear stage
with respect to the friction coefficient μ, and the central finite differences that check it.

The engine's step is a pure function of (state, params), so the derivative of any output
after k steps is one ``jax.jvp`` of k steps, carried chunk by chunk with the state's tangent
(forward mode: no stored trajectory, memory independent of k). Outputs (per assembly):

- ``q_over_p``: (σ11 − σ22) / (σ11 + σ22);
- ``q``: the deviatoric stress (σ11 − σ22) / 2 over the target mean stress p0;
- ``solid_fraction``: 1 − porosity (moves through the stress servo on the cell height).

The contact count is piecewise constant: its derivative is zero and not computed.

What makes the derivative exact and what limits it:

- ``integrator.pair_geometry`` builds branch vectors from jax-md's raw primitives, not from
  ``periodic_general``'s displacement, whose custom JVP treats fractional tangents as
  Cartesian (0.4 % error in d(stress)/dμ over 3 steps when it was used).
- The dynamics are piecewise smooth: a contact that opens or closes, or starts or stops
  sliding, is a kink in the flow map; the jvp differentiates the branch the run is on, a
  finite difference of width 2h averages over every event within ±h. Both are the same
  derivative until events accumulate; the tangent also grows with the largest Lyapunov
  exponent of the granular flow, so over long horizons it measures chaos, not a usable
  sensitivity. :func:`compare` measures where the two part.

Errors are loud: a non-finite state, an overlap beyond the limit or a neighbor-list overflow
during a tangent run raises :class:`granjax.dem.DEMError` (the tangent run does not
reallocate lists; the finite-difference runs go through :func:`granjax.dem.loop.advance`,
which does, without changing the dynamics).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

#: The outputs differentiated (per assembly; see the module docstring).
QUANTITIES = ("q_over_p", "q", "solid_fraction")


class Trajectory(NamedTuple):
    """Outputs along one run at the requested horizons.

    Attributes:
      horizons: (H,) int, steps from the start.
      values: {quantity: (H, B)} outputs after each horizon.
      tangents: {quantity: (H, B)} d(output)/dμ (jvp), or None for a plain run.
    """

    horizons: np.ndarray
    values: dict
    tangents: dict | None


class Comparison(NamedTuple):
    """jvp against central differences.

    Attributes:
      horizons: (H,) steps.
      autodiff, finite_difference: {quantity: (H, B)}.
      rel_error: {quantity: (H,)} max over assemblies of |autodiff − fd| / max(|fd|),
        the denominator floored at the difference's rounding level (:func:`rounding_floor`).
      step: the finite-difference half-width h (in μ).
      values: {quantity: (H, B)} the outputs at μ.
    """

    horizons: np.ndarray
    autodiff: dict
    finite_difference: dict
    rel_error: dict
    step: float
    values: dict


def outputs(state, params) -> dict:
    """{quantity: (B,)} of a batched state (see the module docstring)."""
    from granjax.dem import cell

    s = state.stress
    return {
        "q_over_p": cell.stress_ratio(s),
        "q": 0.5 * (s[..., 0, 0] - s[..., 1, 1]) / params.pressure_target,
        "solid_fraction": 1.0 - state.porosity,
    }


def _zero_tangent(tree):
    def zero(x):
        x = jnp.asarray(x)
        if jnp.issubdtype(x.dtype, jnp.inexact):
            return jnp.zeros_like(x)
        return np.zeros(x.shape, dtype=jax.dtypes.float0)

    return jax.tree_util.tree_map(zero, tree)


def friction_tangent_params(params):
    """The tangent of ``params`` along μ (one per assembly): ones in ``law.friction``."""
    t = _zero_tangent(params)
    return t._replace(law=t.law._replace(friction=jnp.ones_like(params.law.friction)))


@functools.lru_cache(maxsize=8)
def _tangent_chunk(eng):
    @jax.jit
    def chunk(state, dstate, params, dparams, n):
        def f(s, p):
            new = eng.chunk(s, p, n)
            return new, outputs(new, p)

        (new, out), (dnew, dout) = jax.jvp(f, (state, params), (dstate, dparams))
        return new, dnew, out, dout

    return chunk


def _pieces(horizons: Sequence[int], chunk_length: int):
    """Step counts between consecutive stops (each <= chunk_length), flagging horizons."""
    hs = sorted({int(h) for h in horizons})
    if not hs or hs[0] < 1:
        raise ValueError(f"horizons must be positive integers, got {list(horizons)}")
    done = 0
    for h in hs:
        while done < h:
            n = min(chunk_length, h - done)
            done += n
            yield n, done == h
    return


def run(eng, state, params, horizons: Sequence[int], *, tangent: bool = False,
        stage: str = "sensitivity") -> Trajectory:
    """Advance a batch from ``state`` and record :func:`outputs` at ``horizons`` (steps).

    Args:
      eng: the engine (``granjax.dem.engine.engine_for(scene, "biaxial")``).
      state, params: a batched shear-stage state and its params.
      horizons: steps at which to record.
      tangent: also carry the tangent along μ (every assembly's own μ).
      stage: name in error messages.

    Raises:
      DEMError: a loud failure (for tangent runs also a neighbor-list overflow).
    """
    from granjax.dem import engine, loop

    hs = np.array(sorted({int(h) for h in horizons}))
    values = {q: [] for q in QUANTITIES}
    tangents = {q: [] for q in QUANTITIES} if tangent else None
    if not tangent:
        if hs.size == 0 or hs[0] < 1:
            raise ValueError(f"horizons must be positive integers, got {list(horizons)}")
        marks = set(hs.tolist())

        def on_chunk(k, s, summary):
            if k in marks:
                out = jax.device_get(outputs(s, params))
                for q in QUANTITIES:
                    values[q].append(np.asarray(out[q], np.float64))

        loop.run_until(eng, state, params, int(hs[-1]), stage=stage, events=hs,
                         on_chunk=on_chunk)
    else:
        chunk = _tangent_chunk(eng)
        dstate, dparams = _zero_tangent(state), friction_tangent_params(params)
        for n, record in _pieces(hs, eng.chunk_length):
            state, dstate, out, dout = chunk(state, dstate, params, dparams,
                                             jnp.asarray(n, jnp.int32))
            engine.raise_errors(state, stage)
            if record:
                for q in QUANTITIES:
                    values[q].append(np.asarray(out[q], np.float64))
                    tangents[q].append(np.asarray(dout[q], np.float64))
    stack = lambda d: None if d is None else {k: np.stack(v) for k, v in d.items()}  # noqa: E731
    return Trajectory(hs, stack(values), stack(tangents))


def with_friction(params, friction):
    """``params`` with ``law.friction`` replaced (per assembly, dtype kept)."""
    mu = jnp.broadcast_to(jnp.asarray(friction, params.law.friction.dtype),
                          params.law.friction.shape)
    return params._replace(law=params.law._replace(friction=mu))


def rel_error(autodiff: np.ndarray, fd: np.ndarray, floor=0.0) -> np.ndarray:
    """(H,) max over assemblies of |autodiff − fd| / max over assemblies of |fd| (the
    issue's definition), the denominator at least ``floor`` ((H,) or scalar: the finite
    difference's own rounding level, below which |fd| is noise); 0 where both are zero."""
    diff = np.max(np.abs(autodiff - fd), axis=-1)
    scale = np.maximum(np.max(np.abs(fd), axis=-1), floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0),
                        np.where(diff > 0, np.inf, 0.0))


def rounding_floor(values: np.ndarray, step: float, eps: float) -> np.ndarray:
    """(H,) the rounding level of a central difference of width 2h of outputs (H, B):
    eps · max|f| / h (one rounding of f in each run; larger where the flow amplifies it)."""
    return eps * np.max(np.abs(values), axis=-1) / step


def compare(eng, state, params, horizons: Sequence[int], step: float,
            tangent_run: Trajectory | None = None) -> Comparison:
    """jvp along μ against the central difference (f(μ + h) − f(μ − h)) / 2h.

    Args:
      eng, state, params, horizons: as :func:`run`.
      step: h, the half-width in μ (choose it from round-off against truncation: the
        rounding of a run of k steps grows with the flow's amplification, the truncation
        error with h² and with the events inside ±h).
      tangent_run: a tangent :func:`run` to reuse (several steps h).
    """
    if not step > 0:
        raise ValueError(f"step must be > 0, got {step}")
    mu = params.law.friction
    jv = run(eng, state, params, horizons, tangent=True) if tangent_run is None else tangent_run
    plus = run(eng, state, with_friction(params, mu + step), horizons)
    minus = run(eng, state, with_friction(params, mu - step), horizons)
    fd = {q: (plus.values[q] - minus.values[q]) / (2 * step) for q in QUANTITIES}
    eps = float(jnp.finfo(params.dt.dtype).eps)
    err = {q: rel_error(jv.tangents[q], fd[q], rounding_floor(jv.values[q], step, eps))
           for q in QUANTITIES}
    return Comparison(jv.horizons, jv.tangents, fd, err, float(step), jv.values)


def meaningful_horizon(horizons, rel_errors: dict, tolerance: float = 0.01) -> int:
    """The largest horizon up to which (this one and every shorter one) every quantity's
    relative error stays within ``tolerance``; 0 if the first already fails."""
    hs = np.asarray(horizons)
    ok = np.all(np.stack([np.asarray(v) <= tolerance for v in rel_errors.values()]), axis=0)
    bad = np.nonzero(~ok)[0]
    k = hs.size if bad.size == 0 else int(bad[0])
    return int(hs[k - 1]) if k > 0 else 0
