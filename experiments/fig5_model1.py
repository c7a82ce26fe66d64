"""Paper Fig. 5: Model I against the DEM, (a) void valences P_l, (b) coordination P_n, both
solved at the run's measured n̄ (l_max = 14, n_max = 7).

Writes ``results/fig5_model1/`` (PNG, CSV, fig5.json).

Run:  python experiments/fig5_model1.py --run RUN [--out results]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from granjax import reproduce  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="granjax shear folder")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    out = Path(args.out) / "fig5_model1"
    doc = reproduce.figure5(reproduce.analyse_run(args.run, journals=False), out)
    print(f"n̄ = {doc['mean_coordination_pooled']:.4f}, l̄ = {doc['mean_valence_pooled']:.4f}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
