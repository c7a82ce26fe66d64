"""Paper Fig. 3: deviatoric stress ratio q/p and porosity against strain (assembly mean with
±1 std and ±1 s.e. bands), the peak and critical-state strains marked (definitions in
:mod:`granjax.analysis`).

Writes ``results/fig3_stress_porosity/`` (PNG, CSV of the mean curves, fig3.json).

Run:  python experiments/fig3_stress_porosity.py --run RUN [--out results]
"""

from __future__ import annotations

from granjax import reproduce
from granjax.figure_script import figure_main


def main(argv=None) -> dict:
    return figure_main("fig3_stress_porosity", __doc__, reproduce.figure3, argv=argv)


if __name__ == "__main__":
    main()
