"""The skeleton every figure script of ``experiments/`` shares: command-line arguments → a
``granjax shear`` run folder → its analysis → a figure folder with PNG and JSON.

A script names its output folder and supplies what it draws; :func:`figure_main` owns the
flags ``--run`` and ``--out``, float64, the analysis of the run's critical-state window
(:func:`granjax.reproduce.analyse_run`) and the closing lines it prints.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path

#: An extra flag of a script: (flag, keyword arguments of ``ArgumentParser.add_argument``).
Argument = tuple[str, dict]


def figure_main(
    name: str,
    description: str,
    draw: Callable[..., dict],
    *,
    arguments: Sequence[Argument] = (),
    analyse: str | None = "window",
    summary: Callable[[dict], str] | None = None,
    run_help: str = "granjax shear folder",
    argv: Sequence[str] | None = None,
) -> dict:
    """Parses the script's flags, analyses ``--run`` and calls ``draw`` on it.

    Args:
      name: the figure folder, written as ``OUT/name/``.
      description: the script's docstring; its first line is the ``--help`` description.
      draw: ``draw(run, out, **options) -> doc``: writes the figure files into ``out`` and
        returns the figure's JSON document; ``run`` is the analysed run (see ``analyse``),
        ``options`` the values of ``arguments`` by their names (``--min-strain``:
        ``min_strain``).
      arguments: extra flags beside ``--run`` and ``--out``.
      analyse: ``"window"``: ``run`` is the run folder's critical-state window analysed
        without journals; ``"journals"``: with journals; ``None``: ``run`` is the folder
        itself (a ``str``), for a script that reads the snapshots it needs.
      summary: what to print of ``doc`` (default: ``doc`` as indented JSON).
      run_help: the help text of ``--run``.
      argv: the arguments (default ``sys.argv[1:]``).

    Returns:
      The document ``draw`` returned.

    Raises:
      ValueError: ``analyse`` not one of "window", "journals", None.
    """
    if analyse not in ("window", "journals", None):
        raise ValueError(f"analyse must be 'window', 'journals' or None, got {analyse!r}")
    ap = argparse.ArgumentParser(description=description.splitlines()[0])
    ap.add_argument("--run", required=True, help=run_help)
    for flag, options in arguments:
        ap.add_argument(flag, **options)
    ap.add_argument("--out", default="results", help="results root (default: results)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import reproduce

    out = Path(args.out) / name
    run = args.run
    if analyse is not None:
        run = reproduce.analyse_run(args.run, journals=analyse == "journals")
    names = [flag.lstrip("-").replace("-", "_") for flag, _ in arguments]
    doc = draw(run, out, **{k: getattr(args, k) for k in names})
    print(summary(doc) if summary else json.dumps(reproduce.json_ready(doc), indent=1))
    print(f"wrote {out}")
    return doc
