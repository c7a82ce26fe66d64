"""Fabric and force networks: anisotropies on constructed contact sets, the stress–force–fabric
relation on DEM snapshots, pooling as ratios of sums, and their place in ``granjax analyze``."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import test_topology_support as sup

from granjax import cli, plotting, topology

DATA = Path(__file__).parent / "data"
CRITICAL = sorted((DATA / "critical676").glob("*.npz"))
FABRIC_KEYS = {
    "fabric_anisotropy",
    "fabric_direction",
    "force_anisotropy_normal",
    "force_anisotropy_tangential",
    "strong_contact_fraction",
    "strong_stress_share",
    "sliding_fraction",
}
# sums of a few hundred O(1) terms in float64: exact constructions agree to ~1e-15 relative;
# 1e-12 leaves room for the eigenvalue gap's cancellation
EXACT = 1e-12


def _pairs(angles, normal=None, tangential=None, friction=0.5):
    """A snapshot of disjoint touching pairs, one contact per angle (radians): unit branch
    vectors, disks of radius 0.5, pairs far apart in a large cell."""
    angles = np.asarray(angles, float)
    m = angles.size
    side = math.ceil(math.sqrt(m))
    box = np.diag([4.0 * side, 4.0 * side])
    k = np.arange(m)
    first = np.stack([4.0 * (k % side) + 2.0, 4.0 * (k // side) + 2.0], 1)
    second = first + np.stack([np.cos(angles), np.sin(angles)], 1)
    positions = np.empty((2 * m, 2))
    positions[0::2], positions[1::2] = first, second
    contacts = np.stack([2 * k, 2 * k + 1], 1)
    data = sup.snapshot_dict(box, positions, np.full(2 * m, 0.5), contacts, np.zeros((m, 2)))
    data["normal_force"] = np.ones(m) if normal is None else np.asarray(normal, float)
    data["tangential_force"] = np.zeros(m) if tangential is None else np.asarray(tangential)
    data["meta"] = json.dumps({"friction": friction})
    snap = topology.read_snapshot(data)
    # every pair is its own component: the largest-component rule would keep one pair, so the
    # statistics are given every contact (the only graph field they read)
    graph = topology.load_bearing_graph(snap)
    return snap, dataclasses.replace(graph, contact_index=np.arange(m))


def _uniform(k, offset=0.0):
    """k >= 3 directions evenly spaced over [0, π): Σ exp(2iθ) = Σ exp(4iθ) = 0."""
    return offset + np.pi * np.arange(k) / k


@pytest.mark.parametrize("kind", ["triangular", "rhombic", "square"])
def test_isotropic_lattices_have_no_anisotropy(kind):
    snap = topology.read_snapshot(sup.lattice(kind, 6, 6, jitter=0.0))
    f = topology.fabric_statistics(snap)
    assert f.contacts == snap.num_contacts > 0
    for a in (f.fabric_anisotropy, f.force_anisotropy_normal, f.force_anisotropy_tangential):
        assert abs(a) < EXACT
    assert abs(f.stress_ratio) < EXACT and abs(f.stress_ratio_reconstructed) < EXACT
    assert f.strong_contact_fraction == 0.0  # every force equals the mean: none above it
    assert math.isnan(f.sliding_fraction)  # no friction in meta


@pytest.mark.parametrize("theta0", [0.0, 0.4, -1.2])
def test_constructed_fabric_gives_the_known_anisotropy_and_direction(theta0):
    # K evenly spaced directions (isotropic) plus m along θ0: Σ e^{2iθ} = m e^{2iθ0}, so
    # a_c = 2 m / (K + m) and the major direction is θ0
    k, m = 7, 3
    snap, graph = _pairs(np.concatenate([_uniform(k, 0.1), np.full(m, theta0)]))
    f = topology.fabric_statistics(snap, graph)
    assert f.fabric_anisotropy == pytest.approx(2 * m / (k + m), rel=EXACT)
    assert f.fabric_direction == pytest.approx(theta0, abs=EXACT)
    assert abs(f.force_anisotropy_normal) < EXACT  # equal forces
    # the rose's fitted harmonic is the second Fourier coefficient of the directions
    z = np.mean(np.exp(2j * f.contact_directions))
    assert 2 * abs(z) == pytest.approx(f.fabric_anisotropy, rel=EXACT)


def test_force_anisotropies_are_the_rothenburg_bathurst_amplitudes():
    # isotropic directions, f_n = 1 + b cos 2(θ − θn), f_t = −c sin 2(θ − θn): a_n = b, a_t = c,
    # exactly (the fourth harmonics of K = 9 evenly spaced directions vanish)
    theta = _uniform(9, 0.05)
    b, c, tn = 0.3, 0.12, 0.7
    normal = 1 + b * np.cos(2 * (theta - tn))
    snap, graph = _pairs(theta, normal, -c * np.sin(2 * (theta - tn)), friction=0.5)
    f = topology.fabric_statistics(snap, graph)
    assert abs(f.fabric_anisotropy) < EXACT
    assert f.force_anisotropy_normal == pytest.approx(b, rel=EXACT)
    assert f.force_anisotropy_tangential == pytest.approx(c, rel=EXACT)
    # unit branch vectors: q/p of the contact stress is (a_c + a_n + a_t)/2 exactly
    assert f.stress_ratio == pytest.approx((b + c) / 2, rel=EXACT)
    assert f.stress_ratio_reconstructed == pytest.approx(f.stress_ratio, rel=EXACT)
    # strong: f_n > ⟨f_n⟩ = 1
    strong = normal > 1
    assert f.strong_contact_fraction == np.count_nonzero(strong) / theta.size
    assert f.strong_stress_share == pytest.approx(normal[strong].sum() / normal.sum(), rel=EXACT)


def test_sliding_fraction_counts_contacts_at_the_coulomb_cap():
    theta = _uniform(8)
    normal = np.linspace(1.0, 2.0, 8)
    mu = 0.4
    ratio = np.array([1.0, -1.0, 1 - 1e-9, 0.99, 0.5, 0.0, -0.99999, 1.0])  # f_t / (μ f_n)
    snap, graph = _pairs(theta, normal, ratio * mu * normal, friction=mu)
    f = topology.fabric_statistics(snap, graph)
    assert f.sliding_fraction == 4 / 8  # within the default 1e-6: ±1, 1 − 1e-9, 1.0
    loose = topology.fabric_statistics(snap, graph, sliding_tol=0.02)
    assert loose.sliding_fraction == 6 / 8
    assert math.isnan(topology.fabric_statistics(snap, graph, friction=0.0).sliding_fraction)
    with pytest.raises(ValueError, match="sliding_tol"):
        topology.fabric_statistics(snap, graph, sliding_tol=1.0)
    with pytest.raises(ValueError, match="friction"):
        topology.fabric_statistics(snap, graph, friction=-0.1)


def test_exponential_forces_give_the_tail_exponent():
    # f_n ~ Exp(1): the excess over the mean of the forces above it is Exp(1) again, β = 1;
    # 20,000 contacts, the MLE's standard error is β / sqrt(~7,400) ≈ 0.012; 4 of them
    rng = np.random.default_rng(0)
    m = 20_000
    snap, graph = _pairs(rng.uniform(0, np.pi, m), rng.exponential(1.0, m))
    f = topology.fabric_statistics(snap, graph)
    assert f.force_tail_exponent == pytest.approx(1.0, abs=4 * f.force_tail_exponent_error)
    assert f.force_tail_exponent_error == pytest.approx(1 / math.sqrt(f.tail_contacts), rel=0.1)
    edges, density = topology.force_distribution(f, 0.25)
    assert np.sum(density * np.diff(edges)) == pytest.approx(1.0, rel=EXACT)
    # the first bin: P(x < 0.25) / 0.25 of Exp(1) scaled by the sample mean; its sampling
    # error is sqrt(p (1 − p) / m) / 0.25 ≈ 0.012, so 0.04
    expected = (1 - math.exp(-0.25 * np.mean(snap.normal_force))) / 0.25
    assert density[0] == pytest.approx(expected, abs=0.04)


@pytest.fixture(scope="module")
def critical():
    """The two 676-disk critical-state DEM snapshots of tests/data/critical676."""
    assert len(CRITICAL) == 2
    return [topology.read_snapshot(p) for p in CRITICAL]


def test_stress_force_fabric_relation_on_dem_snapshots(critical):
    per_graph, pooled = topology.fabric_summary(critical)
    for snap, f in zip(critical, per_graph, strict=True):
        sigma = np.asarray(snap.meta["stress"])
        sigma = 0.5 * (sigma + sigma.T)
        low, high = np.linalg.eigvalsh(sigma)
        measured = (high - low) / (high + low)
        # the load-bearing contacts' stress is the snapshot's to the rattlers' small forces
        assert f.stress_ratio == pytest.approx(measured, rel=2e-3)
        # (a_c + a_n + a_t)/2 neglects the branch-length anisotropy and the length–force
        # correlation: over 160 critical-state graphs of this scene it is 0.94–1.01 of q/p
        # (mean 0.975), so 8 %
        assert f.stress_ratio_reconstructed == pytest.approx(measured, rel=0.08)
        assert f.fabric_anisotropy > 0.1 and abs(f.fabric_direction) < 0.3  # along x, loaded
        assert 0 < f.sliding_fraction < 0.3
        assert 0.3 < f.strong_contact_fraction < 0.5 < f.strong_stress_share
        assert f.strong_deviator_share > f.strong_stress_share  # Radjai et al. 1998
    # pooled: ratios of sums
    assert pooled.contacts == sum(f.contacts for f in per_graph)
    assert pooled.sliding_fraction == pytest.approx(
        sum(f.sliding_contacts for f in per_graph) / pooled.contacts, rel=EXACT
    )
    z = np.concatenate([np.exp(2j * f.contact_directions) for f in per_graph]).mean()
    assert pooled.fabric_anisotropy == pytest.approx(2 * abs(z), rel=EXACT)
    same = topology.pool_fabric([per_graph[0], per_graph[0]])
    assert same.force_anisotropy_tangential == pytest.approx(
        per_graph[0].force_anisotropy_tangential, rel=EXACT
    )
    with pytest.raises(ValueError, match="stats"):
        topology.pool_fabric([])


def test_analyze_writes_fabric_keys_and_figure(tmp_path, monkeypatch, critical):
    monkeypatch.setattr(cli, "_COMMANDS", {"analyze": "granjax._commands.analyze"})
    out = tmp_path / "out"
    assert (
        cli.main(["analyze", str(DATA / "critical676"), "--out", str(out), "--figures", "0"]) == 0
    )
    result = json.loads((out / "analysis.json").read_text())
    per_graph, pooled = topology.fabric_summary(critical)
    for g, f in zip(result["graphs"], per_graph, strict=True):
        assert FABRIC_KEYS <= set(g)
        for key in FABRIC_KEYS:
            assert g[key] == getattr(f, key)
    assert FABRIC_KEYS <= set(result["pooled"])
    for key in FABRIC_KEYS:
        assert result["pooled"][key] == getattr(pooled, key)
    dist = result["pooled"]["force_distribution"]
    assert sum(dist["density"]) * dist["bin_width"] == pytest.approx(1.0, rel=EXACT)
    assert not (out / "fabric.png").exists()  # figures only with --figures > 0
    # the figure function for a list of snapshot paths: the same pooled record
    record, fig = plotting.fabric_figure(CRITICAL)
    assert record.as_dict() == pooled.as_dict() and len(fig.axes) == 2
