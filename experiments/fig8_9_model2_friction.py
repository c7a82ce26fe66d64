"""Paper Figs. 8 and 9: Model II (μ = 0.5) against the DEM's P_n, and n̄ against μ — the DEM
values from ONE vmapped batch with one friction coefficient per assembly (a ``granjax
shear --friction 0.1 0.3 0.5 0.7 0.9`` folder, or ``granjax reproduce``'s runs/sweep) beside
Model II's curve.

Writes ``results/fig8_9_model2_friction/`` (fig8_model2.png, fig9_friction.png,
friction_sweep.csv, fig8.json, fig9.json).

Run:  python experiments/fig8_9_model2_friction.py --run RUN [--sweep SWEEP_RUN] [--out results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from granjax import paper, reproduce  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="granjax shear folder (μ = 0.5)")
    ap.add_argument("--sweep", default=None, help="granjax shear folder of the friction sweep")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    out = Path(args.out) / "fig8_9_model2_friction"
    f8 = reproduce.figure8(reproduce.analyse_run(args.run, journals=False), out)
    print(f"Model II n̄ = {f8['model2_mean_coordination']:.3f} (paper "
          f"{paper.MODEL2_MEAN_COORDINATION}), DEM "
          f"{f8['dem_mean_coordination']:.3f}")
    if args.sweep:
        f9 = reproduce.figure9(reproduce.analyse_run(args.sweep, journals=False), out)
        print(json.dumps(reproduce.json_ready(
            {k: f9[k] for k in ("friction", "dem", "dem_sem", "model2")}), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
