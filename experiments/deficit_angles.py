"""The deficit angles at the critical state (paper Section 3: 162° small, 172° large): for
each load-bearing particle 2π − Σθ_j, θ_j the angle its adjacent (in angular order)
contacting neighbours would subtend if they touched each other and the particle —
Model II's geometry on the measured neighbour sets (:func:`granjax.topology.deficit_angles`).

Writes ``results/deficit_angles/`` (histogram PNG, per-assembly CSV, JSON with the means by
size and by coordination number).

Run:  python experiments/deficit_angles.py --run RUN [--out results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from granjax import reproduce


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="granjax shear folder")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    out = Path(args.out) / "deficit_angles"
    doc = reproduce.deficit_figure(reproduce.analyse_run(args.run, journals=False), out)
    print(json.dumps(reproduce.json_ready(doc), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
