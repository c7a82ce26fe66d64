"""The project's own contracts: README commands, CI script, CLI."""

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


def test_models_table_and_bad_input(capsys):
    assert cli.main(["models", "--mean-coordination", "3.0", "--friction", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "Model III, MinXEnt (spread reading)" in out
    assert cli.main(["models", "--mean-coordination", "1.9"]) == 2
    assert "mean_coordination must be > 2" in capsys.readouterr().err
    assert cli.main(["models", "--diameters", "1", "2", "--fractions", "1"]) == 2
    assert "--fractions needs one value per diameter" in capsys.readouterr().err
