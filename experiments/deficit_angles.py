"""The deficit angles at the critical state (paper Section 3: 162° small, 172° large): for
each load-bearing particle 2π − Σθ_j, θ_j the angle its adjacent (in angular order)
contacting neighbours would subtend if they touched each other and the particle —
Model II's geometry on the measured neighbour sets (:func:`granjax.topology.deficit_angles`).

Writes ``results/deficit_angles/`` (histogram PNG, per-assembly CSV, JSON with the means by
size and by coordination number).

Run:  python experiments/deficit_angles.py --run RUN [--out results]
"""

from __future__ import annotations

from granjax import reproduce
from granjax.figure_script import figure_main


def main(argv=None) -> dict:
    return figure_main("deficit_angles", __doc__, reproduce.deficit_figure, argv=argv)


if __name__ == "__main__":
    main()
