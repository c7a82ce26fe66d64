"""Shared test configuration: float64 everywhere (the solvers' 1e-12 residuals need it)."""

import jax

jax.config.update("jax_enable_x64", True)
