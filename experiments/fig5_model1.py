"""Paper Fig. 5: Model I against the DEM, (a) void valences P_l, (b) coordination P_n, both
solved at the run's measured n̄ (l_max = 14, n_max = 7).

Writes ``results/fig5_model1/`` (PNG, CSV, fig5.json).

Run:  python experiments/fig5_model1.py --run RUN [--out results]
"""

from __future__ import annotations

from granjax import reproduce
from granjax.figure_script import figure_main


def _summary(doc: dict) -> str:
    return f"n̄ = {doc['mean_coordination_pooled']:.4f}, l̄ = {doc['mean_valence_pooled']:.4f}"


def main(argv=None) -> dict:
    return figure_main("fig5_model1", __doc__, reproduce.figure5, summary=_summary, argv=argv)


if __name__ == "__main__":
    main()
