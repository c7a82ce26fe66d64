"""Paper Fig. 10: Model III (MinXEnt with Model II's prior) against the DEM's P_n, for both
readings of Eq. (HIII) (``cell``: q_n on every (n, ΔM) cell; ``spread``: q_n / (n − 1)).
The default reading is the one whose Table 2 distance from the DEM is smaller
(``experiments/table2.py``).

Writes ``results/fig10_model3/`` (PNG, fig10.json).

Run:  python experiments/fig10_model3.py --run RUN [--out results]
"""

from __future__ import annotations

from granjax import reproduce
from granjax.figure_script import figure_main


def _draw(run, out) -> dict:
    reproduce.figure10(run, out)
    return reproduce.table2(run, out)


def _summary(t2: dict) -> str:
    lines = [f"{k}: distance {t2['all'][k]:.4f}" for k in ("model3_cell", "model3_spread")]
    return "\n".join([*lines, f"default reading: {t2['model3_reading']}"])


def main(argv=None) -> dict:
    return figure_main("fig10_model3", __doc__, _draw, summary=_summary, argv=argv)


if __name__ == "__main__":
    main()
