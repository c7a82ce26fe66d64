"""Paper Figs. 8 and 9: Model II (μ = 0.5) against the DEM's P_n, and n̄ against μ — the DEM
values from ONE vmapped batch with one friction coefficient per assembly (a ``granjax
shear --friction 0.1 0.3 0.5 0.7 0.9`` folder, or ``granjax reproduce``'s runs/sweep) beside
Model II's curve.

Writes ``results/fig8_9_model2_friction/`` (fig8_model2.png, fig9_friction.png,
friction_sweep.csv, fig8.json, fig9.json).

Run:  python experiments/fig8_9_model2_friction.py --run RUN [--sweep SWEEP_RUN] [--out results]
"""

from __future__ import annotations

import json

from granjax import paper, reproduce
from granjax.figure_script import figure_main


def _draw(run, out, sweep: str | None) -> dict:
    doc = {"fig8": reproduce.figure8(run, out)}
    if sweep:
        f9 = reproduce.figure9(reproduce.analyse_run(sweep, journals=False), out)
        doc["fig9"] = {k: f9[k] for k in ("friction", "dem", "dem_sem", "model2")}
    return doc


def _summary(doc: dict) -> str:
    f8 = doc["fig8"]
    text = (f"Model II n̄ = {f8['model2_mean_coordination']:.3f} (paper "
            f"{paper.MODEL2_MEAN_COORDINATION}), DEM {f8['dem_mean_coordination']:.3f}")
    if "fig9" in doc:
        text += "\n" + json.dumps(reproduce.json_ready(doc["fig9"]), indent=1)
    return text


def main(argv=None) -> dict:
    return figure_main(
        "fig8_9_model2_friction", __doc__, _draw, summary=_summary,
        arguments=[("--sweep", {"default": None,
                                "help": "granjax shear folder of the friction sweep"})],
        run_help="granjax shear folder (μ = 0.5)", argv=argv)


if __name__ == "__main__":
    main()
