"""Every number README.md, BENCHMARKS.md and the documentation's pages (docs/) quote from a
committed file carries the file and the key it comes from, ``3.257 ± 0.063
[`results/reproduce/summary.json` `limit/mean_coordination/x0`
`limit/mean_coordination/se`]``, and equals that file's value
rounded to the digits quoted (a trailing " %" quotes 100 × the value)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
#: value [± s.e.] [%] [`file` `key` [`s.e. key`]]; keys are paths with "/" between parts
#: (list indices, or [field=value] to pick the list element whose field has that value)
QUOTE = re.compile(
    r"(?P<v>[+\-−]?\d+(?:\.\d+)?)(?P<pct> %)?(?: ± (?P<se>\d+(?:\.\d+)?)(?: %)?)?\s+"
    r"\[`(?P<file>[^`]+\.json)`\s+`(?P<key>[^`]+)`(?:\s+`(?P<sekey>[^`]+)`)?\]")


def lookup(doc, key: str):
    """The value at the "/"-separated ``key`` of a JSON document."""
    x = doc
    for part in key.split("/"):
        m = re.fullmatch(r"\[(\w+)=(.+)\]", part)
        if m:
            x = next(e for e in x if str(e.get(m.group(1))) == m.group(2))
        elif isinstance(x, list):
            x = x[int(part)]
        else:
            x = x[part]
    return x


def _digits(s: str) -> int:
    return len(s.split(".")[1]) if "." in s else 0


def mismatches(text: str, root: Path = ROOT) -> tuple[int, list[str]]:
    """(quotes found, the ones whose numbers differ from their files)."""
    bad, n = [], 0
    for m in QUOTE.finditer(text):
        n += 1
        doc = json.loads((root / m["file"]).read_text())
        k = 100.0 if m["pct"] else 1.0
        pairs = [(m["v"], m["key"])] + ([(m["se"], m["sekey"])] if m["se"] and m["sekey"]
                                        else [])
        for quoted, key in pairs:
            want = round(k * float(lookup(doc, key)), _digits(quoted))
            got = float(quoted.replace("−", "-"))
            if abs(got - want) > 0.5 * 10 ** -_digits(quoted) + 1e-12:
                bad.append(f"{quoted} [{m['file']} {key}] is {want} there")
    return n, bad


@pytest.mark.parametrize(("doc", "least"), [
    ("README.md", 0), ("BENCHMARKS.md", 6), ("docs/guide/topology.md", 8),
    ("docs/guide/entropy.md", 2)])
def test_quoted_numbers_match_their_files(doc, least):
    n, bad = mismatches((ROOT / doc).read_text())
    assert n >= least, f"{doc}: {n} keyed quotes, expected at least {least}"
    assert not bad, "\n".join(bad)


def test_a_stale_quote_is_caught(tmp_path):
    (tmp_path / "s.json").write_text(json.dumps({"a": {"b": [0.25, 3.2661]},
                                                 "rows": [{"k": "x", "v": 0.118}]}))
    ok = "n̄ 3.266 ± 0.25 [`s.json` `a/b/1` `a/b/0`] and 11.8 % [`s.json` `rows/[k=x]/v`]"
    assert mismatches(ok, tmp_path) == (2, [])
    n, bad = mismatches("n̄ 3.251 [`s.json` `a/b/1`]", tmp_path)
    assert n == 1 and bad == ["3.251 [s.json a/b/1] is 3.266 there"]
