"""The parts of jax-md that granjax uses, imported without running ``jax_md/__init__``.

jax-md's package ``__init__`` imports every one of its modules (energy, simulate, nn, ...),
and those run many small XLA compilations at import. granjax needs ``space``, ``partition``
and ``dataclasses`` only: when ``jax_md`` is not imported yet, the package is registered
here as a namespace whose submodules load on first use (``jax_md.energy`` and the others
still work, imported when touched); when it is, the loaded package is used as it is.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


def _lazy_package():
    spec = importlib.util.find_spec("jax_md")
    if spec is None:
        raise ImportError("granjax needs jax-md (pip install jax-md)")
    pkg = types.ModuleType("jax_md")
    pkg.__path__ = list(spec.submodule_search_locations)
    pkg.__spec__ = spec
    pkg.__file__ = spec.origin

    def __getattr__(name):
        if name.startswith("__"):
            raise AttributeError(name)
        return importlib.import_module(f"jax_md.{name}")

    pkg.__getattr__ = __getattr__
    sys.modules["jax_md"] = pkg
    return pkg


if "jax_md" not in sys.modules:
    _lazy_package()

from jax_md import dataclasses, partition, space  # noqa: E402

__all__ = ["dataclasses", "partition", "space"]
