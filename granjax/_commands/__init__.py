"""Subcommands of the ``granjax`` CLI (see :mod:`granjax.cli`). No JAX imports at module level."""
