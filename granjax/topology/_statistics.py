"""Coordination and valence histograms, journal statistics P_{l,ΔM} and H_l, the seed study."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from granjax.topology._faces import Faces, dual_faces
from granjax.topology._graph import ContactGraph
from granjax.topology._journal import Journal, JournalError, default_seed, random_seeds
from granjax.topology._torus import journal


def _counts(values: np.ndarray, size: int | None = None) -> np.ndarray:
    values = np.asarray(values, dtype=np.int64)
    n = int(values.max()) + 1 if values.size else 0
    return np.bincount(values, minlength=max(n, size or 0))


def _add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(max(a.size, b.size), dtype=np.int64)
    out[: a.size] += a
    out[: b.size] += b
    return out


@dataclass(frozen=True)
class GraphStatistics:
    """Counts of one graph, or pooled over many (then every count is a sum).

    Means are ratios of sums, so pooling keeps Euler's identity: n̄ = 2ΣM/ΣN and
    l̄ = Σ l / ΣL over the voids, which is 2ΣM/ΣL over cellular graphs.

    Attributes:
      graphs: graphs counted (1 for one graph).
      particles: all particles.
      load_bearing: N, load-bearing particles.
      contacts: M, load-bearing contacts.
      voids: faces that do not wrap (0 for a non-cellular graph once pooled).
      wrapping_faces: faces that wrap the torus.
      coordination_counts: (n_max + 1,) int, load-bearing particles with n contacts.
      valence_counts: (l_max + 1,) int, voids of valence l (non-wrapping faces; pooled: those
        of cellular graphs only).
      cellular_contacts: contacts of the cellular graphs (the M of l̄ = 2M/L).
    """

    graphs: int
    particles: int
    load_bearing: int
    contacts: int
    voids: int
    wrapping_faces: int
    coordination_counts: np.ndarray
    valence_counts: np.ndarray
    cellular_contacts: int

    @property
    def rattler_fraction(self) -> float:
        return 1.0 - self.load_bearing / self.particles if self.particles else float("nan")

    @property
    def mean_coordination(self) -> float:
        """n̄ = 2M/N (paper Eq. CoordValence)."""
        return 2.0 * self.contacts / self.load_bearing if self.load_bearing else float("nan")

    @property
    def mean_valence(self) -> float:
        """l̄ = Σ l / L over the voids counted (= 2M/L on cellular graphs)."""
        total = int(np.dot(np.arange(self.valence_counts.size), self.valence_counts))
        count = int(self.valence_counts.sum())
        return total / count if count else float("nan")

    @property
    def coordination_probabilities(self) -> np.ndarray:
        """(n_max + 1,) float, P_n."""
        return self.coordination_counts / max(int(self.coordination_counts.sum()), 1)

    @property
    def valence_probabilities(self) -> np.ndarray:
        """(l_max + 1,) float, P_l."""
        return self.valence_counts / max(int(self.valence_counts.sum()), 1)


def graph_statistics(graph: ContactGraph, faces: Faces) -> GraphStatistics:
    """Coordination and valence counts of one load-bearing graph and its faces.

    Args:
      graph: the load-bearing :class:`ContactGraph`.
      faces: its :class:`Faces`.

    Returns:
      :class:`GraphStatistics` with ``graphs = 1``; wrapping faces are counted in
      ``wrapping_faces`` and left out of ``valence_counts``.
    """
    valence = faces.valence[~faces.wrapping]
    return GraphStatistics(
        graphs=1,
        particles=graph.num_particles,
        load_bearing=graph.num_nodes,
        contacts=graph.num_edges,
        voids=int(valence.size),
        wrapping_faces=faces.wrapping_faces,
        coordination_counts=_counts(graph.coordination),
        valence_counts=_counts(valence),
        cellular_contacts=graph.num_edges if faces.cellular else 0,
    )


def pool_statistics(stats: Sequence[GraphStatistics]) -> GraphStatistics:
    """Pools per-graph statistics (the paper's ergodic average over strains and assemblies).

    Coordination counts are summed over all graphs; void counts only over cellular graphs
    (those with ``wrapping_faces == 0``), so the pooled l̄ = 2ΣM/ΣL over those graphs.
    """
    coord = np.zeros(0, dtype=np.int64)
    valence = np.zeros(0, dtype=np.int64)
    voids = 0
    for s in stats:
        coord = _add(coord, s.coordination_counts)
        if s.wrapping_faces == 0:
            valence = _add(valence, s.valence_counts)
            voids += s.voids
    return GraphStatistics(
        graphs=sum(s.graphs for s in stats),
        particles=sum(s.particles for s in stats),
        load_bearing=sum(s.load_bearing for s in stats),
        contacts=sum(s.contacts for s in stats),
        voids=voids,
        wrapping_faces=sum(s.wrapping_faces for s in stats),
        coordination_counts=coord,
        valence_counts=valence,
        cellular_contacts=sum(s.cellular_contacts for s in stats),
    )


@dataclass(frozen=True)
class JournalStatistics:
    """The joint histogram of (l, ΔM) over the real faces of one or more journals.

    The seed entry (l, l) and the pseudo-faces are left out: the paper's sums (Eqs.
    Constraint2, Constraint3, Hl) run over l >= ``min_valence`` and ΔM = 1 .. l - 1 ("the inner
    sum ignores pairs with ΔM = l, as this situation arises only with the initial, seed face").

    Attributes:
      counts: (l_max + 1, l_max + 1) int, counts[l, ΔM].
      min_valence: 3 for the particle graph (voids), 2 for the void graph (particles).
    """

    counts: np.ndarray
    min_valence: int

    @property
    def total(self) -> int:
        return int(self.counts.sum())

    @property
    def probabilities(self) -> np.ndarray:
        """(l_max + 1, l_max + 1) float, P_{l,ΔM}."""
        return self.counts / max(self.total, 1)

    @property
    def entropy(self) -> float:
        """H_l = -Σ_{l >= min_valence} Σ_{ΔM=1}^{l-1} P ln P (paper Eq. Hl); NaN if empty."""
        if self.total == 0:
            return float("nan")
        p = self.probabilities
        p = p[p > 0]
        return float(-(p * np.log(p)).sum())

    @property
    def mean_valence(self) -> float:
        """⟨l⟩ (Eq. Constraint3)."""
        return float((self.probabilities.sum(axis=1) * np.arange(self.counts.shape[0])).sum())

    @property
    def mean_delta_m(self) -> float:
        """⟨ΔM⟩ (Eq. Constraint2)."""
        return float((self.probabilities.sum(axis=0) * np.arange(self.counts.shape[1])).sum())

    def as_dict(self) -> dict[str, float]:
        """Probabilities keyed ``"l,ΔM"`` (non-zero cells only)."""
        p = self.probabilities
        return {f"{l},{m}": float(p[l, m]) for l, m in zip(*np.nonzero(self.counts), strict=True)}


def journal_statistics(
    journals: Sequence[Journal] | Journal, min_valence: int = 3
) -> JournalStatistics:
    """P_{l,ΔM} pooled over journals (real faces only, seed excluded).

    Args:
      journals: one :class:`Journal` or several (e.g. one per graph).
      min_valence: smallest l counted (3 for voids, 2 for particles in the dual journal).

    Returns:
      The :class:`JournalStatistics`.
    """
    if isinstance(journals, Journal):
        journals = [journals]
    rows = [j.entries[1:][~j.pseudo[1:]] for j in journals]
    pairs = np.concatenate(rows) if rows else np.zeros((0, 2), dtype=np.int64)
    ok = (pairs[:, 0] >= min_valence) & (pairs[:, 1] >= 1) & (pairs[:, 1] <= pairs[:, 0] - 1)
    pairs = pairs[ok]
    size = int(pairs.max()) + 1 if pairs.size else min_valence + 1
    cells = np.bincount(pairs[:, 0] * size + pairs[:, 1], minlength=size * size)
    counts = cells.astype(np.int64).reshape(size, size)
    return JournalStatistics(counts=counts, min_valence=min_valence)


@dataclass(frozen=True)
class SeedStudy:
    """Journals of one graph from many seeds (the paper's check of seed dependence).

    Attributes:
      seeds: (K, 2) int, (face, vertex) per seed; row 0 is the default seed.
      entropy: (K,) float, H_l of each journal (NaN where it failed).
      probabilities: (K, l_max + 1, l_max + 1) float, P_{l,ΔM} of each journal (NaN where
        it failed).
      mean_delta_m: (K,) float, ⟨ΔM⟩ of each journal (NaN where it failed).
      failed: (K,) bool, seeds whose journal raised :class:`~granjax.topology.JournalError`
        (lifted reading: a full lap of pseudo-faces, possible on graphs with pendant
        blocks); the spreads
        below are over the other seeds.
    """

    seeds: np.ndarray
    entropy: np.ndarray
    probabilities: np.ndarray
    mean_delta_m: np.ndarray
    failed: np.ndarray

    @property
    def entropy_mean(self) -> float:
        ok = self.entropy[~self.failed]
        return float(ok.mean()) if ok.size else float("nan")

    @property
    def entropy_std(self) -> float:
        ok = self.entropy[~self.failed]
        return float(ok.std(ddof=1)) if ok.size > 1 else 0.0

    @property
    def probability_mean(self) -> np.ndarray:
        """(l_max + 1, l_max + 1) float, mean of each P_{l,ΔM} over the seeds."""
        ok = self.probabilities[~self.failed]
        return ok.mean(axis=0) if ok.shape[0] else np.zeros(self.probabilities.shape[1:])

    @property
    def probability_std(self) -> np.ndarray:
        """(l_max + 1, l_max + 1) float, spread of each P_{l,ΔM} over the seeds."""
        ok = self.probabilities[~self.failed]
        if ok.shape[0] < 2:
            return np.zeros(self.probabilities.shape[1:])
        return ok.std(axis=0, ddof=1)


def seed_study(
    faces: Faces,
    num_seeds: int,
    rng_seed: int = 0,
    min_valence: int = 3,
    default: tuple[int, int] | None = None,
    *,
    reading: str = "torus",
    terminus: str | None = None,
) -> SeedStudy:
    """Runs the journal from the default seed and ``num_seeds`` random ones (fixed RNG).

    Args:
      faces: the map (particle graph, or its dual with ``min_valence = 2``).
      num_seeds: further seeds drawn by :func:`~granjax.topology.random_seeds`.
      rng_seed: seed of ``numpy.random.default_rng``.
      min_valence: passed to :func:`journal_statistics`.
      default: the first seed (default: :func:`~granjax.topology.default_seed`).
      reading, terminus: passed to :func:`~granjax.topology.journal`.

    Returns:
      The :class:`SeedStudy` (num_seeds + 1 journals).
    """
    seeds = [default or default_seed(faces), *random_seeds(faces, num_seeds, rng_seed)]
    stats: list[JournalStatistics | None] = []
    for s in seeds:
        try:
            j = journal(faces, seed=s, reading=reading, terminus=terminus)
            stats.append(journal_statistics(j, min_valence))
        except JournalError:
            stats.append(None)
    size = max([s.counts.shape[0] for s in stats if s is not None], default=min_valence + 1)
    probs = np.full((len(stats), size, size), np.nan)
    for k, s in enumerate(stats):
        if s is not None:
            n = s.counts.shape[0]
            probs[k] = 0.0
            probs[k, :n, :n] = s.probabilities
    nan = float("nan")
    return SeedStudy(
        seeds=np.asarray(seeds, dtype=np.int64).reshape(-1, 2),
        entropy=np.array([nan if s is None else s.entropy for s in stats]),
        probabilities=probs,
        mean_delta_m=np.array([nan if s is None else s.mean_delta_m for s in stats]),
        failed=np.array([s is None for s in stats]),
    )


def dual_journal(faces: Faces, seed: tuple[int, int] | None = None, **options) -> Journal:
    """The journal {(n, ΔM)} on the void graph (paper Table 1).

    Faces of the dual are the load-bearing particles (valence n), nodes are the voids. Its
    pseudo-faces are (2, 1) like real two-contact particles: use ``Journal.pseudo`` to tell
    them apart. Statistics: ``journal_statistics(j, min_valence=2)``, with ⟨n⟩ = n̄ and
    ⟨ΔM⟩ = n̄/2 in the large-patch limit.

    Args:
      faces: the particle graph's :class:`Faces` (must be cellular).
      seed: (particle, void) in the dual's numbering (dual face, dual node); default: the
        particle nearest the cell centre and its void first counter-clockwise from +x.
      **options: ``num_faces`` (real dual faces, i.e. particles, to add; default N),
        ``reading`` and ``terminus``, as in :func:`~granjax.topology.journal`.
    """
    return journal(dual_faces(faces), seed=seed, **options)
