"""Paper Fig. 1: particle graphs — (a) the initial (strain-0) snapshot, (b) steady-state flow,
(c) a detail; rattlers red, small voids (l = 3, 4) orange, large voids (l >= 6) green.

Writes ``results/fig1_particle_graphs/`` (fig1a_initial.png, fig1b_steady.png,
fig1c_detail.png, fig1.json).

Run:  python experiments/fig1_particle_graphs.py --run RUN [--assembly 0] [--out results]
      (RUN: a ``granjax shear`` folder, e.g. results/reproduce-quick/runs/main)
"""

from __future__ import annotations

from granjax import reproduce
from granjax.figure_script import figure_main


def main(argv=None) -> dict:
    return figure_main("fig1_particle_graphs", __doc__, reproduce.figure1, analyse=None,
                       arguments=[("--assembly", {"type": int, "default": 0})], argv=argv)


if __name__ == "__main__":
    main()
