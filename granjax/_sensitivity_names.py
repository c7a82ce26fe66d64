"""The names :mod:`granjax.sensitivity` differentiates and refuses, and their checks, without
JAX (the command line checks its arguments before JAX starts)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Scalar parameters (one value per assembly), named as ``granjax shear``'s flags without
#: dashes, plus ``kn`` and ``kt_ratio``; each the Params leaves it moves (see :func:`params_at`).
PARAMETERS = {
    "friction": "the Coulomb friction coefficient mu",
    "kn": "the contact stiffness kn at a fixed time step, target pressure and strain rate "
          "(kn / p varies; the Hertz law's stiffness scales with it)",
    "kt_ratio": "kt / kn (kn fixed)",
    "damping": "the normal damping ratio (the tangential one keeps its fraction of it)",
    "tangential-damping": "the tangential damping ratio as a fraction of the normal one",
    "pressure": "the target mean stress p0 / kn, the servo gain in proportion to it (as "
                "granjax shear sets it)",
    "increment": "the strain per step",
}
#: Per-disk inputs: the initial state's positions and velocities, and the radii.
FIELDS = {
    "position": "(N, 2) Cartesian displacement of the initial positions (length)",
    "velocity": "(N, 2) initial peculiar velocities (length / time)",
    "radius": "(N,) radii (length); masses in proportion to r^2, inertias to r^4",
}
#: The named outputs, each a smooth function of one assembly's state (history.csv's
#: columns where they share a name): stresses (force / length), ratios, porosity.
OUTPUTS = ("s11", "s22", "s12", "p", "q_over_p", "tau_over_p", "porosity", "solid_fraction",
           "shear_strain", "q", "kinetic")
#: Outputs that are not differentiated, and why.
REFUSED = {
    "contacts_per_disk": "piecewise constant (a count: its derivative is zero wherever it "
                         "exists); use the critical-state estimator (critical_state)",
    "contacts": "piecewise constant (a count); use the critical-state estimator",
    "rattler_fraction": "piecewise constant (a count); use the critical-state estimator",
    "assembly": "not a function of the state (the assembly's index)",
    "strain": "not a function of the state (the stage's strain counts steps)",
    "path_strain": "not a function of the state (counts steps)",
    "inertial_number": "a constant of the run (set by the increment, dt and p0, not the state)",
}
#: The modes of differentiation: forward (``jax.jvp``) and reverse (``jax.vjp``).
MODES = ("forward", "reverse")


def _canonical_parameter(name: str) -> str:
    n = str(name).replace("_", "-")
    return "kt_ratio" if n == "kt-ratio" else n


def check_names(wrt: Sequence[str], outputs, mode: str = "forward") -> tuple:
    """(wrt, outputs) checked and in canonical form (``tangential_damping`` ->
    ``tangential-damping``); an output may be a name of :data:`OUTPUTS` or a ``(name,
    function)`` pair, the function ``(state, params) -> scalar`` of one assembly.

    Raises:
      ValueError: an unknown parameter or output, a refused output (the reason), a mode
        other than :data:`MODES`, nothing to differentiate.
    """
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r} is not one of {MODES}")
    names = tuple(_canonical_parameter(w) for w in wrt)
    if not names:
        raise ValueError("wrt: no parameter given (allowed: "
                         f"{', '.join(list(PARAMETERS) + list(FIELDS))})")
    for w in names:
        if w not in PARAMETERS and w not in FIELDS:
            raise ValueError(f"wrt: {w!r} is not a parameter (allowed: "
                             f"{', '.join(list(PARAMETERS) + list(FIELDS))})")
    if len(set(names)) != len(names):
        raise ValueError(f"wrt: {list(names)} names a parameter twice")
    outs = []
    for o in outputs:
        if isinstance(o, tuple):
            if len(o) != 2 or not callable(o[1]):
                raise ValueError(f"output {o!r}: a (name, function) pair expected")
            outs.append((str(o[0]), o[1]))
            continue
        if o in REFUSED:
            raise ValueError(f"output {o!r} is refused: {REFUSED[o]}")
        if o not in OUTPUTS:
            raise ValueError(f"output {o!r} is not an output (allowed: {', '.join(OUTPUTS)}, "
                             "or a (name, function) pair)")
        outs.append(o)
    if not outs:
        raise ValueError(f"outputs: none given (allowed: {', '.join(OUTPUTS)})")
    return names, tuple(outs)


def default_horizons(steps: int, chunk: int) -> np.ndarray:
    """The horizons checked up to ``steps``: ``chunk`` times 1, 3, 10, 30, ... below
    ``steps``, and ``steps`` (so that every piece but the last is one chunk long)."""
    steps, chunk = int(steps), int(chunk)
    if steps < 1:
        raise ValueError(f"steps = {steps} must be >= 1")
    if chunk < 1:
        raise ValueError(f"chunk = {chunk} must be >= 1")
    hs, k = [], 0
    while True:
        m = (1, 3)[k % 2] * 10 ** (k // 2)
        if m * chunk >= steps:
            break
        hs.append(m * chunk)
        k += 1
    return np.array(hs + [steps])


#: The critical-state statistics (window means per assembly,
#: :func:`granjax.analysis.run_statistics`): n̄ and the rattler fraction from the window's
#: snapshots, q/p, τ/p... from the history.
CRITICAL_STATISTICS = ("mean_coordination", "rattler_fraction", "q_over_p", "porosity",
                       "solid_fraction")
#: The parameters the critical-state estimator varies (per-assembly values of a batch).
CRITICAL_PARAMETERS = ("friction", "kt_ratio", "damping", "tangential-damping", "pressure",
                       "increment")
#: The relative steps h tried by default.
CRITICAL_STEPS = (0.05, 0.1, 0.2)


def check_critical(wrt: Sequence[str], statistics: Sequence[str], steps: Sequence[float]):
    """(wrt, statistics, steps) checked for :func:`critical_state` (canonical names).

    Raises:
      ValueError: an unknown or unsupported parameter (``kn``: its time step is the
        scene's, one for the batch; under the linear law the critical state depends on kn
        only through kn / p0, which ``pressure`` varies), an unknown statistic, a step
        outside (0, 1).
    """
    names = tuple(_canonical_parameter(w) for w in wrt)
    if not names:
        raise ValueError(f"wrt: no parameter given (allowed: {', '.join(CRITICAL_PARAMETERS)})")
    for w in names:
        if w == "kn":
            raise ValueError("wrt: 'kn' is not varied at the critical state (its time step is "
                             "the scene's, one for a batch; under the linear law the critical "
                             "state depends on kn only through kn / p0: use 'pressure')")
        if w not in CRITICAL_PARAMETERS:
            raise ValueError(f"wrt: {w!r} is not a critical-state parameter (allowed: "
                             f"{', '.join(CRITICAL_PARAMETERS)})")
    if len(set(names)) != len(names):
        raise ValueError(f"wrt: {list(names)} names a parameter twice")
    for s in statistics:
        if s not in CRITICAL_STATISTICS:
            raise ValueError(f"statistic {s!r} is not a critical-state statistic (allowed: "
                             f"{', '.join(CRITICAL_STATISTICS)})")
    if not statistics:
        raise ValueError("statistics: none given")
    hs = tuple(float(h) for h in steps)
    if not hs or any(not 0 < h < 1 for h in hs):
        raise ValueError(f"step = {list(hs)} must be in (0, 1) (a relative h)")
    return names, tuple(statistics), hs
