"""Test helpers for the topology tests: the scenes of :mod:`granjax.topology.testing`
(lattices on the torus, small random packings) and hypothesis strategies over them."""

from __future__ import annotations

from granjax import topology
from granjax.topology.testing import (  # noqa: F401  (the tests call them as sup.NAME)
    analysed,
    lattice,
    pair_contacts,
    random_packing,
    snapshot_dict,
    wrap,
)


def packing_maps(max_disks: int, iterations=(150,)):
    """A hypothesis strategy: the faces of a random packing's load-bearing graph
    (:func:`random_packing` of 16 … ``max_disks`` disks relaxed for one of ``iterations``)
    and its journal seeds (the default seed and one random one), or ``(None, [])`` where the
    graph is not cellular."""
    from hypothesis import strategies as st

    @st.composite
    def build(draw):
        seed = draw(st.integers(0, 10_000))
        n = draw(st.integers(16, max_disks))
        relax = draw(st.sampled_from(list(iterations)))
        which = draw(st.integers(0, 1000))
        faces = analysed(random_packing(n, seed, iterations=relax))[2]
        if not faces.cellular:
            return None, []
        return faces, [topology.default_seed(faces),
                       *topology.random_seeds(faces, 1, rng_seed=which)]

    return build()


def slow_examples(max_examples: int):
    """hypothesis settings of the property tests that build packings: no deadline."""
    from hypothesis import HealthCheck, settings

    return settings(max_examples=max_examples, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
