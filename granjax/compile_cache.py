"""JAX's persistent compilation cache, on by default for granjax.

Compiled DEM kernels are stored on disk and reused by later processes (a second ``granjax
shear``, the notebooks, the test suite's subprocesses), so a kernel compiles once per machine
rather than once per process. Where it lives, first match:

1. JAX's own setting (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), left as it is;
2. ``$XDG_CACHE_HOME/granjax/jax``;
3. ``~/.cache/granjax/jax``.

``GRANJAX_COMPILE_CACHE=0`` (or ``granjax shear --no-compile-cache``, which sets it) turns it
off. :func:`configure` is called by the commands that compile (``granjax shear``, ``reproduce``,
``models``) before any kernel is compiled; importing granjax never turns it on. In a notebook
or script, call ``granjax.compile_cache.configure()`` first to share the CLI's cache.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The environment variable that turns the cache off ("0", "off", "false", "no").
ENV = "GRANJAX_COMPILE_CACHE"
#: Compilations shorter than this (seconds) are not written to the cache.
MIN_COMPILE_SECONDS = 0.2


def enabled() -> bool:
    """Whether granjax turns the persistent cache on (``GRANJAX_COMPILE_CACHE``)."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "off", "false", "no")


def default_dir() -> Path:
    """``$XDG_CACHE_HOME/granjax/jax`` (``~/.cache/granjax/jax`` when unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "granjax" / "jax"


def configure() -> str | None:
    """Turn the persistent cache on (unless disabled); returns its folder, or None."""
    import jax

    if not enabled():
        return None
    folder = jax.config.jax_compilation_cache_dir
    if not folder:
        folder = str(default_dir())
        jax.config.update("jax_compilation_cache_dir", folder)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return folder


class CompileLog:
    """Counts XLA compilations, and their seconds, by function name while active.

    A context manager over :mod:`jax.monitoring` (the backend-compile event, which also
    fires when an executable comes from the persistent cache)::

        with CompileLog() as log:
            ...
        log.count("local"), log.seconds()   # names as jax gives them, "jit(local)" or "local"

    Attributes:
      events: [(function name, seconds)] in order.
    """

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self):
        self.events: list[tuple[str, float]] = []

    def _listen(self, event: str, duration: float, **kwargs) -> None:
        if event == self.EVENT:
            self.events.append((str(kwargs.get("fun_name", "?")), float(duration)))

    def __enter__(self) -> CompileLog:
        import jax.monitoring

        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def __exit__(self, *exc) -> None:
        import jax.monitoring

        jax.monitoring.unregister_event_duration_listener(self._listen)

    @staticmethod
    def _is(event_name: str, name: str | None) -> bool:
        return name is None or event_name in (name, f"jit({name})")

    def count(self, name: str | None = None) -> int:
        """Compilations of the function ``name`` (None: all)."""
        return sum(1 for n, _ in self.events if self._is(n, name))

    def seconds(self, name: str | None = None) -> float:
        """Seconds spent compiling ``name`` (None: all)."""
        return sum(s for n, s in self.events if self._is(n, name))
