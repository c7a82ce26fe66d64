"""Atomic writes: every file of the data layer goes to a temporary file in the destination
folder first and is then renamed over the target (``os.replace``), so a run stopped at any
moment never leaves a half-written file behind."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: The ``format_version`` that :func:`atomic_write_json` writes at the top of every JSON record
#: (run.json, compaction.json, merged.json, analysis.json, summary.json, plan.json, wall.json,
#: ``figures/*.json``, the experiments' summaries). Version 0: files written before the key
#: existed, otherwise the same; readers take both.
JSON_FORMAT_VERSION = 1


@contextlib.contextmanager
def _atomic_open(path: str | os.PathLike, suffix: str, sync: bool = True):
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    The file gets the mode a plain ``open`` would give (0666 less the umask), not
    ``mkstemp``'s 0600. On any error the temporary file is removed and ``path`` is untouched.
    ``sync``: flush the data to the disk (``fsync``) before the rename, so that the new file
    survives a power loss, not only a killed process.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    tmp = Path(tmp_name)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            if sync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes, sync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename; ``sync``: fsync before
    the rename). Returns the path."""
    with _atomic_open(path, ".tmp", sync) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, sync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (``sync``: fsync before the rename).
    Returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"), sync)


def atomic_write_json(path: str | os.PathLike, obj: Mapping[str, Any], indent: int | None = 2,
                      format_version: int = JSON_FORMAT_VERSION) -> Path:
    """Write the JSON object ``obj`` to ``path`` atomically, with ``format_version`` as its
    first key (every JSON file the toolkit writes carries one; one already in ``obj``, e.g.
    of a record read back and updated, is replaced by the version written). Returns the path.

    Raises:
      TypeError: ``obj`` is not a mapping (a record's top level is a JSON object).
    """
    if not isinstance(obj, Mapping):
        raise TypeError(f"atomic_write_json: obj is a {type(obj).__name__}; a record's top "
                        "level must be a mapping (it carries format_version)")
    doc = {"format_version": int(format_version),
           **{k: v for k, v in obj.items() if k != "format_version"}}
    return atomic_write_text(path, json.dumps(doc, indent=indent) + "\n")


def atomic_savez(
    path: str | os.PathLike, arrays: Mapping[str, Any], compress: bool = False
) -> Path:
    """Save a mapping of arrays as ``.npz`` atomically. Returns the path (kept as given)."""
    save = np.savez_compressed if compress else np.savez
    with _atomic_open(path, ".npz") as f:
        save(f, **{k: np.asarray(v) for k, v in arrays.items()})
    return Path(path)
