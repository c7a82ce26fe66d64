"""Derivatives through the DEM: any parameter, any smooth output, forward and reverse mode,
checked against central finite differences.

:func:`derivatives` (a stage and its assemblies) and :func:`derivatives_of` (an engine, a
batched state and its params) differentiate outputs after k steps with respect to

- the scalar parameters of :data:`PARAMETERS` (one value per assembly: friction, kn,
  kt_ratio, damping, tangential-damping, pressure, increment; :func:`params_at` says which
  leaves of the engine's Params each one moves), and
- the per-disk inputs of :data:`FIELDS` (initial positions, velocities, radii);

the outputs are the named ones of :data:`OUTPUTS` (history.csv's smooth columns, the
kinetic energy, q / p0) or any function of one assembly's state that JAX can trace. Counts
(contacts, rattlers) are piecewise constant and refused (:data:`REFUSED`).

How: the run goes in chunks; inside a chunk the neighbor lists are fixed
(:meth:`granjax.dem.integrator.Simulator.fixed`, a ``lax.scan``: reverse-differentiable; a
step that would need a rebuild stops the run loudly), between chunks they are rebuilt and
the springs' values, tangents and cotangents carried over (a linear re-alignment). Forward
mode (``jax.jvp``) pushes every tangent in one pass, memory independent of k; reverse mode
(``jax.vjp``) keeps the state at each chunk's start and recomputes one chunk's steps inside
its vjp (a checkpoint per chunk: memory grows with the number of chunks, k / chunk, not with
k; inside the chunk each step is checkpointed too, so the vjp, vmapped over the batch,
holds one state per step of one chunk of every assembly and recomputes each step's pair
arithmetic), one backward sweep per output giving the derivative with respect to every
input.

What makes the derivative exact and what limits it:

- ``integrator.pair_geometry`` builds branch vectors from jax-md's raw primitives, not from
  ``periodic_general``'s displacement, whose custom JVP treats fractional tangents as
  Cartesian (0.4 % error in d(stress)/dμ over 3 steps when it was used).
- The dynamics are piecewise smooth: a contact that opens or closes (its dashpot force
  jumps at closing), or starts or stops sliding, is a kink or a jump in the flow map; the
  tangent differentiates the branch the run is on, a finite difference of width 2h averages
  over every event within ±h. Both are the same derivative until events accumulate; the
  tangent also grows with the largest Lyapunov exponent of the granular flow, so over long
  horizons it measures chaos, not a usable sensitivity. Each :class:`Sensitivity` carries
  the horizon up to which the two agree.

The first interface, forward mode along μ for three outputs (:func:`run`, :func:`compare`,
:func:`meaningful_horizon`), is kept; it runs the engine's own chunks (lists rebuilt inside
them where needed).

Errors are loud: a non-finite state, an overlap beyond the limit, a neighbor-list overflow
or a stale list during a differentiated run raises :class:`granjax.dem.DEMError` naming the
assembly and the step.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from granjax._sensitivity_names import (  # noqa: F401 (the public names, JAX-free there)
    CRITICAL_PARAMETERS,
    CRITICAL_STATISTICS,
    CRITICAL_STEPS,
    FIELDS,
    MODES,
    OUTPUTS,
    PARAMETERS,
    REFUSED,
    check_critical,
    check_names,
    default_horizons,
)

__all__ = [
    # any parameter, any output
    "derivatives", "derivatives_of", "Sensitivity", "PARAMETERS", "FIELDS", "OUTPUTS",
    "REFUSED", "MODES", "check_names", "default_horizons", "named_outputs", "base_inputs",
    "params_at", "state_at",
    # critical-state derivatives
    "critical_state", "chosen_step", "paired_batch", "CriticalDerivative",
    "CRITICAL_STATISTICS", "CRITICAL_PARAMETERS", "CRITICAL_STEPS", "check_critical",
    # forward mode along mu against finite differences (the first interface)
    "QUANTITIES", "Trajectory", "Comparison", "outputs", "friction_tangent_params", "run",
    "with_friction", "rel_error", "rounding_floor", "compare", "meaningful_horizon",
]

#: The outputs of :func:`run` and :func:`compare` (per assembly; see the module docstring).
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
    old = params.law.friction
    mu = jnp.broadcast_to(jnp.asarray(friction, old.dtype), old.shape)
    if isinstance(old, jax.Array):  # where the old values were (a new jit signature else)
        mu = jax.device_put(mu, old.sharding)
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


# ---------------------------------------------------------------------------------------------
# Any parameter, any output: forward and reverse mode over chunks with fixed lists
# ---------------------------------------------------------------------------------------------

def named_outputs(state, params, tilted: bool = False) -> dict:
    """{name: scalar} of :data:`OUTPUTS` for one assembly's state (its stress is that of its
    last step); ``tilted``: the cell's shear strain from its tilt (else from its sides)."""
    s = state.stress
    s11, s22, s12 = s[0, 0], s[1, 1], 0.5 * (s[0, 1] + s[1, 0])
    total = s11 + s22
    if tilted:
        shear = (state.tilt + state.flips * state.box0[0] - state.tilt0) / state.box0[1]
    else:
        shear = state.box[1] / state.box0[1] - state.box[0] / state.box0[0]
    return {"s11": s11, "s22": s22, "s12": s12, "p": 0.5 * total,
            "q_over_p": (s11 - s22) / total, "tau_over_p": 2 * s12 / total,
            "porosity": state.porosity, "solid_fraction": 1.0 - state.porosity,
            "shear_strain": shear, "q": 0.5 * (s11 - s22) / params.pressure_target,
            "kinetic": state.kinetic}


def base_inputs(state, params, wrt: Sequence[str]) -> dict:
    """{name: (B,) or (B, N, ...)} the values of the inputs ``wrt`` in a batch: the
    parameters read back from ``params`` (``pressure`` as p0 / kn), ``position`` zero (a
    displacement), ``velocity`` the state's, ``radius`` the params'."""
    law = params.law
    zn = law.normal_damping
    safe = jnp.where(zn != 0, zn, 1)
    values = {
        "friction": law.friction, "kn": law.normal_stiffness,
        "kt_ratio": law.tangential_stiffness / law.normal_stiffness,
        "damping": zn, "tangential-damping": jnp.where(zn != 0, law.tangential_damping / safe, 0),
        "pressure": params.pressure_target / law.normal_stiffness,
        "increment": params.increment,
    }
    out = {}
    for w in wrt:
        if w in values:
            out[w] = jnp.asarray(values[w])
        elif w == "position":
            out[w] = jnp.zeros_like(state.velocity)
        elif w == "velocity":
            out[w] = jnp.asarray(state.velocity)
        else:
            out[w] = jnp.asarray(params.radius)
    return out


def _ratio(x, x0):
    """x / x0 (1 where x0 = 0: a field that is zero stays zero)."""
    return jnp.where(x0 != 0, x / jnp.where(x0 != 0, x0, 1), jnp.ones_like(x))


def params_at(params, x: dict, x0: dict):
    """One assembly's (or a batch's) :class:`~granjax.dem.integrator.Params` at the inputs
    ``x`` (those of :func:`base_inputs`; ``x0`` their base values): each derived leaf scaled
    by its input's ratio to the base, so that at ``x = x0`` the params are the same bits.

    - ``friction``, ``damping``, ``increment``: the leaf itself (the tangential damping in
      proportion to the normal one);
    - ``kn``: normal, tangential and Hertz stiffnesses scaled together; ``kt_ratio``: the
      tangential one;
    - ``tangential-damping``: the tangential damping ratio;
    - ``pressure``: the target and the servo gain scaled together;
    - ``radius``: the radii, masses (r^2) and inertias (r^4).
    """
    law = params.law
    changes = {}
    if "friction" in x:
        changes["friction"] = x["friction"]
    kn = _ratio(x["kn"], x0["kn"]) if "kn" in x else None
    kt = _ratio(x["kt_ratio"], x0["kt_ratio"]) if "kt_ratio" in x else None
    if kn is not None:
        changes.update(normal_stiffness=law.normal_stiffness * kn, hertz=law.hertz * kn)
    if kn is not None or kt is not None:
        f = (1 if kn is None else kn) * (1 if kt is None else kt)
        changes["tangential_stiffness"] = law.tangential_stiffness * f
    zn, zt = law.normal_damping, law.tangential_damping
    if "damping" in x:
        zt = zt * _ratio(x["damping"], x0["damping"])
        zn = x["damping"]
    if "tangential-damping" in x:
        f0 = x0["tangential-damping"]
        zt = jnp.where(f0 != 0, zt * _ratio(x["tangential-damping"], f0),
                       zn * x["tangential-damping"])
    if "damping" in x or "tangential-damping" in x:
        changes.update(normal_damping=zn, tangential_damping=zt)
    new = {"law": law._replace(**changes)} if changes else {}
    if "pressure" in x:
        f = _ratio(x["pressure"], x0["pressure"])
        new.update(pressure_target=params.pressure_target * f, gain=params.gain * f)
    if "increment" in x:
        new["increment"] = x["increment"]
    if "radius" in x:
        f = x["radius"] / x0["radius"]
        new.update(radius=x["radius"], mass=params.mass * f**2, inertia=params.inertia * f**4)
    return params._replace(**new)


def state_at(state, x: dict):
    """One assembly's state with the inputs ``position`` (a Cartesian displacement, mapped
    to fractional coordinates by the cell) and ``velocity`` of ``x`` (the forces are not
    re-evaluated here: the runs of :func:`derivatives_of` evaluate them at their start)."""
    from granjax.dem import neighbors

    if "position" in x:
        u = x["position"]
        box = state.box
        sy = u[:, 1] / box[1]
        sx = (u[:, 0] - state.tilt * sy) / box[0]
        state = state.set(position=neighbors.wrap(state.position + jnp.stack([sx, sy], -1)))
    if "velocity" in x:
        state = state.set(velocity=x["velocity"])
    return state


def _float_fields(state) -> tuple:
    """The names of the floating fields of a DEMState (the neighbor list apart): what a
    tangent or cotangent carries."""
    return tuple(f for f in state.__dataclass_fields__ if f != "neighbors"
                 and getattr(state, f) is not None  # a law's absent parts (no rolling)
                 and jnp.issubdtype(jnp.asarray(getattr(state, f)).dtype, jnp.inexact))


def _split(state, fields):
    return {f: getattr(state, f) for f in fields}


def _output_fn(outputs, tilted):
    """(state, params) -> (K,) the outputs of one assembly, in order."""
    def f(state, params):
        named = named_outputs(state, params, tilted)
        return jnp.stack([named[o] if isinstance(o, str) else jnp.asarray(o[1](state, params),
                                                                          state.stress.dtype)
                          for o in outputs])
    return f


class _Kernels(NamedTuple):
    start: object      # primal start (x, state0, x0, p0) -> (state, y)
    chunk: object      # primal chunk (x, state, x0, p0) -> (state, y)
    relist: object     # (x, state, x0, p0) -> state
    jvp_start: object  # (x, dx, state0, x0, p0) -> (state, dD, y, dy)
    jvp_chunk: object  # (x, dx, state, dD, x0, p0) -> (state, dD, y, dy)
    carry: object      # (old_idx, new_idx, dD) -> dD (the springs' tangents re-aligned)
    vjp_chunk: object  # (x, state, new_idx, cD, cy, x0, p0) -> (cx, cD)
    vjp_start: object  # (x, state0, cD, x0, p0) -> cx
    stale: object      # (state) -> (B,) bool: half the lists' skin used (rebuild them)


@functools.lru_cache(maxsize=16)
def _kernels(eng, n: int, outputs: tuple, fields: tuple) -> _Kernels:
    """The compiled pieces of :func:`derivatives` for chunks of ``n`` steps (each mapped
    over the batch's assemblies, one after the other: the CPU layout; the reverse chunk
    vmapped, a reverse pass being many more, smaller operations); the forward ones
    push one tangent (``jax.jvp``: several at once, vmapped or through ``jax.linearize``,
    were slower than one run per tangent, results/sensitivity/README.md)."""
    from granjax.dem import neighbors

    sim = eng.simulator
    out_fn = _output_fn(outputs, eng.tilted)

    def one_start(x, s0, x0, p0):
        params = params_at(p0, x, x0)
        st = sim.evaluate(state_at(s0, x), params)
        return st, out_fn(st, params)

    def one_chunk(x, s, x0, p0, remat=False):
        params = params_at(p0, x, x0)
        st = sim.fixed(s, params, n, remat)
        return st, out_fn(st, params)

    def batched(f):
        return jax.jit(lambda *a: lax.map(lambda b: f(*b), a))

    def one_relist(x, s, x0, p0):
        return sim.relist(s, params_at(p0, x, x0))

    def one_jvp_start(x, dx, s0, x0, p0):
        def f(x):
            st, y = one_start(x, s0, x0, p0)
            return (_split(st, fields), y), st

        (_, y), (dD, dy), st = jax.jvp(f, (x,), (dx,), has_aux=True)
        return st, dD, y, dy

    def one_jvp_chunk(x, dx, s, dD, x0, p0):
        def f(x, D):
            st, y = one_chunk(x, s.set(**D), x0, p0)
            return (_split(st, fields), y), st

        (_, y), (dD1, dy), st = jax.jvp(f, (x, _split(s, fields)), (dx, dD), has_aux=True)
        return st, dD1, y, dy

    def one_carry(old_idx, new_idx, dD):
        n_disks = dD["position"].shape[-2]
        return {**dD, "history": neighbors.carry_history(old_idx, dD["history"], new_idx,
                                                         n_disks)}

    def one_vjp_chunk(x, s, new_idx, cD, cy, x0, p0):
        n_disks = s.position.shape[0]

        def f(x, D):
            st, y = one_chunk(x, s.set(**D), x0, p0, remat=True)
            D1 = _split(st, fields)
            D1["history"] = neighbors.carry_history(st.neighbors.idx, D1["history"], new_idx,
                                                    n_disks)
            return D1, y

        _, pull = jax.vjp(f, x, _split(s, fields))
        return pull((cD, cy))

    def one_vjp_start(x, s0, cD, x0, p0):
        def f(x):
            st, _ = one_start(x, s0, x0, p0)
            return _split(st, fields)

        _, pull = jax.vjp(f, x)
        return pull(cD)[0]

    def one_stale(s):
        # the rebuild test with half the skin: a chunk starts with at least half of it left
        return neighbors.needs_rebuild(
            s.position, s.box, s.neighbors.reference_position, s.reference_box, eng.cutoff,
            0.5 * eng.skin, s.tilt if eng.tilted else None,
            s.reference_tilt if eng.tilted else None)

    # the reverse chunk vmapped over the batch (its many small operations then each cover
    # every assembly), its steps checkpointed; the forward pieces are faster mapped, as the
    # engine's steps are (results/sensitivity/README.md)
    return _Kernels(batched(one_start), batched(one_chunk), batched(one_relist),
                    batched(one_jvp_start), batched(one_jvp_chunk), batched(one_carry),
                    jax.jit(jax.vmap(one_vjp_chunk)), batched(one_vjp_start),
                    batched(one_stale))


class Sensitivity(NamedTuple):
    """The derivative of one output with respect to one input, per assembly.

    Attributes:
      output, wrt: the names.
      mode: ``"forward"`` or ``"reverse"``.
      horizons: (H,) steps at which it was taken.
      value: (H, B) the output.
      derivative: (H, B) d(output)/d(input) of each assembly's own input (a parameter), or
        for a per-disk input (:data:`FIELDS`) the directional derivative along
        ``direction``; ``gradient`` holds the whole map.
      gradient: for a per-disk input in reverse mode, (H, B, N, ...) d(output)/d(input);
        else None.
      direction: for a per-disk input, (B, N, ...) the unit direction of ``derivative``
        and of the finite difference (normal random, unit norm per assembly); else None.
      finite_difference: (H, B) the central difference (y(x + h) − y(x − h)) / 2h (one-sided
        (y(x + h) − y(x)) / h at an input that must stay >= 0 and is 0), or None.
      relative_error: (H,) :func:`rel_error` of derivative against finite_difference, the
        denominator floored at the difference's rounding level, or None.
      horizon: (B,) int, per assembly the largest horizon up to which (it and every shorter
        one) |derivative − finite_difference| <= max(tolerance · |finite_difference|, the
        difference's rounding level eps · max|f| / h); 0 where the first fails; or None.
      step: (B,) the finite difference's h in the input's units, or None.
      tangent_norm: forward mode: (H, B) the RMS over the disks of the positions' tangent
        (Cartesian, length per unit input), whose growth with strain measures the flow's
        largest Lyapunov exponent; reverse mode: None.
    """

    output: str
    wrt: str
    mode: str
    horizons: np.ndarray
    value: np.ndarray
    derivative: np.ndarray
    gradient: np.ndarray | None = None
    direction: np.ndarray | None = None
    finite_difference: np.ndarray | None = None
    relative_error: np.ndarray | None = None
    horizon: np.ndarray | None = None
    step: np.ndarray | None = None
    tangent_norm: np.ndarray | None = None


#: Inputs that must stay >= 0 (a central difference at 0 becomes one-sided).
_NONNEGATIVE = ("friction", "damping", "tangential-damping")


def _check_horizons(horizons) -> np.ndarray:
    hs = np.array(sorted({int(h) for h in np.atleast_1d(horizons)}))
    if hs.size == 0 or hs[0] < 1:
        raise ValueError(f"steps: horizons must be positive integers, got "
                         f"{np.atleast_1d(horizons).tolist()}")
    return hs


def _stale(kernels, state) -> bool:
    """Whether any assembly's lists have used half their skin (rebuilt before the next
    chunk: a chunk then fails only if its disks use the other half within it)."""
    return bool(np.any(np.asarray(kernels.stale(state))))


def _placement(state):
    """Where a batch's per-assembly inputs belong: the state's device, or its sharding of the
    assembly axis over several (None: a placement of another kind, left to jit)."""
    s = state.position.sharding
    if isinstance(s, jax.sharding.NamedSharding) and len(s.spec) > 0:
        return jax.sharding.NamedSharding(s.mesh, jax.sharding.PartitionSpec(s.spec[0]))
    if len(s.device_set) == 1:
        return next(iter(s.device_set))
    return None


def _placed(state, tree):
    """``tree`` committed where ``state`` is: an uncommitted array (one made from host values)
    where a committed one stood before is a new signature to jit, so every input's tangent
    or finite difference would compile the kernels again."""
    where = _placement(state)
    return tree if where is None else jax.device_put(tree, where)


def _primal(eng, state, params, x, x0, horizons, chunk, outputs, fields, stage):
    """(H, B, K) outputs of runs from ``state`` at the inputs ``x``."""
    from granjax.dem import engine

    x, x0 = _placed(state, (x, x0))
    k0 = _kernels(eng, 0, outputs, fields)
    st, _ = k0.start(x, state, x0, params)
    pieces = list(_pieces(horizons, chunk))
    values = []
    for p, (n, record) in enumerate(pieces):
        st, y = _kernels(eng, n, outputs, fields).chunk(x, st, x0, params)
        engine.raise_errors(st, stage)
        if record:
            values.append(np.asarray(y, np.float64))
        if p + 1 < len(pieces) and _stale(k0, st):
            st = k0.relist(x, st, x0, params)
    return np.stack(values)


def _forward(eng, state, params, x0, dx, horizons, chunk, outputs, fields, stage):
    """(values (H, B, K), tangents (H, B, K), the positions' tangent's RMS (H, B)) along the
    direction ``dx`` ({name: (B, ...)})."""
    from granjax.dem import engine

    x0, dx = _placed(state, (x0, dx))
    k0 = _kernels(eng, 0, outputs, fields)
    st, dd, _, _ = k0.jvp_start(x0, dx, state, x0, params)
    pieces = list(_pieces(horizons, chunk))
    values, tangents, norms = [], [], []
    for p, (n, record) in enumerate(pieces):
        st, dd, y, dy = _kernels(eng, n, outputs, fields).jvp_chunk(x0, dx, st, dd, x0, params)
        engine.raise_errors(st, stage)
        if record:
            values.append(np.asarray(y, np.float64))
            tangents.append(np.asarray(dy, np.float64))
            # the positions' tangent, Cartesian (the cell's sides; the tilt left out), RMS
            # over the disks: (B,)
            u = np.asarray(dd["position"], np.float64) * np.asarray(st.box, np.float64)[
                :, None, :]
            norms.append(np.sqrt(np.mean(np.sum(u**2, axis=-1), axis=-1)))
        if p + 1 < len(pieces) and _stale(k0, st):
            new = k0.relist(x0, st, x0, params)
            dd = k0.carry(st.neighbors.idx, new.neighbors.idx, dd)
            st = new
    return np.stack(values), np.stack(tangents), np.stack(norms)


def _reverse(eng, state, params, x0, horizons, chunk, outputs, fields, stage):
    """(values (H, B, K), {name: (H, K, B, ...)} gradients): one backward sweep per horizon
    and output, through the chunks' states kept at their starts (memory: one state per
    chunk, and one chunk's steps of one assembly inside its vjp)."""
    from granjax.dem import engine

    x0 = _placed(state, x0)
    k0 = _kernels(eng, 0, outputs, fields)
    st, _ = k0.start(x0, state, x0, params)
    pieces = list(_pieces(horizons, chunk))
    starts, ends, values, records = [], [], [], []
    for p, (n, record) in enumerate(pieces):
        starts.append(st)
        end, y = _kernels(eng, n, outputs, fields).chunk(x0, st, x0, params)
        engine.raise_errors(end, stage)
        if record:
            values.append(np.asarray(y, np.float64))
            records.append(p)
        st = k0.relist(x0, end, x0, params) if p + 1 < len(pieces) and _stale(k0, end) \
            else end
        ends.append(st.neighbors.idx)
    b, k = values[0].shape
    dtype = params.dt.dtype
    zero_d = jax.tree_util.tree_map(jnp.zeros_like, _split(starts[0], fields))
    grads = {w: [] for w in x0}
    for top in records:
        per_output = {w: [] for w in x0}
        for q in range(k):
            cy_top = jnp.zeros((b, k), dtype).at[:, q].set(1)
            cd, total = zero_d, jax.tree_util.tree_map(jnp.zeros_like, x0)
            for p in range(top, -1, -1):
                kern = _kernels(eng, pieces[p][0], outputs, fields)
                cy = cy_top if p == top else jnp.zeros_like(cy_top)
                cx, cd = kern.vjp_chunk(x0, starts[p], ends[p], cd, cy, x0, params)
                total = jax.tree_util.tree_map(jnp.add, total, cx)
            cx = k0.vjp_start(x0, state, cd, x0, params)
            total = jax.tree_util.tree_map(jnp.add, total, cx)
            for w in x0:
                per_output[w].append(np.asarray(total[w], np.float64))
        for w in x0:
            grads[w].append(np.stack(per_output[w]))
    return np.stack(values), {w: np.stack(v) for w, v in grads.items()}


def _directions(x0: dict, wrt, seed: int) -> dict:
    """{name: (B, N, ...)} a unit random direction per assembly for each per-disk input."""
    rng = np.random.default_rng(seed)
    out = {}
    for w in wrt:
        if w in FIELDS:
            shape = np.shape(x0[w])
            u = rng.standard_normal(shape)
            norm = np.sqrt(np.sum(u.reshape(shape[0], -1) ** 2, axis=1))
            out[w] = u / norm.reshape((-1,) + (1,) * (len(shape) - 1))
    return out


def _fd_steps(x0: dict, params, wrt, step: float) -> dict:
    """{name: (B,)} h of each input: ``step`` relative to |x0| for a parameter (``step``
    itself where x0 = 0), ``step`` d_small (or d_small / t_c for velocities) for a per-disk
    input."""
    out = {}
    length = np.asarray(params.length_unit, np.float64)
    for w in wrt:
        if w in FIELDS:
            scale = length / np.asarray(params.time_unit, np.float64) if w == "velocity" \
                else length
            out[w] = step * scale
        else:
            v = np.abs(np.asarray(x0[w], np.float64))
            out[w] = step * np.where(v > 0, v, 1.0)
    return out


def derivatives_of(eng, state, params, wrt: Sequence[str], outputs=("q_over_p",),
                   horizons: Sequence[int] = (100,), *, mode: str = "forward",
                   chunk: int = 100, check: bool = True, step: float = 1e-6,
                   tolerance: float = 0.01, seed: int = 0,
                   stage: str = "sensitivity") -> dict:
    """Derivatives of outputs after ``horizons`` steps of a batch with respect to inputs.

    The run from ``state`` (its forces first re-evaluated at the inputs,
    :meth:`Simulator.evaluate`) goes in chunks of at most ``chunk`` steps; inside a chunk
    the neighbor lists are held fixed (:meth:`Simulator.fixed`: a step that would need a
    rebuild stops the run loudly, as an overflow does), between chunks they are rebuilt and
    the springs (and their tangents or cotangents) carried over.

    - forward (``jax.jvp``): one tangent run per input (a parameter, or a random direction
      of a per-disk input), memory independent of the horizon, each a run and its tangent;
    - reverse (``jax.vjp``): the chunks' starting states are kept (memory grows with the
      number of chunks, not of steps); one backward sweep per output and horizon gives the
      derivative with respect to every input at once (the whole (N, 2) map of a per-disk
      input), each chunk's steps recomputed inside its vjp (``jax.checkpoint`` by chunk,
      and by step inside it).

    Args:
      eng: the engine of the stage (:func:`granjax.dem.engine.engine_for`; frictional where
        ``friction`` is differentiated).
      state, params: the batch at the start (leading assembly axis), its params.
      wrt: names of :data:`PARAMETERS` and :data:`FIELDS`.
      outputs: names of :data:`OUTPUTS` or (name, function(state, params) -> scalar) pairs.
      horizons: steps from the start at which to take the derivatives.
      mode: ``"forward"`` or ``"reverse"``.
      chunk: the most steps between list rebuilds (shorter if a disk moves half the skin in
        fewer; in reverse mode also the steps whose residuals one vjp holds).
      check: also the central finite differences (two plain runs per input) and the
        relative error and horizon of each derivative.
      step: the finite difference's relative h (:func:`_fd_steps`).
      tolerance: the relative error up to which a horizon counts as meaningful.
      seed: the seed of the per-disk inputs' directions.
      stage: the name in error messages.

    Returns:
      {(output name, input name): :class:`Sensitivity`}.

    Raises:
      ValueError: a bad name, horizon, chunk or step (before any run).
      DEMError: a loud failure of a run (naming the assembly and the step).
    """
    wrt, outputs = check_names(wrt, outputs, mode)
    hs = _check_horizons(horizons)
    if int(chunk) < 1:
        raise ValueError(f"chunk = {chunk} must be >= 1")
    if not step > 0:
        raise ValueError(f"step = {step} must be > 0 (the finite difference's relative h)")
    fields = _float_fields(state)
    x0 = base_inputs(state, params, wrt)
    dirs = _directions(x0, wrt, seed)
    names = [o if isinstance(o, str) else o[0] for o in outputs]
    b = np.shape(params.dt)[0]
    grads = None
    if mode == "forward":
        # one tangent run per input (the kernels compiled once: the tangents' structure is
        # the same for every input)
        deriv, growth = {}, {}
        for w in wrt:
            dx = {v: jnp.zeros_like(x0[v]) for v in wrt}
            dx[w] = jnp.asarray(dirs[w] if w in FIELDS else np.ones(b), x0[w].dtype)
            values, deriv[w], growth[w] = _forward(eng, state, params, x0, dx, hs,
                                                   int(chunk), outputs, fields, stage)
    else:
        values, grads = _reverse(eng, state, params, x0, hs, int(chunk), outputs, fields,
                                 stage)
        deriv, growth = {}, {}
        for w in wrt:
            g = grads[w]  # (H, K, B, ...)
            if w in FIELDS:
                u = dirs[w][None, None]
                d = np.sum((g * u).reshape(g.shape[:3] + (-1,)), axis=-1)
            else:
                d = g
            deriv[w] = np.moveaxis(d, 1, 2)  # (H, B, K)
    fd = rel = horizon = hsteps = None
    result = {}
    if check:
        hsteps = _fd_steps(x0, params, wrt, step)
        eps = float(jnp.finfo(params.dt.dtype).eps)
    for w in wrt:
        if check:
            h = hsteps[w]
            hb = jnp.asarray(h.reshape((-1,) + (1,) * (np.ndim(x0[w]) - 1)), x0[w].dtype)
            e = jnp.asarray(dirs[w], x0[w].dtype) if w in FIELDS else 1.0
            plus = {**x0, w: x0[w] + hb * e}
            one_sided = (np.asarray(x0[w]) == 0) if w in _NONNEGATIVE else np.zeros(b, bool)
            minus = {**x0, w: jnp.where(jnp.asarray(one_sided).reshape(np.shape(hb)), x0[w],
                                        x0[w] - hb * e)}
            yp = _primal(eng, state, params, plus, x0, hs, int(chunk), outputs, fields, stage)
            ym = _primal(eng, state, params, minus, x0, hs, int(chunk), outputs, fields,
                         stage)
            width = np.where(one_sided, 1.0, 2.0) * h  # (B,)
            fd = (yp - ym) / width[None, :, None]
        for k, name in enumerate(names):
            kw = {}
            if check:
                f, ad, dq = values[:, :, k], deriv[w][:, :, k], fd[:, :, k]
                floor = eps * np.max(np.abs(f) / h[None, :], axis=-1)
                rel = rel_error(ad, dq, floor)
                # agreement: within the tolerance, or within the difference's own rounding
                # level (below it the difference cannot contradict the derivative)
                per = np.abs(ad - dq) <= np.maximum(tolerance * np.abs(dq), floor[:, None])
                ok = np.cumprod(per, axis=0).astype(bool)  # (H, B)
                count = ok.sum(axis=0)
                horizon = np.where(count > 0, hs[np.maximum(count - 1, 0)], 0)
                kw = {"finite_difference": dq, "relative_error": rel, "horizon": horizon,
                      "step": h}
            grad = None
            if grads is not None and w in FIELDS:
                grad = grads[w][:, k]
            result[(name, w)] = Sensitivity(
                name, w, mode, hs, values[:, :, k], deriv[w][:, :, k], grad,
                dirs.get(w), tangent_norm=growth.get(w), **kw)
    return result


def derivatives(stage, assemblies, wrt: Sequence[str], outputs=("q_over_p",),
                steps: int = 1000, *, horizons: Sequence[int] | None = None,
                mode: str = "forward", chunk: int = 100, check: bool = True,
                step: float = 1e-6, tolerance: float = 0.01, seed: int = 0) -> dict:
    """Derivatives of a stage's outputs with respect to parameters or initial fields, after
    ``steps`` steps from the assemblies' states (:func:`derivatives_of` on the stage's
    recipe, :func:`granjax.dem.loop.prepare`).

    Args:
      stage: a :class:`granjax.dem.stages.Stage` (its strain is not used: the run is
        ``steps`` long), or a Scene (its biaxial stage).
      assemblies: :class:`granjax.dem.Assemblies` (a compaction's or packings' result).
      wrt, outputs, mode, chunk, check, step, tolerance, seed: as :func:`derivatives_of`.
      steps: the horizon (steps); ``horizons``: those checked (default
        :func:`default_horizons`, which ends at ``steps``).

    Returns:
      {(output name, input name): :class:`Sensitivity`}, on the first JAX device.
    """
    import dataclasses as _dc

    from granjax.dem import engine as _engine
    from granjax.dem import loop, stages
    from granjax.dem.scene import Scene

    wrt, outputs = check_names(wrt, outputs, mode)
    hs = default_horizons(steps, chunk) if horizons is None else _check_horizons(horizons)
    if isinstance(stage, Scene):
        stage = stages.Biaxial(strain=0.5)  # any reach: the run stops at the horizon
    if hasattr(stage, "strain") and getattr(stage, "cycles", None) is None:
        stage = _dc.replace(stage, strain=0.5)  # any reach: the run stops at the horizon
    asm = assemblies
    eng, params, state, _, _ = loop.prepare(stage, asm, chunk_length=int(chunk), devices=1)
    if eng.frictionless and "friction" in wrt:
        # the frictional kernel (the lists are the same jax-md object's: one list radius)
        eng = _engine.engine_for(asm.scene, stage.control, chunk_length=int(chunk), devices=1)
    params = params._replace(final_step=jnp.full_like(params.final_step, -1))
    device = jax.devices()[0]
    state, params = jax.device_put((state, params), device)
    return derivatives_of(eng, state, params, wrt, outputs, hs, mode=mode, chunk=chunk,
                          check=check, step=step, tolerance=tolerance, seed=seed,
                          stage=f"sensitivity ({stage.name})")


# ---------------------------------------------------------------------------------------------
# Beyond the horizon: critical-state derivatives by common-random-number differences
# ---------------------------------------------------------------------------------------------

class CriticalDerivative(NamedTuple):
    """A critical-state statistic's derivative with respect to one parameter, from paired
    runs of the same packings at θ(1 + h) and θ(1 − h), and at θ itself.

    Attributes:
      statistic, wrt: the names; step: the relative h.
      value: the statistic's mean over the packings at θ (the centre runs; without them the
        mean of the two runs of each, which the curvature lifts by S'' (hθ)² / 2).
      derivative: the mean over the packings of (S(θ(1 + h)) − S(θ(1 − h))) / (2 h θ).
      se: its standard error over the packings (the jackknife of the mean: std / sqrt(B)).
      per_packing: (B,) each packing's difference quotient; plus, minus: (B,) the statistic.
      centre: (B,) the statistic at θ, or None.
      value_se: the standard error of ``value`` over the packings (NaN for one packing).
      curvature: the mean over the packings of (S(θ(1 + h)) − 2 S(θ) + S(θ(1 − h))) / (hθ)²,
        or None without the centre runs.
    """

    statistic: str
    wrt: str
    step: float
    value: float
    derivative: float
    se: float
    per_packing: np.ndarray
    plus: np.ndarray
    minus: np.ndarray
    centre: np.ndarray | None = None
    value_se: float = float("nan")
    curvature: float | None = None


def _base_values(asm, stage) -> dict:
    """{parameter: (B,)} the packings' values of the critical-state parameters."""
    return {"friction": np.asarray(asm.friction, np.float64),
            "kt_ratio": np.asarray(asm.stiffness_ratio, np.float64),
            "damping": np.asarray(asm.damping, np.float64),
            "tangential-damping": np.asarray(asm.tangential_damping, np.float64),
            "pressure": np.asarray(asm.pressure, np.float64),
            "increment": np.asarray(stage.increments(asm.scene, asm.size), np.float64)}


def paired_batch(stage, assemblies, wrt: Sequence[str], steps: Sequence[float], *,
                 centre: bool = True):
    """The batch of :func:`critical_state`: with ``centre``, first every packing at θ (all
    parameters at their values), then every packing once per (parameter, h, sign), in that
    order (parameter outermost, then h, then + and −, then the packings), with its
    parameter at θ (1 ± h) and the others at their values. Returns (stage, Assemblies,
    [(parameter, h, plus indices (B,), minus indices (B,))], centre indices (B,) or None)."""
    import dataclasses as _dc

    b = assemblies.size
    base = _base_values(assemblies, stage)
    order, layout = [], []
    values = {k: [] for k in base}
    middle = None
    if centre:
        middle = np.arange(b)
        order.extend(range(b))
        for k, v in base.items():
            values[k].append(v)
    for w in wrt:
        for h in steps:
            idx = []
            for sign in (1.0, -1.0):
                idx.append(np.arange(len(order), len(order) + b))
                order.extend(range(b))
                for k, v in base.items():
                    values[k].append(v * (1 + sign * h) if k == w else v)
            layout.append((w, h, idx[0], idx[1]))
    big = assemblies.select(order)
    cat = {k: np.concatenate(v) for k, v in values.items()}
    big = _dc.replace(big, friction=cat["friction"], stiffness_ratio=cat["kt_ratio"],
                      damping=cat["damping"], tangential_damping=cat["tangential-damping"],
                      pressure=cat["pressure"])
    inc = cat["increment"]
    stage = _dc.replace(stage, increment=float(inc[0]) if np.all(inc == inc[0])
                        else tuple(inc.tolist()))
    return stage, big, layout, middle


def _critical_values(stats, name: str) -> np.ndarray:
    return {"mean_coordination": stats.mean_coordination,
            "rattler_fraction": stats.rattler_fraction, "q_over_p": stats.q_over_p,
            "porosity": stats.porosity, "solid_fraction": 1.0 - stats.porosity}[name]


def _se(x: np.ndarray) -> float:
    """The standard error of the mean over the packings (NaN for one)."""
    return float(np.std(x, ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")


def critical_state(stage, assemblies, wrt: Sequence[str],
                   statistics: Sequence[str] = CRITICAL_STATISTICS,
                   steps: Sequence[float] = CRITICAL_STEPS, *, out,
                   window: tuple[float, float] | None = None, snapshots: int = 5,
                   progress: bool = True, devices: int | None = None,
                   centre: bool = True) -> dict:
    """Derivatives of critical-state statistics with respect to parameters, where the
    tangent of the chaotic flow is useless: common-random-number central differences.

    Every packing runs at θ(1 + h) and θ(1 − h) for each parameter and relative step h, and
    once at θ (``centre``: the value at θ, unbiased by the curvature, and the curvature
    itself), all in one batch (:func:`paired_batch`); each statistic is its window mean per assembly
    (:func:`granjax.analysis.run_statistics`: n̄ and rattlers from the window's snapshots);
    each packing's difference quotient shares the packing (the common random numbers, which
    cancel the packing-to-packing spread), and their mean over the packings is the
    derivative, its jackknife standard error the spread of the quotients over sqrt(B).

    Choosing h: the quotient's bias grows as h² (the statistic's curvature), its standard
    error as 1/h (the runs decorrelate within a few hundred steps, so the difference keeps
    the statistic's own noise); :func:`chosen_step` takes the largest h whose estimate
    agrees with the smallest h's within two combined standard errors.

    Args:
      stage: the loading stage (its strain the run's end; a Biaxial or SimpleShear).
      assemblies: the packings (B), their parameters the base values θ.
      wrt: names of :data:`CRITICAL_PARAMETERS`.
      statistics: names of :data:`CRITICAL_STATISTICS`.
      steps: the relative steps h.
      out: the run folder (snapshots, history, checkpoint: the run resumes there).
      window: the critical-state window (strain; default ``granjax.runs.WINDOW`` scaled to
        the stage's strain: its last 36 %).
      snapshots: the window's snapshots per assembly (evenly spaced, both ends included),
        whose topology gives n̄ and the rattler fraction.
      progress, devices: as :func:`granjax.dem.shear`.
      centre: run every packing at θ too (one more run per packing).

    Returns:
      {(statistic, parameter, h): :class:`CriticalDerivative`}.
    """
    import dataclasses as _dc

    from granjax import analysis
    from granjax.dem import shear

    wrt, statistics, hs = check_critical(wrt, statistics, steps)
    end = float(stage.strain)
    if window is None:
        window = (0.64 * end, end)
    lo, hi = float(window[0]), float(window[1])
    if not 0 <= lo < hi <= end + 1e-12:
        raise ValueError(f"window = {window} must lie in [0, the stage's strain {end}]")
    paired_stage, big, layout, middle = paired_batch(stage, assemblies, wrt, hs,
                                                     centre=centre)
    if int(snapshots) < 1:
        raise ValueError(f"snapshots = {snapshots} must be >= 1")
    strains = tuple(float(s) for s in np.round(np.linspace(lo, hi, int(snapshots)), 12))
    scene = _dc.replace(big.scene, snapshot_strains=strains)
    shear(scene, big.with_scene(scene), out=out, stage=paired_stage, progress=progress,
          devices=devices, resume=(Path(out) / "checkpoint.npz").exists())
    stats = analysis.run_statistics(out, (lo, hi))
    base = _base_values(assemblies, stage)
    result = {}
    for w, h, plus, minus in layout:
        theta = base[w]
        for name in statistics:
            v = np.asarray(_critical_values(stats, name), np.float64)
            sp, sm = v[plus], v[minus]
            q = (sp - sm) / (2 * h * theta)
            se = _se(q)
            sc = None if middle is None else v[middle]
            mid = 0.5 * (sp + sm) if sc is None else sc
            curv = None if sc is None else float(np.mean((sp - 2 * sc + sm) / (h * theta)**2))
            result[(name, w, h)] = CriticalDerivative(
                name, w, h, float(np.mean(mid)), float(np.mean(q)), se, q, sp, sm, sc,
                _se(mid), curv)
    return result


def chosen_step(estimates: Sequence[CriticalDerivative]) -> CriticalDerivative:
    """The estimate of the largest h up to which (it and every smaller h) the estimates agree
    with the smallest h's within two combined standard errors: its bias is then below the
    noise, and a larger h has the smaller error."""
    ordered = sorted(estimates, key=lambda e: e.step)
    small = ordered[0]
    pick = small
    for e in ordered[1:]:
        if not abs(e.derivative - small.derivative) <= 2 * np.hypot(e.se, small.se):
            break
        pick = e
    return pick
