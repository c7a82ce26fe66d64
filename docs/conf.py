"""Sphinx configuration of the granjax documentation site.

Build (strict: every warning is an error, every cross-reference checked)::

    pip install ".[docs]"
    python -m sphinx -W --keep-going -n -b html docs docs/_build/html

Pages under ``docs/generated/`` are written at build time by ``docs/_ext/granjax_docs.py``
from the code and the committed results (the paper's figures and Table 2 with their numbers,
the file formats, the bad-input table, the API lists, the notebooks); nothing there is typed
by hand and the folder is not committed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # the working tree's granjax, installed or not
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import granjax  # noqa: E402

project = "granjax"
author = "the granjax authors"
copyright = "the granjax authors (MIT licence)"
release = version = granjax.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "myst_nb",
    "granjax_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "jupyter_execute", "**.ipynb_checkpoints"]
html_theme = "furo"
html_title = f"granjax {release}"

# Strictness: nitpicky checks every cross-reference. Names outside granjax (numpy, jax, the
# standard library) would need intersphinx, which needs the network at build time; they are
# the only ones let through.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|jax|jnp|jaxlib|jax_md|optax|equinox|eqx|matplotlib|gsd|tqdm"
               r"|collections|typing|pathlib|os|argparse|dataclasses|types|io|json|tomllib"
               r"|subprocess)(\..*)?"),
    (r"py:.*", r"(Path|Any|Callable|Sequence|Mapping|Iterable|Iterator|NamedTuple|ArrayLike"
               r"|Array|ndarray|PRNGKey|PathLike|TextIO|Literal|Self|optional|callable"
               r"|array_like|array|float|int|str|bool|tuple|list|dict|None|NoneType|object|Figure)"),
]

# autodoc / autosummary: the API pages are generated from the docstrings (Google style).
autosummary_generate = False
autosummary_imported_members = True
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_custom_sections = [("Attributes", "params_style")]

# MyST / myst-nb: Markdown pages and notebooks.
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist", "substitution"]
myst_substitutions = {"release": release}
myst_heading_anchors = 3
# Notebooks: stored without outputs (tests/test_notebooks.py); executed here ("cache": again
# only when a notebook changes), except those a test run already executed with today's code,
# which are rendered as they are (see the contributing page).
nb_execution_mode = os.environ.get("GRANJAX_DOCS_EXECUTE", "cache")
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
smartquotes = False  # "--resume" in the CLI reference stays two hyphens
