"""``granjax models``: every entropy model's distribution for one scene."""

from __future__ import annotations

import argparse
import json

from granjax import paper

HELP = "print the distributions of Models I, II and III for a scene"
DESCRIPTION = (
    "Solve Model I (MaxEnt voids and particles), Model II (packing prior) and Model III "
    "(MinXEnt, both readings) for a mean coordination number and a particle-size "
    "distribution. Defaults are the paper's scene (n̄ = 3.23, diameters 1.0/1.5 in number "
    "fractions 0.6923/0.3077, μ = 0.5, l_max = 14, n_max = 7)."
)


#: The flags of ``granjax models``: (flag, type, default, nargs, help); defaults are the paper's.
_ARGUMENTS = (
    ("--mean-coordination", float, paper.MEAN_COORDINATION, None,
     "mean coordination n̄ of load-bearing particles"),
    ("--diameters", float, [1.0, paper.DIAMETER_RATIO], "+",
     "particle diameters (length units; only ratios matter)"),
    ("--fractions", float, [0.6923, 0.3077], "+",
     "number fractions of the diameters (renormalised if they sum to within 1e-3 of 1)"),
    ("--friction", float, paper.FRICTION, None, "friction coefficient μ"),
    ("--l-max", int, paper.L_MAX, None, "largest void valence (Model I)"),
    ("--n-max", int, 7, None, "largest coordination (Model I)"),
    ("--n-cap", int, 12, None, "static cap on n for Models II/III (must exceed Model II's n_max)"),
)  # fmt: skip


def add_arguments(p: argparse.ArgumentParser) -> None:
    for flag, kind, default, nargs, text in _ARGUMENTS:
        p.add_argument(flag, type=kind, default=default, nargs=nargs, help=text)
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")


def _entry(values, probabilities, mean, entropy, multipliers, converged) -> dict:
    import numpy as np

    return {
        "values": [int(v) for v in np.asarray(values)],
        "probabilities": [float(x) for x in np.asarray(probabilities)],
        "mean": float(mean),
        "entropy": None if entropy is None else float(entropy),
        "multipliers": None if multipliers is None else [float(x) for x in np.asarray(multipliers)],
        "converged": bool(converged),
    }


def compute(args: argparse.Namespace) -> dict:
    """The JSON document of ``granjax models`` (keys: model1_voids, model1_particles, model2,
    model3 = {cell, spread}); each entry has values, probabilities, mean, entropy,
    multipliers, converged."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import compile_cache

    compile_cache.configure()  # the persistent compilation cache, unless turned off
    import numpy as np

    from granjax import entropy

    fractions = np.asarray(args.fractions, dtype=float)
    if len(args.diameters) != len(fractions):
        raise ValueError(
            f"--fractions needs one value per diameter: got {len(fractions)} fractions for "
            f"{len(args.diameters)} diameters"
        )
    if abs(fractions.sum() - 1) > 1e-3:
        raise ValueError(f"--fractions must sum to 1 (within 1e-3), got {fractions.sum()!r}")
    fractions = fractions / fractions.sum()
    nbar = args.mean_coordination

    def sol_entry(s):
        return _entry(s.values, s.marginal, s.mean, s.entropy, s.multipliers, s.converged)

    voids = entropy.maxent_voids(nbar, l_max=args.l_max)
    parts = entropy.maxent_particles(nbar, n_max=args.n_max)
    prior = entropy.packing_prior(args.diameters, fractions, args.friction, n_cap=args.n_cap)
    m = int(prior.n_max)
    p2 = prior.marginal[: m - 1]
    ent2 = -float(np.sum(np.where(p2 > 0, p2 * np.log(np.where(p2 > 0, p2, 1)), 0)))
    model2 = _entry(prior.values[: m - 1], p2, prior.mean, ent2, None, True)
    model3 = {}
    for reading in entropy.READINGS:
        s = entropy.minxent_particles(nbar, p2, reading=reading)
        model3[reading] = sol_entry(s)
    return {
        "model1_voids": sol_entry(voids),
        "model1_particles": sol_entry(parts),
        "model2": model2,
        "model3": model3,
    }


def _table(name: str, e: dict, key: str) -> str:
    lines = [f"{name}", f"  {key:>4}  probability"]
    for v, p in zip(e["values"], e["probabilities"], strict=True):
        lines.append(f"  {v:>4}  {p:.6f}")
    mult = "—" if e["multipliers"] is None else ", ".join(f"{x:+.6g}" for x in e["multipliers"])
    ent = "—" if e["entropy"] is None else f"{e['entropy']:.6f}"
    lines.append(
        f"  mean {e['mean']:.6f}   entropy {ent}   multipliers ({mult})   "
        f"converged {e['converged']}"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import sys

    from granjax._commands._checks import check_models

    if check_models(args):  # before JAX starts
        return 2
    try:
        doc = compute(args)
    except (ValueError, RuntimeError) as exc:
        print(f"granjax models: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(
        f"Scene: n̄ = {args.mean_coordination}, diameters {args.diameters}, fractions "
        f"{args.fractions}, μ = {args.friction}\n"
    )
    print(_table("Model I, voids (MaxEnt; entropy of the (l, ΔM) joint)", doc["model1_voids"], "l"))
    print()
    print(_table("Model I, particles (MaxEnt, dual graph)", doc["model1_particles"], "n"))
    print()
    print(_table("Model II, packing prior (entropy of P_n)", doc["model2"], "n"))
    for reading, e in doc["model3"].items():
        print()
        print(_table(f"Model III, MinXEnt ({reading} reading)", e, "n"))
    return 0
