"""Where each solver method fails: damped Newton, undamped Newton, gradient descent.

For Model I (voids, l_max ∈ {8, 14, 20}; particles, n_max = 7) the script sweeps n̄ over
its whole feasible range and starts every method from the default start (λ = 0) and from
far starts (|λ| up to 30 in eight directions). Each solve is one member of a single
vmapped call (``throw=False``), so a failure is data: ``converged``, ``iterations``,
``residual``. Writes ``results/stability_map/``: ``stability.json`` (per case: converged
fraction, iteration statistics, failure kinds) and ``stability_map.png``.

Run:  python experiments/stability_map.py [--points 200] [--max-iter 100] [--out results]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from granjax import entropy, io, plotting  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Config:
    points: int = 120
    max_iter: int = 100
    gradient_max_iter: int = 20000  # a second, long run of the linear method
    radii: tuple[float, ...] = (3.0, 10.0, 30.0)
    directions: int = 8
    out: str = "results"


def starts(cfg: Config) -> np.ndarray:
    """(S, 2) starting multipliers: the default (0, 0) first, then the far starts."""
    angles = 2 * np.pi * np.arange(cfg.directions) / cfg.directions
    far = [(r * np.cos(a), r * np.sin(a)) for r in cfg.radii for a in angles]
    return np.array([(0.0, 0.0), *far])


def sweep(problem: str, bound: int, method: str, cfg: Config, max_iter: int | None = None):
    max_iter = cfg.max_iter if max_iter is None else max_iter
    if problem == "voids":
        lo, hi = 2 * bound / (bound - 2), 6.0

        def solve(n, lam0):
            return entropy.maxent_voids(
                n, l_max=bound, method=method, initial=lam0, max_iter=max_iter, throw=False
            )
    else:
        lo, hi = 2.0, float(bound)

        def solve(n, lam0):
            return entropy.maxent_particles(
                n, n_max=bound, method=method, initial=lam0, max_iter=max_iter, throw=False
            )

    span = hi - lo
    ns = np.linspace(lo + 1e-4 * span, hi - 1e-4 * span, cfg.points)
    lam0 = starts(cfg)
    f = jax.jit(jax.vmap(jax.vmap(solve, in_axes=(None, 0)), in_axes=(0, None)))
    sol = f(jnp.asarray(ns), jnp.asarray(lam0))
    conv = np.asarray(sol.converged)  # (points, starts)
    its = np.asarray(sol.iterations)
    finite = np.isfinite(np.asarray(sol.multipliers)).all(axis=-1)
    res = np.asarray(sol.residual)
    kinds = np.where(
        conv,
        "converged",
        np.where(~finite, "non-finite", np.where(its >= max_iter, "max_iter", "stalled")),
    )
    return ns, lam0, conv, its, res, kinds


def summarise(conv, its, kinds):
    d = {
        "default_start": {
            "converged_fraction": float(conv[:, 0].mean()),
            "iterations_max": int(its[conv[:, 0], 0].max()) if conv[:, 0].any() else None,
            "iterations_median": float(np.median(its[conv[:, 0], 0])) if conv[:, 0].any() else None,
        },
        "far_starts": {
            "converged_fraction": float(conv[:, 1:].mean()),
            "iterations_max": int(its[:, 1:][conv[:, 1:]].max()) if conv[:, 1:].any() else None,
        },
        "failures": {k: int((kinds == k).sum()) for k in ("non-finite", "max_iter", "stalled")},
    }
    return d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=Config.points)
    ap.add_argument("--max-iter", type=int, default=Config.max_iter)
    ap.add_argument("--out", default=Config.out)
    args = ap.parse_args(argv)
    cfg = Config(points=args.points, max_iter=args.max_iter, out=args.out)
    out = Path(cfg.out) / "stability_map"
    cases = [("voids", 8), ("voids", 14), ("voids", 20), ("particles", 7)]
    doc = {"config": dataclasses.asdict(cfg), "starts": starts(cfg).tolist(), "cases": []}
    panels = []
    for problem, bound in cases:
        runs = [(m, cfg.max_iter) for m in entropy.METHODS]
        runs.append(("gradient", cfg.gradient_max_iter))
        for method, max_iter in runs:
            ns, lam0, conv, its, res, kinds = sweep(problem, bound, method, cfg, max_iter)
            s = summarise(conv, its, kinds)
            s.update(
                problem=problem,
                bound=bound,
                method=method,
                max_iter=max_iter,
                n_range=[float(ns[0]), float(ns[-1])],
            )
            if max_iter != cfg.max_iter:
                method = f"{method} (max_iter {max_iter})"
            doc["cases"].append(s)
            panels.append(
                (
                    f"{problem} {'l' if problem == 'voids' else 'n'}_max={bound}",
                    method,
                    ns,
                    conv,
                    its,
                )
            )
            print(
                f"{problem:9s} bound={bound:2d} {method:28s} default start: "
                f"{100 * s['default_start']['converged_fraction']:5.1f}% converged "
                f"(max {s['default_start']['iterations_max']} it); far starts: "
                f"{100 * s['far_starts']['converged_fraction']:5.1f}%; failures {s['failures']}"
            )
    io.atomic_write_json(out / "stability.json", doc)
    fig = plotting.plot_stability_map(panels, max_iter=max(cfg.max_iter, cfg.gradient_max_iter))
    plotting.save_png(fig, out / "stability_map.png", dpi=120)
    print(f"wrote {out}/stability.json and stability_map.png")


if __name__ == "__main__":
    main()
