"""``granjax analyze``: the analysis.json contract, figures, and defective inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import test_topology_support as sup

from granjax import cli, io, topology

GRAPH_KEYS = {
    "source",
    "particles",
    "load_bearing",
    "rattler_fraction",
    "contacts",
    "voids",
    "wrapping_faces",
    "mean_coordination",
    "mean_valence",
    "coordination_histogram",
    "valence_histogram",
    "journal",
}
GRAPH_KEYS |= {  # the fabric and force statistics (their values: test_topology_fabric.py)
    *("fabric_anisotropy", "fabric_direction", "force_anisotropy_normal", "branch_anisotropy"),
    *("force_anisotropy_tangential", "stress_ratio", "stress_ratio_reconstructed"),
    *("mean_normal_force", "strong_contact_fraction", "strong_stress_share", "sliding_fraction"),
    *("strong_deviator_share", "force_tail_exponent", "force_tail_exponent_error"),
}
JOURNAL_KEYS = {"entries", "pseudo", "forced", "forced_walks", "reading", "terminus", "entropy"}
POOLED_KEYS = (GRAPH_KEYS - {"source", "journal"}) | {
    *("journal_histogram", "journal_entropy", "force_distribution"),
}


@pytest.fixture
def main(monkeypatch):
    """cli.main with only the analyze subcommand registered (the others live elsewhere)."""
    monkeypatch.setattr(cli, "_COMMANDS", {"analyze": "granjax._commands.analyze"})
    return cli.main


def _write(folder, name, mapping):
    return io.write_snapshot(folder / name, **{**mapping, "meta": {"test": name}})


def _ring():
    n = 8
    box = np.diag([float(n), 5.0])
    pos = np.stack([np.arange(n) + 0.5, np.full(n, 2.5)], 1)
    contacts, shifts = sup.pair_contacts(box, pos, 1.1)
    return sup.snapshot_dict(box, pos, np.full(n, 0.5), contacts, shifts)


def test_analyze_writes_the_contract(tmp_path, main, capsys):
    data = tmp_path / "snaps"
    for k in range(3):
        _write(data, f"p{k}.npz", sup.random_packing(40, k))
    _write(data / "sub", "ring.npz", _ring())  # folders are searched recursively
    out = tmp_path / "out"
    rc = main(["analyze", str(data), "--out", str(out), "--seeds", "2", "--figures", "2"])
    assert rc == 0
    result = json.loads((out / "analysis.json").read_text())
    assert list(result) == ["format_version", "graphs", "pooled"]
    assert result["format_version"] == 1
    assert len(result["graphs"]) == 4
    for g in result["graphs"]:
        assert set(g) == GRAPH_KEYS
        assert set(g["journal"]) == JOURNAL_KEYS
    assert set(result["pooled"]) == POOLED_KEYS | {"seed_study"}
    for png in ("graph_000.png", "graph_001.png", "histograms.png", "fabric.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "graph_002.png").exists()

    # every number is what the public API gives for that snapshot
    stats = []
    for g in result["graphs"]:
        snap = topology.read_snapshot(g["source"])
        graph = topology.load_bearing_graph(snap)
        faces = topology.faces(graph)
        s = topology.graph_statistics(graph, faces)
        stats.append(s)
        assert g["load_bearing"] == graph.num_nodes and g["contacts"] == graph.num_edges
        assert g["voids"] == faces.voids and g["wrapping_faces"] == faces.wrapping_faces
        assert g["rattler_fraction"] == pytest.approx(graph.rattler_fraction, rel=1e-15)
        assert sum(g["coordination_histogram"].values()) == pytest.approx(1.0, rel=1e-12)
        assert {int(k) for k in g["coordination_histogram"]} == set(graph.coordination.tolist())
        if faces.cellular:
            j = topology.journal(faces)
            assert g["journal"]["entries"] == j.entries.tolist()
            assert g["journal"]["pseudo"] == j.pseudo.tolist()
            assert g["journal"]["forced"] == j.forced.tolist() and any(j.forced)
            assert g["journal"]["reading"] == "torus"
            nbar = g["mean_coordination"]
            assert g["mean_valence"] == pytest.approx(2 * nbar / (nbar - 2), rel=1e-12)
        else:  # the ring: reported, no journal, no voids
            assert g["wrapping_faces"] == 2 and g["voids"] == 0
            assert g["journal"]["entries"] == [] and g["journal"]["entropy"] is None
            assert g["mean_valence"] is None and g["valence_histogram"] == {}
    pooled = result["pooled"]
    m = sum(s.contacts for s in stats)
    assert pooled["mean_coordination"] == pytest.approx(2 * m / sum(s.load_bearing for s in stats))
    cellular = [s for s in stats if s.wrapping_faces == 0]
    m_cell = sum(s.contacts for s in cellular)
    assert pooled["voids"] == sum(s.voids for s in cellular)
    assert pooled["mean_valence"] == pytest.approx(2 * m_cell / pooled["voids"], rel=1e-12)
    assert sum(pooled["journal_histogram"].values()) == pytest.approx(1.0, rel=1e-12)
    assert all(
        1 <= int(k.split(",")[1]) < int(k.split(",")[0]) for k in pooled["journal_histogram"]
    )
    study = pooled["seed_study"]
    assert len(study["seeds"]) == len(study["entropy"]) == len(study["failed"]) == 3
    assert str(out / "analysis.json") in capsys.readouterr().out
    # the file is json.dumps(...) of its content, byte for byte (compact, default separators)
    text = (out / "analysis.json").read_text()
    assert text == json.dumps(result) + "\n"


@pytest.mark.parametrize(
    "pairs",
    [np.zeros((0, 2), np.int64), np.array([[3, 0]]), np.array([[-5, 7], [100, -3], [0, 0]])],
)
def test_analyze_json_lists_as_json_dumps_writes_them(pairs):
    from granjax._commands import analyze

    assert analyze._pairs_json(pairs) == json.dumps(pairs.tolist()).encode()
    for flags in (pairs[:, 0] > 0, np.ones(1, bool), np.zeros(0, bool)):
        assert analyze._bools_json(flags) == json.dumps(flags.tolist()).encode()


def test_plot_particle_graph_tiling(tmp_path):
    from granjax import plotting

    snap = topology.read_snapshot(sup.random_packing(30, 2))
    fig = plotting.plot_particle_graph(snap, path=tmp_path / "g.png", tiles=2)
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    assert hi - lo == pytest.approx(2 * snap.box[0, 0], rel=0.1)
    with pytest.raises(ValueError, match="tiles"):
        plotting.plot_particle_graph(snap, tiles=0)


def test_analyze_reports_a_failed_journal(tmp_path, main, monkeypatch, capsys):
    data = tmp_path / "snaps"
    _write(data, "a.npz", sup.random_packing(30, 0))
    _write(data, "b.npz", sup.random_packing(30, 1))
    real_journal = topology.journal
    calls = []

    def flaky(faces, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise topology.JournalError("journal: a full lap of 5 pseudo-faces (test)")
        return real_journal(faces, *args, **kwargs)

    monkeypatch.setattr(topology, "journal", flaky)
    out = tmp_path / "out"
    assert main(["analyze", str(data), "--out", str(out), "--figures", "0"]) == 0
    assert "warning" in capsys.readouterr().err
    result = json.loads((out / "analysis.json").read_text())
    assert result["graphs"][0]["journal"] == {
        "entries": [],
        "pseudo": [],
        "forced": [],
        "forced_walks": [],
        "reading": "torus",
        "terminus": None,
        "entropy": None,
    }
    assert result["graphs"][1]["journal"]["entries"]
    # --figures 0 writes analysis.json alone
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json"]


def test_core_modules_import_neither_matplotlib_nor_jax(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    # nor does `granjax analyze --figures 0`, from its start to its end, in this process or
    # in its forked workers (--jobs 2, every input size parallel): the same bytes as --jobs 1
    snaps = sorted(str(p) for p in (Path(__file__).parent / "data" / "critical676").glob("*.npz"))
    args = ["analyze", *snaps, "--figures", "0", "--seeds", "2"]
    code = (
        "import sys, granjax.topology, granjax.io, granjax._commands.analyze as a, granjax.cli; "
        "a.MIN_PARALLEL = 1; "
        f"assert granjax.cli.main({args!r} + ['--out', {str(tmp_path / 'one')!r}, '--jobs', '1'])"
        " == 0; "
        f"assert granjax.cli.main({args!r} + ['--out', {str(tmp_path / 'two')!r}, '--jobs', '2'])"
        " == 0; "
        "assert a._workers(2, 2) == 2; "
        "bad = [m for m in ('matplotlib', 'jax') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL)
    one = (tmp_path / "one" / "analysis.json").read_bytes()
    assert one == (tmp_path / "two" / "analysis.json").read_bytes()
    assert len(json.loads(one)["graphs"]) == len(snaps) == 2


def test_plot_journal(tmp_path):
    from granjax import plotting

    snap, graph, faces = sup.analysed(sup.random_packing(40, 3))
    j = topology.journal(faces)
    fig = plotting.plot_journal(faces, j, path=tmp_path / "j.png")
    assert (tmp_path / "j.png").read_bytes()[:4] == b"\x89PNG"
    assert len(fig.axes[0].collections[0].get_paths()) == j.num_real


def test_analyze_journal_reading_flag(tmp_path, main):
    data = tmp_path / "snaps"
    _write(data, "p.npz", sup.random_packing(40, 5))
    snap = topology.read_snapshot(data / "p.npz")
    faces = topology.faces(topology.load_bearing_graph(snap))
    for reading in ("torus", "lifted"):
        out = tmp_path / reading
        args = ["analyze", str(data), "--out", str(out), "--journal", reading, "--figures", "0"]
        assert main(args) == 0
        g = json.loads((out / "analysis.json").read_text())["graphs"][0]["journal"]
        j = topology.journal(faces, reading=reading)
        assert g["reading"] == reading and g["entries"] == j.entries.tolist()
        assert g["forced"] == j.forced.tolist() and len(g["forced"]) == len(g["entries"])
        # the JSON alone decodes: (l, ΔM), the flags and the forced entries' records
        if reading == "torus":
            m = topology.decode_torus_journal(
                g["entries"], g["pseudo"], g["forced"], g["forced_walks"], g["terminus"]
            )
            assert m.closed and m.num_edges == faces.num_edges
        else:
            assert not any(g["forced"]) and g["forced_walks"] == []
    with pytest.raises(SystemExit):
        main(["analyze", str(data), "--out", str(tmp_path / "x"), "--journal", "plane"])
