"""Paper Fig. 3: deviatoric stress ratio q/p and porosity against strain (assembly mean with
±1 std and ±1 s.e. bands), the peak and critical-state strains marked (definitions in
:mod:`granjax.analysis`).

Writes ``results/fig3_stress_porosity/`` (PNG, CSV of the mean curves, fig3.json).

Run:  python experiments/fig3_stress_porosity.py --run RUN [--out results]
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
    out = Path(args.out) / "fig3_stress_porosity"
    run = reproduce.analyse_run(args.run, journals=False)
    doc = reproduce.figure3(run, out)
    print(json.dumps(doc, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
