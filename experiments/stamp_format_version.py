"""Give the committed JSON records under ``results/`` the ``format_version`` their writers now
put first (``granjax.io.atomic_write_json``): files written before the key existed are of the
same format otherwise, so they are stamped with the current version, not regenerated.

Each file is edited as text (one line inserted after the opening brace, in the file's own
indentation), so the rest of it stays byte for byte; the result is checked to parse to the
old object with ``format_version`` in front. Files that already carry the key are left alone.

    python experiments/stamp_format_version.py results            # every *.json below it
    python experiments/stamp_format_version.py --check results    # exit 1 if any lacks it
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from granjax.io import JSON_FORMAT_VERSION, atomic_write_text


def stamped(text: str, version: int = JSON_FORMAT_VERSION) -> str | None:
    """``text`` (a JSON object) with ``"format_version": version`` as its first key, or None
    when it already has one.

    Raises:
      ValueError: ``text`` is not a JSON object.
    """
    doc = json.loads(text)
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    if "format_version" in doc:
        return None
    entry = f'"format_version": {int(version)}'
    if not doc:
        out = "{" + entry + "}" + text[text.rindex("}") + 1:]
    else:
        m = re.match(r"\s*\{(\s*)", text)
        gap = m.group(1)
        sep = "," + gap if "\n" in gap else ", "
        out = text[:m.end()] + entry + sep + text[m.end():]
    if json.loads(out) != {"format_version": int(version), **doc}:
        raise ValueError("the stamped text does not parse to the stamped object")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="JSON files or folders")
    parser.add_argument("--check", action="store_true", help="only report files without it")
    args = parser.parse_args(argv)
    files = sorted({f for p in args.paths for f in ([p] if p.is_file() else p.rglob("*.json"))})
    missing = 0
    for f in files:
        new = stamped(f.read_text())
        if new is None:
            continue
        missing += 1
        if args.check:
            print(f"{f}: format_version: missing")
        else:
            atomic_write_text(f, new)
            print(f"{f}: stamped format_version {JSON_FORMAT_VERSION}")
    return 1 if (args.check and missing) else 0


if __name__ == "__main__":
    sys.exit(main())
