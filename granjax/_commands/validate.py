"""``granjax validate PATH...``: check files or folders against granjax's declared formats."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "check files or folders against granjax's formats (JSON schemas, the snapshot table)"
DESCRIPTION = (
    "Check each file given, and every .json, .toml and .npz file in each folder given "
    "(recursively), against the format granjax declares for it: summary.json, analysis.json, "
    "run.json and run.toml against the JSON Schemas shipped in granjax/io/schemas, every other "
    "JSON record for its format_version, a snapshot .npz against the snapshot table (keys, "
    "dtypes, shapes, format_version), a checkpoint against its checksum. Prints one line per "
    "problem, FILE: KEY: what is wrong; exit status 0 when every file conforms, 1 otherwise "
    "(2 for a path that does not exist)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                        help="files or folders to check")
    parser.add_argument("--quiet", action="store_true",
                        help="print the problems only (no closing count)")


def run(args: argparse.Namespace) -> int:
    from granjax.io import _validate

    try:
        checked, problems = _validate.validate_paths(args.paths)
    except (FileNotFoundError, ValueError) as exc:
        print(f"granjax {exc}" if str(exc).startswith("validate") else f"granjax validate: {exc}",
              file=sys.stderr)
        return 2
    for problem in problems:
        print(problem)
    if not args.quiet:
        bad = len({p.file for p in problems})
        print(f"granjax validate: {checked} file(s), {bad} with problems "
              f"({len(problems)} problem(s))", file=sys.stderr)
    return 1 if problems else 0
