"""Paper Fig. 10: Model III (MinXEnt with Model II's prior) against the DEM's P_n, for both
readings of Eq. (HIII) (``cell``: q_n on every (n, ΔM) cell; ``spread``: q_n / (n − 1)).
The default reading is the one whose Table 2 distance from the DEM is smaller
(``experiments/table2.py``).

Writes ``results/fig10_model3/`` (PNG, fig10.json).

Run:  python experiments/fig10_model3.py --run RUN [--out results]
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
    out = Path(args.out) / "fig10_model3"
    run = reproduce.analyse_run(args.run, journals=False)
    reproduce.figure10(run, out)
    t2 = reproduce.table2(run, out)
    for k in ("model3_cell", "model3_spread"):
        print(f"{k}: distance {t2['all'][k]:.4f}")
    print(f"default reading: {t2['model3_reading']}; wrote {out}")


if __name__ == "__main__":
    main()
