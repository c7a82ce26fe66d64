"""Exact derivatives through the entropy models, checked against finite differences.

Derivatives (float64, implicit differentiation through every Newton solve):

- d n̄_II / dμ                       (Model II mean coordination against friction)
- d P_n^II / d(size ratio)           (large/small diameter ratio, paper: 1.5)
- d P_n^III / dμ                      (Model III through its Model II prior)
- d P_n^III / d n̄                    (Model III against the measured mean coordination)
- the same with Model II's pre-knowledge (mean deficits 162°/172°, paper Section 3)

each beside a central finite difference of two solves, with the largest relative
disagreement. Writes ``results/sensitivity_models/sensitivity.json`` and
``sensitivity.png`` (dP_n/dμ for Models II and III, and dP_n^III/dn̄).

Run:  python experiments/sensitivity_models.py [--friction 0.5] [--mean-coordination 3.23]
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
    friction: float = 0.5
    mean_coordination: float = 3.23
    size_ratio: float = 1.5
    small_fraction: float = 2.25 / 3.25
    reading: str = "cell"
    fd_step: float = 1e-6
    out: str = "results"


def _models(cfg: Config):
    fr = jnp.asarray([cfg.small_fraction, 1 - cfg.small_fraction])

    def prior(mu, ratio, deficits=None):
        return entropy.packing_prior(
            jnp.stack([jnp.ones_like(ratio), ratio]), fr, mu, mean_deficit=deficits
        )

    def p3(nbar, mu, deficits=None):
        q = prior(mu, jnp.asarray(cfg.size_ratio), deficits)
        return entropy.minxent_particles(nbar, q, reading=cfg.reading).marginal

    return prior, p3


def _pair(name, exact, fd):
    exact = np.atleast_1d(np.asarray(exact, dtype=float))
    fd = np.atleast_1d(np.asarray(fd, dtype=float))
    scale = np.maximum(np.abs(fd), 1e-8)
    return {
        "quantity": name,
        "exact": exact.tolist(),
        "finite_difference": fd.tolist(),
        "max_rel_diff": float(np.max(np.abs(exact - fd) / scale)),
    }


def run(cfg: Config) -> dict:
    prior, p3 = _models(cfg)
    h = cfg.fd_step
    mu, ratio, nbar = cfg.friction, cfg.size_ratio, cfg.mean_coordination
    deficits = jnp.asarray(np.radians([162.0, 172.0]))
    rows = []

    def nbar2(m):
        return prior(m, jnp.asarray(ratio)).mean

    rows.append(
        _pair(
            "d nbar_II / d mu",
            jax.grad(nbar2)(mu),
            (nbar2(mu + h) - nbar2(mu - h)) / (2 * h),
        )
    )

    def p2_ratio(r):
        return prior(jnp.asarray(mu), r).marginal

    rows.append(
        _pair(
            "d P_n^II / d size_ratio",
            jax.jacfwd(p2_ratio)(jnp.asarray(ratio)),
            (p2_ratio(ratio + h) - p2_ratio(ratio - h)) / (2 * h),
        )
    )
    rows.append(
        _pair(
            "d P_n^III / d mu",
            jax.jacfwd(lambda m: p3(nbar, m))(mu),
            (p3(nbar, mu + h) - p3(nbar, mu - h)) / (2 * h),
        )
    )
    rows.append(
        _pair(
            "d P_n^III / d nbar",
            jax.jacfwd(lambda n: p3(n, mu))(nbar),
            (p3(nbar + h, mu) - p3(nbar - h, mu)) / (2 * h),
        )
    )

    def nbar2_pk(m):
        return prior(m, jnp.asarray(ratio), deficits).mean

    rows.append(
        _pair(
            "d nbar_II(pre-knowledge) / d mu",
            jax.grad(nbar2_pk)(mu),
            (nbar2_pk(mu + h) - nbar2_pk(mu - h)) / (2 * h),
        )
    )
    plain = prior(jnp.asarray(mu), jnp.asarray(ratio))
    pk = prior(jnp.asarray(mu), jnp.asarray(ratio), deficits)
    return {
        "config": dataclasses.asdict(cfg),
        "derivatives": rows,
        "model2": {
            "values": np.asarray(plain.values).tolist(),
            "plain": np.asarray(plain.marginal).tolist(),
            "plain_mean": float(plain.mean),
            "plain_mean_deficit_deg": np.degrees(np.asarray(plain.mean_deficit)).tolist(),
            "pre_knowledge": np.asarray(pk.marginal).tolist(),
            "pre_knowledge_mean": float(pk.mean),
            "pre_knowledge_tilt": np.asarray(pk.tilt).tolist(),
        },
        "_jac": {
            "dp2_dmu": np.asarray(jax.jacfwd(lambda m: prior(m, jnp.asarray(ratio)).marginal)(mu)),
            "dp3_dmu": np.asarray(jax.jacfwd(lambda m: p3(nbar, m))(mu)),
            "dp3_dnbar": np.asarray(jax.jacfwd(lambda n: p3(n, mu))(nbar)),
            "values": np.asarray(plain.values),
        },
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--friction", type=float, default=Config.friction)
    ap.add_argument("--mean-coordination", type=float, default=Config.mean_coordination)
    ap.add_argument("--reading", default=Config.reading, choices=entropy.READINGS)
    ap.add_argument("--out", default=Config.out)
    args = ap.parse_args(argv)
    cfg = Config(
        friction=args.friction,
        mean_coordination=args.mean_coordination,
        reading=args.reading,
        out=args.out,
    )
    doc = run(cfg)
    jac = doc.pop("_jac")
    out = Path(cfg.out) / "sensitivity_models"
    io.atomic_write_json(out / "sensitivity.json", doc)
    for r in doc["derivatives"]:
        print(f"{r['quantity']:34s} max rel. diff exact vs FD {r['max_rel_diff']:.1e}")
    m2 = doc["model2"]
    print(
        f"Model II n̄ {m2['plain_mean']:.4f} (own mean deficits "
        f"{m2['plain_mean_deficit_deg'][0]:.1f}°/{m2['plain_mean_deficit_deg'][1]:.1f}°); "
        f"with the paper's 162°/172° as pre-knowledge: n̄ {m2['pre_knowledge_mean']:.4f}"
    )
    v = jac["values"]
    k = int(np.max(np.nonzero(np.abs(jac["dp2_dmu"]) + np.abs(jac["dp3_dnbar"]))[0])) + 1
    fig = plotting.plot_distributions(
        [
            ("dP_n^II/dμ", v[:k], jac["dp2_dmu"][:k]),
            ("dP_n^III/dμ", v[:k], jac["dp3_dmu"][:k]),
            ("dP_n^III/dn̄", v[:k], jac["dp3_dnbar"][:k]),
        ],
        xlabel="coordination number n",
        title=f"exact sensitivities at μ = {cfg.friction}, n̄ = {cfg.mean_coordination}",
    )
    fig.axes[0].set_ylabel("derivative")
    fig.axes[0].axhline(0, color="0.5", lw=0.5)
    plotting.save_png(fig, out / "sensitivity.png")
    print(f"wrote {out}/sensitivity.json and sensitivity.png")


if __name__ == "__main__":
    main()
