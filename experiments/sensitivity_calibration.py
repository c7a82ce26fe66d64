"""Calibration by gradient through the DEM: recover kn, kt/kn and μ from a small-strain
stress–strain response made by the toolkit with hidden values.

The target: the biaxial stress response (σ11, σ22 at every ``--every`` steps up to strain
``--strain``, and so its secant moduli) of ``--assemblies`` packings of ``--disks`` disks
sheared at the hidden (kn, kt/kn, μ) = ``--truth`` (kn as a factor on the packings' contact
stiffness at a fixed time step, pressure and strain rate: :data:`granjax.sensitivity.
PARAMETERS`). From each of three starting points, adam (optax) on the logarithms of the
three parameters minimises the mean squared stress misfit over p0², its gradient from three
forward-mode tangent runs per iteration (:func:`granjax.sensitivity.derivatives_of`, the
chain rule through the misfit). Reported per start: the values recovered, their relative
errors, the iterations, the simulated steps and the wall time.

Writes ``results/sensitivity/calibration_dem.json`` and ``calibration_dem.md``.

Run:  python experiments/sensitivity_calibration.py [--disks 200] [--assemblies 4]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

from granjax import io, sensitivity  # noqa: E402
from granjax.dem import Biaxial, Scene, compact, loop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WRT = ("kn", "kt_ratio", "friction")
STARTS = ((0.7, 1.4, 0.7), (1.5, 0.5, 0.3), (1.0, 1.0, 0.5))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disks", type=int, default=200)
    p.add_argument("--assemblies", type=int, default=4)
    p.add_argument("--increment", type=float, default=1e-5)
    p.add_argument("--strain", type=float, default=1e-3)
    p.add_argument("--every", type=int, default=10)
    p.add_argument("--truth", type=float, nargs=3, default=(1.25, 0.8, 0.4),
                   metavar=("KN", "KT_RATIO", "MU"))
    p.add_argument("--iterations", type=int, default=600)
    p.add_argument("--learning-rate", type=float, default=0.05)
    p.add_argument("--tolerance", type=float, default=0.02)
    p.add_argument("--out", type=Path, default=ROOT / "results" / "sensitivity")
    args = p.parse_args(argv)
    scene = Scene(increment=args.increment).with_disks(args.disks)
    t0 = time.perf_counter()
    packed = compact(scene, range(args.assemblies), progress=False)
    t_compact = time.perf_counter() - t0
    stage = Biaxial(increment=args.increment, strain=0.5)
    eng, params0, state, _, _ = loop.prepare(stage, packed, chunk_length=args.every,
                                             devices=1)
    params0 = params0._replace(final_step=jnp.full_like(params0.final_step, -1))
    steps = int(round(args.strain / args.increment))
    horizons = np.arange(args.every, steps + 1, args.every)
    outputs = ("s11", "s22")
    fields = sensitivity._float_fields(state)
    x0 = sensitivity.base_inputs(state, params0, WRT)
    b = args.assemblies
    p0 = float(np.asarray(params0.pressure_target)[0])

    def at(values):
        """{name: (B,)} inputs at (kn factor, kt/kn, μ)."""
        kn, kt, mu = values
        return {"kn": x0["kn"] * kn, "kt_ratio": jnp.full((b,), kt, x0["kt_ratio"].dtype),
                "friction": jnp.full((b,), mu, x0["friction"].dtype)}

    def response(values):
        x = at(values)
        y = sensitivity._primal(eng, state, params0, x, x0, horizons, args.every, outputs,
                                fields, "calibration")
        return y  # (H, B, 2)

    target = response(args.truth)
    steps_simulated = 0

    def loss_and_grad(u):
        nonlocal steps_simulated
        values = np.exp(u)
        params = sensitivity.params_at(params0, at(values), x0)
        d = sensitivity.derivatives_of(eng, state, params, WRT, outputs, horizons,
                                       chunk=args.every, check=False)
        steps_simulated += len(WRT) * steps
        y = np.stack([d[(o, WRT[0])].value for o in outputs], axis=-1)
        r = (y - target) / p0
        loss = float(np.mean(r**2))
        grad = []
        for k, w in enumerate(WRT):
            dy = np.stack([d[(o, w)].derivative for o in outputs], axis=-1) / p0
            dtheta = np.mean(2 * r * dy)  # d loss / d (the batch's common value)
            scale = float(np.asarray(x0["kn"])[0]) if w == "kn" else 1.0
            grad.append(dtheta * scale * values[k])  # d / d ln(value)
        return loss, np.asarray(grad), values

    runs = []
    for start in STARTS:
        t0 = time.perf_counter()
        steps_simulated = 0
        u = jnp.log(jnp.asarray(start, jnp.float64))
        opt = optax.adam(args.learning_rate)
        state_opt = opt.init(u)
        trace = []
        for it in range(args.iterations):
            loss, grad, values = loss_and_grad(np.asarray(u))
            trace.append({"iteration": it, "loss": loss, "values": values.tolist()})
            updates, state_opt = opt.update(jnp.asarray(grad), state_opt)
            u = optax.apply_updates(u, updates)
        final = np.exp(np.asarray(u))
        loss, _, _ = loss_and_grad(np.asarray(u))
        err = (final - np.asarray(args.truth)) / np.asarray(args.truth)
        runs.append({"start": list(start), "recovered": final.tolist(),
                     "relative_error": err.tolist(), "final_loss": loss,
                     "iterations": args.iterations, "steps_simulated": steps_simulated,
                     "wall_seconds": time.perf_counter() - t0,
                     "trace": trace[:: max(1, args.iterations // 30)]})
        print(f"start {start}: recovered {np.round(final, 4).tolist()}, rel. errors "
              f"{np.round(err, 4).tolist()}, loss {loss:.3g}, {runs[-1]['wall_seconds']:.0f} s",
              flush=True)
    # identifiability at the truth: the misfit's Jacobian in ln(parameter) (its columns
    # d r / d ln theta over every horizon, assembly and component), its singular values, and
    # for each parameter the misfit a 1 % change makes alone
    params = sensitivity.params_at(params0, at(np.asarray(args.truth)), x0)
    d = sensitivity.derivatives_of(eng, state, params, WRT, outputs, horizons,
                                   chunk=args.every, check=False)
    cols = []
    for k, w in enumerate(WRT):
        dy = np.stack([d[(o, w)].derivative for o in outputs], axis=-1) / p0
        scale = float(np.asarray(x0["kn"])[0]) if w == "kn" else 1.0
        cols.append((dy * scale * args.truth[k]).ravel())
    jac = np.stack(cols, axis=1) / np.sqrt(cols[0].size)  # rms over the residuals
    sv = np.linalg.svd(jac, compute_uv=False)
    identifiability = {"singular_values": sv.tolist(),
                       "rms_misfit_per_percent": {w: float(0.01 * np.linalg.norm(jac[:, k]))
                                                  for k, w in enumerate(WRT)},
                       "condition_number": float(sv[0] / sv[-1])}
    doc = {"scene": {"disks": args.disks, "assemblies": b, "increment": args.increment,
                     "strain": args.strain, "dtype": "float64", "stage": "biaxial"},
           "parameters": list(WRT), "truth": list(args.truth), "outputs": list(outputs),
           "horizons": horizons.tolist(), "learning_rate": args.learning_rate,
           "tolerance": args.tolerance, "runs": runs, "identifiability": identifiability,
           "wall_seconds": {"compaction": t_compact}}
    args.out.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out / "calibration_dem.json", doc)
    (args.out / "calibration_dem.md").write_text(section(doc), encoding="utf-8")
    print(section(doc))
    return 0


def section(doc: dict) -> str:
    tol = doc["tolerance"]
    lines = ["| start (kn, kt/kn, μ) | recovered | rel. errors | within "
             f"{tol:.0%} | loss | steps simulated | wall |", "|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        ok = all(abs(e) <= tol for e in r["relative_error"])
        lines.append(
            f"| {', '.join(f'{v:g}' for v in r['start'])} | "
            f"{', '.join(f'{v:.4f}' for v in r['recovered'])} | "
            f"{', '.join(f'{e:+.2%}' for e in r['relative_error'])} | {'yes' if ok else 'no'} "
            f"| {r['final_loss']:.2e} | {r['steps_simulated']:,} | "
            f"{r['wall_seconds']:.0f} s |")
    s = doc["scene"]
    head = (f"Hidden (kn, kt/kn, μ) = ({', '.join(f'{v:g}' for v in doc['truth'])}); target: "
            f"σ11 and σ22 every {doc['horizons'][0]} steps to strain {s['strain']:g} of "
            f"{s['assemblies']} packings of {s['disks']} disks (biaxial, increment "
            f"{s['increment']:g}); adam (learning rate {doc['learning_rate']:g}) on the "
            "logarithms, the gradient from three forward-mode tangent runs per iteration.\n\n")
    ident = doc["identifiability"]
    per = ident["rms_misfit_per_percent"]
    tail = ("\n\nIdentifiability at the truth: a 1 % change of one parameter alone moves the "
            "stresses by (rms, over p0) " + ", ".join(f"{w} {v:.2e}" for w, v in per.items())
            + f"; the misfit's Jacobian in the logarithms has condition number "
            f"{ident['condition_number']:.0f}.")
    return head + "\n".join(lines) + tail + "\n"


if __name__ == "__main__":
    sys.exit(main())
