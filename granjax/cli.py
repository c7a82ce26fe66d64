"""The ``granjax`` command line.

Each subcommand lives in its own module under :mod:`granjax._commands` and exposes
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``. Those modules must
not import JAX at module level: a subcommand may need to set ``XLA_FLAGS`` (e.g. the number
of host devices) before JAX starts, so JAX is imported inside ``run``. A module with
``HOST_DEVICES = True`` (``shear``) gets one CPU device per core (:func:`use_host_devices`)
before its ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

HOST_DEVICE_FLAG = "--xla_force_host_platform_device_count"


def use_host_devices(count: int | None = None) -> None:
    """Let JAX see ``count`` CPU devices (default: one per core), so that a batch of
    assemblies is sharded over every core; must run before JAX starts. A user's own
    ``XLA_FLAGS`` holding :data:`HOST_DEVICE_FLAG` is left alone."""
    flags = os.environ.get("XLA_FLAGS", "")
    if HOST_DEVICE_FLAG in flags or "jax" in sys.modules:
        return
    if count is None:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
    os.environ["XLA_FLAGS"] = f"{flags} {HOST_DEVICE_FLAG}={int(count)}".strip()

# Subcommand name -> module. Order is the order shown in --help.
_COMMANDS: dict[str, str] = {
    "models": "granjax._commands.models",
    "shear": "granjax._commands.shear",
    "analyze": "granjax._commands.analyze",
    "sensitivity": "granjax._commands.sensitivity",
    "reproduce": "granjax._commands.reproduce",
    "export": "granjax._commands.export",
    "validate": "granjax._commands.validate",
}


def _build_parser() -> argparse.ArgumentParser:
    from granjax import __version__

    parser = argparse.ArgumentParser(
        prog="granjax",
        description=(
            "Differentiable toolkit for the topology of dense granular flow "
            "(Kuhn, critical state, maximum entropy)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"granjax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in _COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(
            name,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _host_devices=getattr(module, "HOST_DEVICES", False))
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``granjax`` console script; returns the exit status."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 0
    if getattr(args, "_host_devices", False):
        use_host_devices()
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
