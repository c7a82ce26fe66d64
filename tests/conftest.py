"""Shared test configuration: float64 everywhere (the solvers' 1e-12 residuals need it), one
persistent compilation cache for the session, and the heaviest modules scheduled first.

The cache is a fresh folder made by the process that starts pytest and inherited by the
pytest-xdist workers (``-n auto``) and by the CLI subprocesses and notebook kernels the tests start:
a kernel compiles once per session, not once per process, and the user's own cache is neither
read nor written. Kernels that compile in more than 0.2 s are stored (granjax's own threshold,
:data:`granjax.compile_cache.MIN_COMPILE_SECONDS`; JAX's default of 1 s would leave most of the
small test engines out of the cache, to be compiled again in every worker).
"""

import os
import tempfile

_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="granjax-test-compile-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

#: Modules run first, heaviest first (by their measured wall time), so that with the README's
#: ``-n auto`` (``--dist loadfile --no-loadscope-reorder`` in pyproject.toml: whole modules,
#: in this order) the longest modules start at once and the short ones fill in behind them.
HEAVY_FIRST = ("test_faults", "test_entropy_models", "test_dem_protocol", "test_notebooks",
               "test_entropy_solver", "test_dem_sharding", "test_dem_dynamics",
               "test_dem_compile", "test_distributed", "test_dem_sizes", "test_reproduce",
               "test_sensitivity", "test_checkpoints", "test_config")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(HEAVY_FIRST)}
    # a stable sort on the module alone: every module's tests stay together and in order
    items.sort(key=lambda item: rank.get(item.module.__name__.rpartition(".")[2],
                                         len(rank)))


def pytest_sessionfinish(session, exitstatus):
    if _CACHE is not None:
        import shutil

        shutil.rmtree(_CACHE, ignore_errors=True)
