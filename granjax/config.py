"""Configuration files of the commands: ``--config run.toml`` and the ``run.toml`` of each run.

A configuration file is flat TOML whose keys are a command's flags without the leading dashes
(``dt-ratio = 0.1`` for ``--dt-ratio 0.1``, ``friction = [0.3, 0.5]`` for ``--friction 0.3
0.5``); keys left out take the flag's default, and every flag given on the command line
overrides the file. A run folder's ``run.toml`` holds every flag the run was made with, so::

    granjax shear --config DIR/run.toml --out OTHER

repeats it (the same snapshots, bit for bit). Flags that say where or how a command runs, not
what it computes (``--out``, ``--resume``, ``--devices``, ``--quiet``, ...), are not part of a
configuration (:data:`NOT_CONFIGURATION`).

Files are read with :mod:`tomllib`; :func:`to_toml` writes the flat subset used here (strings,
booleans, integers, floats, and lists of them).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

RUN_CONFIG = "run.toml"
"""File name of the configuration in a run folder."""

NOT_CONFIGURATION: frozenset[str] = frozenset(
    {"config", "out", "resume", "devices", "quiet", "no_compile_cache", "report_only", "help",
     "coordinator", "num_processes", "process_id"}
)
"""Argument destinations never written to, nor read from, a configuration file."""


def _key(action: argparse.Action) -> str:
    """The file key of a flag: its long option without the dashes."""
    longs = [s for s in action.option_strings if s.startswith("--")]
    return (longs[0] if longs else action.option_strings[0]).lstrip("-")


def _configurable(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """File key -> action, for the parser's optional arguments that belong to a configuration."""
    out = {}
    for action in parser._actions:  # argparse keeps no public list of its actions
        if not action.option_strings or action.dest in NOT_CONFIGURATION:
            continue
        if action.dest.startswith("_") or action.nargs == 0 and action.const is None:
            continue
        out[_key(action)] = action
    return out


def _toml_value(value: Any, key: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest round-trip form; always a valid TOML float
    if isinstance(value, (str, os.PathLike)):
        text = json.dumps(os.fspath(value), ensure_ascii=False)  # a TOML basic string
        return text.replace("\x7f", "\\u007f")  # DEL is the one control JSON leaves bare
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, key) for v in value) + "]"
    raise ValueError(
        f"{key}: {type(value).__name__} {value!r}, expected a string, boolean, "
        "integer, float or a list of them"
    )


def to_toml(fields: Mapping[str, Any], header: str = "") -> str:
    """Flat TOML text of ``fields`` (``tomllib.loads`` gives them back; None values left out).

    Args:
      fields: key -> str, bool, int, float, path, or list / tuple of those; keys of letters,
        digits, ``-`` and ``_``.
      header: comment lines put first (each prefixed with "# ").

    Returns:
      The TOML text, one ``key = value`` line per field.

    Raises:
      ValueError: for a key that is not a bare TOML key or a value of another type.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for key, value in fields.items():
        if not key or not all(c.isascii() and (c.isalnum() or c in "-_") for c in key):
            raise ValueError(f"fields: key {key!r}, expected letters, digits, '-' and '_'")
        if value is not None:
            lines.append(f"{key} = {_toml_value(value, key)}")
    return "\n".join(lines) + "\n"


def configuration(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """The configuration of parsed ``args``: file key -> value of every configurable flag."""
    fields = {}
    for key, action in _configurable(parser).items():
        value = getattr(args, action.dest, None)
        if action.nargs == 0:
            value = value == action.const
        fields[key] = list(value) if isinstance(value, tuple) else value
    return fields


def _convert(action: argparse.Action, key: str, value: Any, source: str) -> Any:
    """A file value checked and converted as the flag's own parsing would."""

    def bad(want: str):
        return ValueError(f"{source}: {key} = {value!r}, expected {want}")

    many = action.nargs in ("*", "+") or isinstance(action.nargs, int)
    # one value for a flag of several reads as a list of one (a file written when the flag
    # took one value, e.g. ``increment`` before it became per assembly)
    items = (value if isinstance(value, list) else [value]) if many else [value]
    if action.nargs == "+" and not items:
        raise bad("a non-empty list")
    kind = action.type
    out = []
    for item in items:
        if kind is int:
            if isinstance(item, bool) or not isinstance(item, int):
                raise bad("an integer" + ("s" if many else ""))
        elif kind is float:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise bad("a number" + ("s" if many else ""))
            item = float(item)
        else:  # strings, paths, and flags whose type parses a string
            if not isinstance(item, str):
                raise bad("a string" + ("s" if many else ""))
            if kind not in (None, str):
                try:
                    item = kind(item)
                except (TypeError, ValueError) as exc:
                    raise bad(f"a value {_key(action)} accepts ({exc})") from None
        if action.choices is not None and item not in action.choices:
            raise bad(f"one of {', '.join(map(str, action.choices))}")
        out.append(item)
    return out if many else out[0]


def read_config(path: str | os.PathLike, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """Reads a configuration file for a command: argument destination -> value.

    Args:
      path: a TOML file of the command's flags (without dashes) and their values.
      parser: the command's parser (its flags, types and choices check the file).

    Returns:
      The values, converted as the flags would be (``float`` for float flags, lists for flags
      taking several values), keyed by ``argparse`` destination.

    Raises:
      ValueError: for an unreadable file, a key that is no flag of the command (naming the
        allowed keys), a table, or a value of the wrong type or outside the flag's choices.
    """
    source = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ValueError(f"{source}: cannot read ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML ({exc})") from None
    actions = _configurable(parser)
    out = {}
    for key, value in data.items():
        if key not in actions:
            raise ValueError(
                f"{source}: unknown key {key!r}; allowed: {', '.join(sorted(actions))}"
            )
        action = actions[key]
        if action.nargs == 0:  # store_true and the like: true means "the flag was given"
            if not isinstance(value, bool):
                raise ValueError(f"{source}: {key} = {value!r}, expected true or false")
            out[action.dest] = action.const if value else action.default
            continue
        out[actions[key].dest] = _convert(actions[key], key, value, source)
    return out


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """Adds ``--config FILE`` to a command's parser: the file's values become the defaults of
    the flags, so that every flag given on the command line, before or after ``--config``,
    overrides the file. A defective file stops the parse (exit status 2, the message naming
    the file and the key)."""
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="read the flags from a TOML file (keys: the flags without "
        "dashes, e.g. dt-ratio = 0.1); flags given here override it; a run "
        f"folder's {RUN_CONFIG} repeats that run",
    )
    parser.set_defaults(_config_parser=parser)  # for write_run_config
    parse = parser.parse_known_args

    def parse_known_args(args=None, namespace=None):
        # parse once to find --config, then again with the file's values as defaults
        probe, _ = parse(args, argparse.Namespace(**vars(namespace)) if namespace else None)
        if getattr(probe, "config", None) is not None:
            try:
                parser.set_defaults(**read_config(probe.config, parser))
            except ValueError as exc:
                parser.error(f"--config: {exc}")
        return parse(args, namespace)

    parser.parse_known_args = parse_known_args  # the subcommand parser's own parse


def write_run_config(
    args: argparse.Namespace,
    folder: str | os.PathLike,
    command: str,
    *,
    update: tuple[str, ...] | None = None,
) -> Path | None:
    """Writes ``folder/run.toml``: the configuration ``args`` ran with (atomically).

    Args:
      args: the parsed arguments of a command whose parser has :func:`add_config_argument`.
      folder: the run folder (made if missing).
      command: the command's name, for the file's header.
      update: for a continued run: only these file keys are taken from ``args`` (those whose
        value is not None), the rest kept from the folder's ``run.toml``; nothing is written
        where the folder has none.

    Returns:
      The path written, or None (``update`` and no ``run.toml``).

    Raises:
      ValueError: if the parser has no ``--config`` (:func:`add_config_argument`), or the
        folder's ``run.toml`` does not read back.
    """
    from granjax import io

    parser = getattr(args, "_config_parser", None)
    if parser is None:
        raise ValueError("args: parsed without add_config_argument, no parser to read flags")
    fields = configuration(args, parser)
    path = Path(folder) / RUN_CONFIG
    if update is not None:
        if not path.exists():
            return None
        try:
            kept = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{path}: cannot read ({exc})") from None
        fields = {**kept, **{k: fields[k] for k in update if fields.get(k) is not None}}
    text = to_toml(
        fields,
        header=f"granjax {command}: the configuration of this run. "
        f"`granjax {command} --config {RUN_CONFIG} --out DIR` repeats it.",
    )
    return io.atomic_write_text(path, text)
