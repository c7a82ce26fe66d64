"""Paper Fig. 4: P_{l,ΔM} for l = 5 and 7 from the reconstructed journals of every
critical-state graph against Model I at the run's n̄, with the box plot of one graph's
journals from fifty seeds; measured H_l against Model I's (paper:
:data:`granjax.paper.JOURNAL_ENTROPY` against :data:`granjax.paper.MODEL1_ENTROPY`).

Writes ``results/fig4_journal/`` (PNG, CSV, fig4.json).

Run:  python experiments/fig4_journal.py --run RUN [--seeds 50] [--out results]
"""

from __future__ import annotations

import argparse

from granjax import paper, reproduce
from granjax.figure_script import figure_main


def _seed_count(text: str) -> int:
    seeds = int(text)
    if seeds < 2:
        raise argparse.ArgumentTypeError(f"{seeds}: must be >= 2")
    return seeds


def main(argv=None) -> dict:
    return figure_main(
        "fig4_journal", __doc__, reproduce.figure4,
        arguments=[("--seeds", {"type": _seed_count, "default": paper.SEEDS,
                                "help": "journals of the seed study"})],
        analyse="journals", argv=argv)


if __name__ == "__main__":
    main()
