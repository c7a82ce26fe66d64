"""The package as installed: one version, the licence pyproject names, the citation, the
extras, ``python -m granjax``."""

import importlib.metadata
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import granjax

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_version_is_written_once_and_is_the_installed_one():
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "granjax.__version__"}
    assert granjax.__version__ == importlib.metadata.version("granjax")


def test_license_file_is_the_licence_pyproject_names():
    assert PYPROJECT["project"]["license"] == {"text": "MIT"}
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License")
    assert "Permission is hereby granted, free of charge" in text


def test_citation_cites_the_toolkit_at_its_version_and_the_paper():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == granjax.__version__
    paper = cff["preferred-citation"]
    assert paper["type"] == "article"
    assert paper["title"].startswith("Dense granular flow at the critical state")
    assert paper["authors"][0]["family-names"] == "Kuhn"


def test_classifiers_name_the_python_that_runs_the_tests():
    classifiers = PYPROJECT["project"]["classifiers"]
    minor = f"Programming Language :: Python :: {sys.version_info[0]}.{sys.version_info[1]}"
    assert minor in classifiers
    assert "License :: OSI Approved :: MIT License" in classifiers


def test_extras():
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert {"test", "docs", "notebooks", "cuda", "peers"} <= set(extras)
    assert any(d.startswith("jax[cuda12]") for d in extras["cuda"])
    assert any(d.startswith("lammps[mpi]") for d in extras["peers"])
    assert any(d.startswith("sphinx") for d in extras["docs"])


def test_python_dash_m_granjax_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "granjax", "--version"], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == f"granjax {granjax.__version__}"
    helped = subprocess.run([sys.executable, "-m", "granjax", "--help"], capture_output=True,
                            text=True, check=True, cwd=ROOT)
    assert "shear" in helped.stdout and "reproduce" in helped.stdout
