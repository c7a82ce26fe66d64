"""Validation of the files granjax writes against their declared formats (numpy + jsonschema).

The JSON records are checked against the JSON Schemas shipped in ``granjax/io/schemas/``
(:data:`SCHEMAS`), ``run.toml`` against its schema after :mod:`tomllib` reads it, a snapshot
``.npz`` against :data:`granjax.io.SNAPSHOT_FIELDS` (every required key, each key's dtype and
shape, ``N`` and ``M`` consistent, ``format_version``), and a checkpoint against its checksum
(:func:`granjax.runs.load_checkpoint`). ``granjax validate PATH...`` is :func:`validate_paths`
with one line per :class:`Problem`.
"""

from __future__ import annotations

import json
import os
import tomllib
import zipfile
from collections.abc import Iterable
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from granjax.io._files import JSON_FORMAT_VERSION
from granjax.io._runs import CHECKPOINT, CHECKPOINT_PREVIOUS, CheckpointError, load_checkpoint
from granjax.io._snapshot import SNAPSHOT_FIELDS, snapshot_format_version

#: File name -> the schema (under ``granjax/io/schemas/``) it is checked against; any other
#: ``.json`` is checked against ``record.schema.json`` (an object with ``format_version``).
#: ``analysis.json`` is ``granjax reproduce``'s, or ``granjax analyze``'s when it holds
#: ``graphs`` (``analyze.schema.json``).
SCHEMAS: dict[str, str] = {
    "summary.json": "summary.schema.json",
    "analysis.json": "analysis.schema.json",
    "run.json": "run.schema.json",
    "run.toml": "run-toml.schema.json",
    "sensitivity.json": "sensitivity.schema.json",
}
RECORD_SCHEMA = "record.schema.json"
ANALYZE_SCHEMA = "analyze.schema.json"
#: The key named by a problem that concerns the whole file (unreadable, not an object).
WHOLE_FILE = "(file)"


class Problem(NamedTuple):
    """One way a file does not conform.

    Attributes:
      file: the file's path as given or found.
      key: the offending key (``a.b[3].c`` for nested JSON), or :data:`WHOLE_FILE`.
      message: what is wrong.
    """

    file: str
    key: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.key}: {self.message}"


@cache
def schema(name: str) -> dict:
    """The JSON Schema ``name`` shipped in ``granjax/io/schemas/`` (a dict)."""
    return json.loads(resources.files("granjax.io").joinpath("schemas", name).read_text())


def _key(path: Iterable[Any]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def check_document(doc: Any, schema_name: str, file: str) -> list[Problem]:
    """The problems of ``doc`` (parsed JSON or TOML) against the schema ``schema_name``, one
    per violation, each naming the key (a missing required key is named itself)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema(schema_name))
    problems = []
    for err in sorted(validator.iter_errors(doc), key=lambda e: (list(e.absolute_path), e.message)):
        where = list(err.absolute_path)
        if err.validator == "required" and isinstance(err.instance, dict):
            for name in err.validator_value:
                if name not in err.instance and not any(
                        p.key == _key([*where, name]) for p in problems):
                    note = " (a file of format version 0: granjax reads it; rewrite it to " \
                           "conform)" if name == "format_version" else ""
                    problems.append(Problem(file, _key([*where, name]), f"missing{note}"))
            continue
        if err.validator == "additionalProperties" and isinstance(err.instance, dict):
            allowed = set(err.schema.get("properties", {}))
            for name in sorted(set(err.instance) - allowed):
                problems.append(Problem(file, _key([*where, name]), "unknown key"))
            continue
        problems.append(Problem(file, _key(where) or WHOLE_FILE, err.message))
    return problems


def _schema_for(path: Path, doc: Any) -> str:
    """The schema of a JSON file: by its name (:data:`SCHEMAS`); an ``analysis.json`` holding
    ``graphs`` is ``granjax analyze``'s; a ``summary.json`` is a reproduction's when an
    ``analysis.json`` is beside it or it holds ``mean_coordination`` (the experiments'
    summaries, e.g. ``results/stability/summary.json``, are plain records)."""
    if path.name == "analysis.json" and isinstance(doc, dict) and "graphs" in doc:
        return ANALYZE_SCHEMA
    if path.name == "summary.json" and not (
            (path.parent / "analysis.json").exists()
            or (isinstance(doc, dict) and "mean_coordination" in doc)):
        return RECORD_SCHEMA
    return SCHEMAS.get(path.name, RECORD_SCHEMA)


def validate_json(path: str | os.PathLike) -> list[Problem]:
    """The problems of one JSON record (:data:`SCHEMAS`)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return [Problem(str(path), WHOLE_FILE, f"not readable as JSON ({exc})")]
    return check_document(doc, _schema_for(path, doc), str(path))


def validate_toml(path: str | os.PathLike) -> list[Problem]:
    """The problems of a ``run.toml``."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        return [Problem(str(path), WHOLE_FILE, f"not readable as TOML ({exc})")]
    return check_document(doc, SCHEMAS["run.toml"], str(path))


_KINDS = {"float64": "f", "int64": "iu", "str": "U"}


def check_snapshot_arrays(arrays: dict[str, np.ndarray], file: str) -> list[Problem]:
    """The problems of a snapshot's arrays against :data:`SNAPSHOT_FIELDS`: a required key
    missing, a dtype of another kind (float, integer, unicode), a shape that is not the
    declared one with one ``N`` and one ``M`` for the whole file, a ``meta`` that is not a
    JSON object, a ``format_version`` not read here."""
    problems = []
    sizes: dict[str, tuple[int, str]] = {}
    for field in SNAPSHOT_FIELDS:
        if field.key not in arrays:
            if field.required:
                problems.append(Problem(file, field.key, "missing"))
            continue
        a = np.asarray(arrays[field.key])
        if a.dtype.kind not in _KINDS[field.dtype]:
            problems.append(Problem(file, field.key, f"dtype {a.dtype}, expected {field.dtype}"))
            continue
        declared = "(" + ", ".join(map(str, field.shape)) + (",)" if len(field.shape) == 1
                                                             else ")")
        if a.ndim != len(field.shape):
            problems.append(Problem(file, field.key, f"shape {a.shape}, expected {declared}"))
            continue
        for dim, want in zip(a.shape, field.shape, strict=True):
            if isinstance(want, int):
                if dim != want:
                    problems.append(Problem(file, field.key,
                                            f"shape {a.shape}, expected {declared}"))
                    break
            elif want in sizes and sizes[want][0] != dim:
                n, by = sizes[want]
                problems.append(Problem(file, field.key, f"shape {a.shape}, expected {declared} "
                                        f"with {want} = {n} (from {by})"))
                break
            else:
                sizes.setdefault(want, (dim, field.key))
    if "meta" in arrays and np.asarray(arrays["meta"]).dtype.kind == "U":
        try:
            meta = json.loads(str(np.asarray(arrays["meta"]))) if str(
                np.asarray(arrays["meta"])) else {}
        except json.JSONDecodeError as exc:
            problems.append(Problem(file, "meta", f"not valid JSON ({exc})"))
        else:
            if not isinstance(meta, dict):
                problems.append(Problem(file, "meta", "not a JSON object"))
    if "format_version" in arrays and not any(p.key == "format_version" for p in problems):
        try:
            snapshot_format_version(arrays)
        except ValueError as exc:
            problems.append(Problem(file, "format_version", str(exc).split(": ", 1)[1]))
    elif "format_version" not in arrays:
        problems.append(Problem(file, "format_version", "missing (a file of format version 0: "
                                "granjax reads it; rewrite it to conform)"))
    return problems


def validate_npz(path: str | os.PathLike) -> list[Problem]:
    """The problems of a snapshot ``.npz``, or of a checkpoint (``checkpoint*.npz``: its
    checksum, :func:`granjax.runs.load_checkpoint`)."""
    path = Path(path)
    if path.name in (CHECKPOINT, CHECKPOINT_PREVIOUS) or path.name.startswith("checkpoint"):
        try:
            load_checkpoint(path)
        except (CheckpointError, OSError, ValueError) as exc:
            return [Problem(str(path), "checksum", str(exc))]
        return []
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        return [Problem(str(path), WHOLE_FILE, f"not readable as .npz ({exc})")]
    return check_snapshot_arrays(arrays, str(path))


#: File suffix -> its validator; other files (history.csv, PNG, Markdown, dumps) are not
#: checked here.
VALIDATORS = {".json": validate_json, ".toml": validate_toml, ".npz": validate_npz}


def validate_file(path: str | os.PathLike) -> list[Problem]:
    """The problems of one file (by its suffix, :data:`VALIDATORS`).

    Raises:
      ValueError: a suffix granjax has no format for.
    """
    check = VALIDATORS.get(Path(path).suffix)
    if check is None:
        raise ValueError(f"validate_file: {path}: no format of granjax ends in "
                         f"{Path(path).suffix!r} (known: {sorted(VALIDATORS)})")
    return check(path)


def validate_paths(paths: Iterable[str | os.PathLike]) -> tuple[int, list[Problem]]:
    """Validate files and every file of a known suffix in folders (recursively; hidden files
    and folders, which are temporaries, skipped).

    Returns:
      (the number of files checked, every problem found).

    Raises:
      FileNotFoundError: a path that does not exist.
      ValueError: a file given by name whose suffix has no format.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(f for f in p.rglob("*") if f.is_file() and f.suffix in VALIDATORS
                            and not any(part.startswith(".") for part in f.relative_to(p).parts))
        elif p.is_file():
            files.append(p)
        else:
            raise FileNotFoundError(f"validate: {p}: no such file or folder")
    problems = [problem for f in files for problem in validate_file(f)]
    return len(files), problems


__all__ = ["JSON_FORMAT_VERSION", "Problem", "SCHEMAS", "check_document",
           "check_snapshot_arrays", "schema", "validate_file", "validate_paths"]
