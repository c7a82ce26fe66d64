"""Paper Fig. 1: particle graphs — (a) the initial (strain-0) snapshot, (b) steady-state flow,
(c) a detail; rattlers red, small voids (l = 3, 4) orange, large voids (l >= 6) green.

Writes ``results/fig1_particle_graphs/`` (fig1a_initial.png, fig1b_steady.png,
fig1c_detail.png, fig1.json).

Run:  python experiments/fig1_particle_graphs.py --run RUN [--assembly 0] [--out results]
      (RUN: a ``granjax shear`` folder, e.g. results/reproduce-quick/runs/main)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from granjax import reproduce


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="granjax shear folder")
    ap.add_argument("--assembly", type=int, default=0)
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    out = Path(args.out) / "fig1_particle_graphs"
    doc = reproduce.figure1(args.run, out, assembly=args.assembly)
    print(json.dumps(doc, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
