"""Shared test configuration: float64 everywhere (the solvers' 1e-12 residuals need it), and
one persistent compilation cache for the session (a fresh folder, shared with the CLI
subprocesses the tests start: each kernel compiles once per session, not once per process,
and the user's own cache is neither read nor written)."""

import os
import tempfile

_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="granjax-test-compile-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def pytest_sessionfinish(session, exitstatus):
    if _CACHE is not None:
        import shutil

        shutil.rmtree(_CACHE, ignore_errors=True)
