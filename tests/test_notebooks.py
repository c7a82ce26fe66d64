"""The notebooks (issue 6) run end to end with nbclient and are stored without outputs.

Marked ``notebook`` (and ``slow``: about a minute each on two idle cores); part of the default
suite. Deselect with ``-m "not notebook"``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_the_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == [
        "01_quickstart.ipynb", "02_friction_sweep.ipynb", "03_models_and_gradients.ipynb",
        "04_polydisperse.ipynb", "05_your_own_study.ipynb", "06_sensitivity_study.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, path.name


@pytest.mark.notebook
@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, monkeypatch):
    # the kernel imports the working tree's granjax (installed or not)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(ROOT)}})
    t0 = time.monotonic()
    client.execute()  # raises CellExecutionError on any failing cell
    wall = time.monotonic() - t0
    # the executed copy, for the documentation build to render without running it again
    # (docs/_ext/granjax_docs.py takes it where its code is the committed code; not committed)
    (ROOT / ".nbexec").mkdir(exist_ok=True)
    nbformat.write(nb, ROOT / ".nbexec" / path.name)
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
                 for o in c.outputs)
    assert images >= 1, f"{path.name}: no inline figure"
    print(f"{path.name}: {wall:.0f} s")
