"""Fabric and force networks of the load-bearing contacts: anisotropies, strong/weak split, sliding.

The contact, normal-force and tangential-force anisotropies are the second-order (cos 2θ)
harmonics of the angular distributions of the contact normals and of the mean forces, the
description of Rothenburg & Bathurst (Géotechnique 39, 601, 1989), in the tensorial form of
Radjai, Wolf, Jean & Moreau (Phys. Rev. Lett. 80, 61, 1998) and Azéma & Radjai (Phys. Rev. E 85,
031303, 2012). With ``n`` the unit normal (branch i->j over its length), ``t = (-n_y, n_x)`` and
``f_n, f_t`` the normal and tangential force on ``j``, over the ``M`` load-bearing contacts

.. math::

    F = \\tfrac{1}{M}\\sum n \\otimes n, \\quad
    \\chi_n = \\frac{\\sum f_n\\, n \\otimes n}{\\sum f_n}, \\quad
    \\chi_t = \\frac{\\sum f_t\\, (n \\otimes t + t \\otimes n)/2}{\\sum f_n},

and, with ``Δ(T)`` the difference of the two eigenvalues of a symmetric 2 × 2 tensor,

.. math::

    a_c = 2\\,Δ(F), \\quad a_c + a_n = 2\\,Δ(\\chi_n), \\quad
    a_c + a_n + a_t = 2\\,Δ(\\chi_n + \\chi_t),

so that ``E(θ) = (1 + a_c cos 2(θ − θ_c)) / 2π`` is the fitted distribution of contact directions.
The stress of the contacts is ``σ = (1/V) Σ sym(f ⊗ l)``; with every branch length replaced by
its mean, ``q/p = Δ(σ)/tr σ = (a_c + a_n + a_t)/2`` (Rothenburg & Bathurst's stress–force–fabric
relation; neglected are the branch-length anisotropy and the correlation of lengths with forces).

Pooled statistics are ratios of sums over the graphs (every tensor, count and stress summed
first), so a pooled anisotropy is that of all the contacts together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from granjax.topology._graph import ContactGraph, load_bearing_graph
from granjax.topology._snapshot import Snapshot

SLIDING_TOL: float = 1e-6
"""Default relative tolerance of the sliding test ``|f_t| >= μ f_n (1 − tol)`` (the DEM caps
``|f_t|`` at ``μ f_n`` exactly, up to rounding)."""


@dataclass(frozen=True)
class FabricStatistics:
    """Fabric and force-network statistics of one graph, or of several pooled.

    The sums (first block) are what pooling adds; every other attribute is derived from them
    (NaN where undefined: no contacts, no force, no friction).

    Attributes:
      contacts: M, load-bearing contacts.
      fabric_sum: (2, 2) float, Σ n ⊗ n.
      normal_sum: (2, 2) float, Σ f_n n ⊗ n, force units.
      tangential_sum: (2, 2) float, Σ f_t sym(n ⊗ t), force units.
      branch_sum: (2, 2) float, Σ |l| n ⊗ n, length units.
      force_sum: Σ f_n, force units.
      length_sum: Σ |l|, length units.
      stress_sum: (2, 2) float, Σ sym(f ⊗ l) (force × length; divide by ``volume`` for σ).
      strong_stress_sum: (2, 2) float, the same over the strong contacts (f_n > ⟨f_n⟩).
      volume: Σ det H, the cell areas, length².
      strong_contacts: contacts with f_n > ⟨f_n⟩ of their own graph.
      sliding_contacts: contacts with |f_t| >= μ f_n (1 − tol), among ``friction_contacts``.
      friction_contacts: contacts whose graph has a known friction μ > 0.
      tail_contacts: contacts with f_n / ⟨f_n⟩ > 1.
      tail_excess: Σ (f_n / ⟨f_n⟩ − 1) over those.
      normalized_forces: (M,) float, f_n / ⟨f_n⟩ of each contact (⟨⟩ over its own graph).
      contact_directions: (M,) float, the angle of each n in [0, π), radians from x.
      fabric_anisotropy: a_c, 2 Δ(F).
      fabric_direction: θ_c, major principal direction of F, radians in (−π/2, π/2] from x.
      force_anisotropy_normal: a_n, 2 Δ(χ_n) − a_c.
      force_anisotropy_tangential: a_t, 2 Δ(χ_n + χ_t) − a_c − a_n.
      branch_anisotropy: a_l, 2 Δ(Σ |l| n ⊗ n / Σ |l|) − a_c.
      stress_ratio: q/p = Δ(σ) / tr σ of the load-bearing contacts' stress (principal values).
      stress_ratio_reconstructed: (a_c + a_n + a_t) / 2.
      mean_normal_force: ⟨f_n⟩ = Σ f_n / M, force units.
      strong_contact_fraction: strong contacts / M.
      strong_stress_share: tr σ_strong / tr σ, the strong network's share of p.
      strong_deviator_share: the strong network's share of q, σ_strong projected on the unit
        deviator of σ (the weak network carries the rest, possibly a negative share).
      sliding_fraction: sliding contacts / friction contacts.
      force_tail_exponent: β of P(x) ∝ exp(−β x) for x = f_n / ⟨f_n⟩ > 1, the maximum
        likelihood estimate ``tail_contacts / tail_excess``.
      force_tail_exponent_error: its standard error β / sqrt(tail_contacts).
    """

    contacts: int
    fabric_sum: np.ndarray
    normal_sum: np.ndarray
    tangential_sum: np.ndarray
    branch_sum: np.ndarray
    force_sum: float
    length_sum: float
    stress_sum: np.ndarray
    strong_stress_sum: np.ndarray
    volume: float
    strong_contacts: int
    sliding_contacts: int
    friction_contacts: int
    tail_contacts: int
    tail_excess: float
    normalized_forces: np.ndarray
    contact_directions: np.ndarray
    fabric_anisotropy: float
    fabric_direction: float
    force_anisotropy_normal: float
    force_anisotropy_tangential: float
    branch_anisotropy: float
    stress_ratio: float
    stress_ratio_reconstructed: float
    mean_normal_force: float
    strong_contact_fraction: float
    strong_stress_share: float
    strong_deviator_share: float
    sliding_fraction: float
    force_tail_exponent: float
    force_tail_exponent_error: float

    @property
    def stress(self) -> np.ndarray:
        """(2, 2) float, σ = stress_sum / volume, force per length (compression positive)."""
        return self.stress_sum / self.volume if self.volume > 0 else np.full((2, 2), np.nan)

    def as_dict(self) -> dict[str, float | int | None]:
        """The scalar statistics (JSON-ready: NaN as None), keyed by attribute name."""
        keys = (
            "contacts", "fabric_anisotropy", "fabric_direction", "force_anisotropy_normal",
            "force_anisotropy_tangential", "branch_anisotropy", "stress_ratio",
            "stress_ratio_reconstructed", "mean_normal_force", "strong_contact_fraction",
            "strong_stress_share", "strong_deviator_share", "sliding_fraction",
            "force_tail_exponent", "force_tail_exponent_error",
        )  # fmt: skip
        out: dict[str, float | int | None] = {}
        for key in keys:
            v = getattr(self, key)
            out[key] = v if isinstance(v, int) else (None if math.isnan(v) else float(v))
        return out


def _gap(t: np.ndarray) -> tuple[float, float]:
    """(λ1 − λ2, major principal direction in (−π/2, π/2]) of the symmetric part of ``t``."""
    a, b, c = float(t[0, 0]), 0.5 * float(t[0, 1] + t[1, 0]), float(t[1, 1])
    return math.hypot(a - c, 2.0 * b), 0.5 * math.atan2(2.0 * b, a - c)


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else float("nan")


def _from_sums(
    contacts, fabric_sum, normal_sum, tangential_sum, branch_sum, force_sum, length_sum,
    stress_sum, strong_stress_sum, volume, strong, sliding, friction_contacts, tail_contacts,
    tail_excess, normalized, directions,
) -> FabricStatistics:  # fmt: skip
    nan = float("nan")
    gap_c, theta_c = _gap(fabric_sum)
    a_c = 2.0 * _ratio(gap_c, contacts)
    a_cn = 2.0 * _ratio(_gap(normal_sum)[0], force_sum)
    a_cnt = 2.0 * _ratio(_gap(normal_sum + tangential_sum)[0], force_sum)
    a_cl = 2.0 * _ratio(_gap(branch_sum)[0], length_sum)
    gap_s, theta_s = _gap(stress_sum)
    trace = float(np.trace(stress_sum))
    # the unit deviator of σ: q = <σ, D> with D = [[cos 2θ, sin 2θ], [sin 2θ, -cos 2θ]] / 2
    c2, s2 = math.cos(2.0 * theta_s), math.sin(2.0 * theta_s)
    strong_sym = 0.5 * (strong_stress_sum + strong_stress_sum.T)
    q_strong = 0.5 * (c2 * (strong_sym[0, 0] - strong_sym[1, 1]) + 2.0 * s2 * strong_sym[0, 1])
    beta = _ratio(tail_contacts, tail_excess)
    return FabricStatistics(
        contacts=int(contacts),
        fabric_sum=fabric_sum,
        normal_sum=normal_sum,
        tangential_sum=tangential_sum,
        branch_sum=branch_sum,
        force_sum=float(force_sum),
        length_sum=float(length_sum),
        stress_sum=stress_sum,
        strong_stress_sum=strong_stress_sum,
        volume=float(volume),
        strong_contacts=int(strong),
        sliding_contacts=int(sliding),
        friction_contacts=int(friction_contacts),
        tail_contacts=int(tail_contacts),
        tail_excess=float(tail_excess),
        normalized_forces=normalized,
        contact_directions=directions,
        fabric_anisotropy=a_c,
        fabric_direction=theta_c if contacts else nan,
        force_anisotropy_normal=a_cn - a_c,
        force_anisotropy_tangential=a_cnt - a_cn,
        branch_anisotropy=a_cl - a_c,
        stress_ratio=_ratio(gap_s, trace),
        stress_ratio_reconstructed=0.5 * a_cnt,
        mean_normal_force=_ratio(force_sum, contacts),
        strong_contact_fraction=_ratio(strong, contacts),
        strong_stress_share=_ratio(float(np.trace(strong_stress_sum)), trace),
        strong_deviator_share=_ratio(q_strong, 0.5 * gap_s) if gap_s > 0 else nan,
        sliding_fraction=_ratio(sliding, friction_contacts),
        force_tail_exponent=beta,
        force_tail_exponent_error=beta / math.sqrt(tail_contacts) if tail_contacts else nan,
    )


def fabric_statistics(
    snapshot: Snapshot,
    graph: ContactGraph | None = None,
    *,
    friction: float | None = None,
    sliding_tol: float = SLIDING_TOL,
) -> FabricStatistics:
    """Fabric, force anisotropies, strong/weak split and sliding of the load-bearing contacts.

    Rattlers and islands are out: only the contacts of ``graph`` count.

    .. math::

        q/p \\approx (a_c + a_n + a_t) / 2, \\qquad
        \\text{sliding: } |f_t| \\ge \\mu f_n (1 - \\text{tol})

    Args:
      snapshot: the validated :class:`~granjax.topology.Snapshot` (its forces: ``normal_force``
        (M,) >= 0 and ``tangential_force`` (M,) along t = (−n_y, n_x), on particle j).
      graph: its :func:`~granjax.topology.load_bearing_graph` (default: made here, force
        threshold 0).
      friction: μ >= 0 (default: ``snapshot.meta["friction"]``; the sliding fraction is NaN
        where it is unknown or 0).
      sliding_tol: relative tolerance of the sliding test, in [0, 1).

    Returns:
      The :class:`FabricStatistics` of this graph.

    Raises:
      ValueError: for a negative or non-finite ``friction``, ``sliding_tol`` outside [0, 1), or
        a ``graph`` that is not of this snapshot.
    """
    if not (0.0 <= sliding_tol < 1.0):
        raise ValueError(f"sliding_tol: {sliding_tol!r}, expected a value in [0, 1)")
    if friction is None:
        friction = snapshot.meta.get("friction")
    if friction is not None:
        friction = float(friction)
        if not math.isfinite(friction) or friction < 0:
            raise ValueError(f"friction: {friction!r}, expected a finite value >= 0")
    if graph is None:
        graph = load_bearing_graph(snapshot)
    elif graph.num_particles != snapshot.num_particles or (
        graph.num_edges and int(graph.contact_index.max()) >= snapshot.num_contacts
    ):
        raise ValueError(
            f"graph: {graph.num_particles} particles / contact rows up to "
            f"{int(graph.contact_index.max()) if graph.num_edges else -1}, not a graph of "
            f"{snapshot.source} ({snapshot.num_particles} particles, "
            f"{snapshot.num_contacts} contacts)"
        )
    idx = graph.contact_index
    m = idx.size
    i, j = snapshot.contacts[idx].T
    branch = snapshot.positions[j] + snapshot.shifts[idx] @ snapshot.box.T - snapshot.positions[i]
    length = np.sqrt(np.einsum("ci,ci->c", branch, branch))
    n = branch / length[:, None] if m else branch
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    fn = snapshot.normal_force[idx]
    ft = snapshot.tangential_force[idx]
    nn = np.einsum("ci,cj->cij", n, n)  # (M, 2, 2)
    nt = np.einsum("ci,cj->cij", n, t)
    nt = 0.5 * (nt + nt.transpose(0, 2, 1))
    force_sum = float(fn.sum())
    mean_fn = force_sum / m if m else float("nan")
    # sym(f ⊗ l) = |l| (f_n n ⊗ n + f_t sym(t ⊗ n))
    per_contact = (length * fn)[:, None, None] * nn + (length * ft)[:, None, None] * nt
    strong = fn > mean_fn if m else np.zeros(0, dtype=bool)
    normalized = fn / mean_fn if force_sum > 0 else np.full(m, np.nan)
    tail = normalized > 1.0
    if friction is not None and friction > 0:
        sliding = int(np.count_nonzero(np.abs(ft) >= friction * fn * (1.0 - sliding_tol)))
        friction_contacts = m
    else:
        sliding, friction_contacts = 0, 0
    return _from_sums(
        m,
        nn.sum(axis=0),
        np.einsum("c,cij->ij", fn, nn),
        np.einsum("c,cij->ij", ft, nt),
        np.einsum("c,cij->ij", length, nn),
        force_sum,
        float(length.sum()),
        per_contact.sum(axis=0),
        per_contact[strong].sum(axis=0),
        float(np.linalg.det(snapshot.box)),
        int(np.count_nonzero(strong)),
        sliding,
        friction_contacts,
        int(np.count_nonzero(tail)),
        float((normalized[tail] - 1.0).sum()),
        normalized,
        np.mod(np.arctan2(n[:, 1], n[:, 0]), np.pi),
    )


def pool_fabric(stats: Sequence[FabricStatistics]) -> FabricStatistics:
    """Pools graphs as ratios of sums: every tensor, count and stress summed, then the ratios.

    Args:
      stats: per-graph (or already pooled) :class:`FabricStatistics`, at least one.

    Returns:
      The pooled :class:`FabricStatistics` (``normalized_forces``, each graph's forces over its
      own mean, and ``contact_directions`` concatenated).

    Raises:
      ValueError: for an empty ``stats``.
    """
    if not stats:
        raise ValueError("stats: empty, expected at least one FabricStatistics")

    def total(name):
        return sum((getattr(s, name) for s in stats[1:]), getattr(stats[0], name))

    names = (
        "contacts", "fabric_sum", "normal_sum", "tangential_sum", "branch_sum", "force_sum",
        "length_sum", "stress_sum", "strong_stress_sum", "volume", "strong_contacts",
        "sliding_contacts", "friction_contacts", "tail_contacts", "tail_excess",
    )  # fmt: skip
    return _from_sums(
        *(total(k) for k in names),
        np.concatenate([s.normalized_forces for s in stats]),
        np.concatenate([s.contact_directions for s in stats]),
    )


def force_distribution(
    stats: FabricStatistics, bin_width: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """P(f/⟨f⟩): the histogram density of the normalized normal forces.

    Args:
      stats: :class:`FabricStatistics` of a graph or pooled.
      bin_width: > 0, width of the bins in units of ⟨f_n⟩, from 0 to past the largest force.

    Returns:
      ``(edges, density)``: (K + 1,) float bin edges and (K,) float density (integrates to 1;
      empty arrays for a graph without force).

    Raises:
      ValueError: for a ``bin_width`` that is not finite and > 0.
    """
    if not (math.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width: {bin_width!r}, expected a finite value > 0")
    x = stats.normalized_forces[np.isfinite(stats.normalized_forces)]
    if x.size == 0:
        return np.zeros(0), np.zeros(0)
    k = int(math.floor(float(x.max()) / bin_width)) + 1
    edges = bin_width * np.arange(k + 1)
    counts = np.bincount(np.minimum((x / bin_width).astype(np.int64), k - 1), minlength=k)
    return edges, counts / (x.size * bin_width)


def fabric_summary(
    items: Sequence[Snapshot | tuple[Snapshot, ContactGraph]],
    *,
    friction: float | None = None,
    sliding_tol: float = SLIDING_TOL,
) -> tuple[list[FabricStatistics], FabricStatistics]:
    """Per-graph and pooled fabric statistics of many snapshots.

    Args:
      items: snapshots (their load-bearing graph made here, force threshold 0) or
        ``(snapshot, graph)`` pairs, at least one.
      friction, sliding_tol: as for :func:`fabric_statistics`.

    Returns:
      ``(per_graph, pooled)``.

    Raises:
      ValueError: for an empty ``items`` and as :func:`fabric_statistics`.
    """
    if not items:
        raise ValueError("items: empty, expected at least one snapshot")
    per_graph = []
    for item in items:
        snap, graph = item if isinstance(item, tuple) else (item, None)
        per_graph.append(fabric_statistics(snap, graph, friction=friction, sliding_tol=sliding_tol))
    return per_graph, pool_fabric(per_graph)
