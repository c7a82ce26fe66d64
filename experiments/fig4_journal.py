"""Paper Fig. 4: P_{l,ΔM} for l = 5 and 7 from the reconstructed journals of every
critical-state graph against Model I at the run's n̄, with the box plot of one graph's
journals from fifty seeds; measured H_l against Model I's (paper:
:data:`granjax.paper.JOURNAL_ENTROPY` against :data:`granjax.paper.MODEL1_ENTROPY`).

Writes ``results/fig4_journal/`` (PNG, CSV, fig4.json).

Run:  python experiments/fig4_journal.py --run RUN [--seeds 50] [--out results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from granjax import reproduce  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="granjax shear folder")
    ap.add_argument("--seeds", type=int, default=50, help="journals of the seed study")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error(f"--seeds {args.seeds}: must be >= 2")
    out = Path(args.out) / "fig4_journal"
    doc = reproduce.figure4(reproduce.analyse_run(args.run), out, seeds=args.seeds)
    print(json.dumps(reproduce.json_ready(doc), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
