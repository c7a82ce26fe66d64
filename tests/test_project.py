"""The project's own contracts: README commands, CI script, CLI, the Markdown documents."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from granjax import cli

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```sh\n(.*?)\n```", text, flags=re.S)


def test_readme_opens_with_the_two_setup_commands():
    cmds = _readme_commands()
    assert len(cmds) >= 2
    run_cmd, test_cmd = cmds[0], cmds[1]
    assert "pip install" in run_cmd and "granjax" in run_cmd
    assert 'pip install ".[test]"' in test_cmd and "pytest" in test_cmd


def test_ci_runs_the_readme_test_command():
    test_cmd = _readme_commands()[1]
    # the README's command after creating the venv is the one CI runs
    tail = test_cmd.split("&&", 1)[1].strip()
    assert tail in (ROOT / ".ci" / "run").read_text()


def test_ci_builds_the_readme_docs_command():
    docs_cmd = next(c for c in _readme_commands() if "sphinx" in c)
    assert 'pip install ".[docs]"' in docs_cmd and "-W" in docs_cmd
    assert docs_cmd.strip() in (ROOT / ".ci" / "run").read_text()


def test_cli_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    assert "models" in capsys.readouterr().out


def test_import_granjax_does_not_start_jax():
    code = "import sys, granjax, granjax.cli; print('jax' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "False"


def test_models_json_keys(capsys):
    assert cli.main(["models", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"model1_voids", "model1_particles", "model2", "model3"}
    assert set(doc["model3"]) == {"cell", "spread"}
    keys = {"values", "probabilities", "mean", "entropy", "multipliers", "converged"}
    for entry in (
        doc["model1_voids"],
        doc["model1_particles"],
        doc["model2"],
        *doc["model3"].values(),
    ):
        assert set(entry) == keys
        assert entry["converged"] is True
        assert len(entry["values"]) == len(entry["probabilities"])
        assert abs(sum(entry["probabilities"]) - 1) < 1e-12
    assert doc["model1_voids"]["values"] == list(range(3, 15))
    assert doc["model1_particles"]["values"] == list(range(2, 8))
    assert doc["model2"]["values"] == list(range(2, 8))
    assert abs(doc["model1_particles"]["mean"] - 3.23) < 1e-10


def test_models_table(capsys):  # its bad input: tests/test_bad_input.py
    assert cli.main(["models", "--mean-coordination", "3.0", "--friction", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "Model III, MinXEnt (spread reading)" in out


# The top-level documents are references, not logs: no paths of one machine, no times of day,
# no dates, no words about who ran what in which session (history lives in git).
_LOG_PATTERNS = {
    "absolute machine path": re.compile(r"(?<![\w.])/(?:work|tmp|home|root|Users)/"),
    "time of day": re.compile(
        r"\b\d{1,2}:\d{2}(?::\d{2})?\s?(?:UTC|utc)\b|\b\d{1,2}:\d{2}\s?[–-]\s?\d{1,2}:\d{2}\b"
    ),
    "date": re.compile(r"\b(?:19|20)\d{2}-\d{2}-\d{2}\b"),
    "session": re.compile(r"\b[Ss]ession \d|\b[Tt]his session\b"),
}
BENCHMARKS_MAX_CHARS = 30_000


def _tracked(*patterns):
    """Tracked files matching the git pathspecs (the top-level *.md when git is unavailable)."""
    out = subprocess.run(
        ["git", "ls-files", "--", *patterns], capture_output=True, text=True, cwd=ROOT
    )
    if out.returncode != 0:
        return sorted(p.name for p in ROOT.glob("*.md"))
    return out.stdout.split()


def _documents():
    """(name, text) of the top-level Markdown files, the documentation's pages and the
    notebooks' Markdown cells."""
    for name in _tracked("*.md"):
        if "/" not in name or name.startswith("docs/"):
            yield name, (ROOT / name).read_text(encoding="utf-8")
    for name in _tracked("notebooks/*.ipynb"):
        cells = json.loads((ROOT / name).read_text(encoding="utf-8"))["cells"]
        text = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
        yield name, text


def test_documents_are_references_not_logs():
    names = [name for name, _ in _documents()]
    assert "README.md" in names and "BENCHMARKS.md" in names
    offences = [
        f"{name}:{text.count(chr(10), 0, m.start()) + 1}: {what}: {m.group(0)!r}"
        for name, text in _documents()
        for what, pattern in _LOG_PATTERNS.items()
        for m in pattern.finditer(text)
    ]
    assert not offences, "\n".join(offences)


def test_benchmarks_md_stays_short():
    n = len((ROOT / "BENCHMARKS.md").read_text(encoding="utf-8"))
    assert n <= BENCHMARKS_MAX_CHARS, f"BENCHMARKS.md has {n} characters > {BENCHMARKS_MAX_CHARS}"
