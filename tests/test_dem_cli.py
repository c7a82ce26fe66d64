"""``granjax shear``: its help, a small run, resume, the file contracts (its bad arguments:
tests/test_bad_input.py)."""

import json

import numpy as np
import pytest

from granjax import io, runs
from granjax._commands import shear as shear_cmd
from granjax.dem import HISTORY_COLUMNS, read_history

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # jax-md, all-pairs path


def test_help_documents_the_defaults(capsys):
    with pytest.raises(SystemExit):
        shear_cmd.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for flag in ("--assemblies", "--friction", "--disks", "--increment", "--strain",
                 "--snapshots", "--seed", "--out", "--dt-ratio", "--damping", "--dtype",
                 "--resume", "--quiet"):
        assert flag in text
    for default in ("default: 8", "default: [0.5]", "default: 676", "default: [1e-06]",
                    "default 0.25", "default: 0.1", "0.37 when neither", "default: float64"):
        assert default in text, default


# a rolling part on the second assembly: its snapshots add the per-contact rolling moment
ARGS = ["--assemblies", "2", "--friction", "0.3", "0.6", "--disks", "20", "--increment",
        "1e-4", "--seed", "4", "--rolling-friction", "0", "0.2", "--quiet"]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "full"
    status = shear_cmd.main(ARGS + ["--strain", "0.004", "--snapshots", "0", "0.002", "0.004",
                                    "--out", str(out)])
    assert status == 0
    return out


def test_cli_writes_the_contracted_files(full_run):
    names = sorted(p.name for p in (full_run / "snapshots").iterdir())
    assert names == ["a000_strain0.00000.npz", "a000_strain0.00200.npz",
                     "a000_strain0.00400.npz", "a001_strain0.00000.npz",
                     "a001_strain0.00200.npz", "a001_strain0.00400.npz"]
    with np.load(full_run / "snapshots" / "a001_strain0.00400.npz") as z:
        # the DEM adds the velocities (and, with a rolling part, the rolling moments);
        # format_version is the format's scalar key
        assert set(z.files) == set(io.SNAPSHOT_KEYS) | {"velocities", "format_version",
                                                        "rolling_moment"}
        assert z["rolling_moment"].shape == z["normal_force"].shape
        meta = json.loads(str(z["meta"]))
    with np.load(full_run / "snapshots" / "a000_strain0.00400.npz") as z:
        assert np.all(z["rolling_moment"] == 0)  # mu_r = 0 in the same batch
    assert meta["friction"] == 0.6 and meta["seed"] == 5 and meta["step"] == 40
    assert meta["rolling_friction"] == 0.2
    assert meta["strain"] == pytest.approx(0.004)
    assert meta["pressure_target"] == pytest.approx(2e-4)
    assert np.shape(meta["stress"]) == (2, 2)
    header = (full_run / "history.csv").read_text().splitlines()[0]
    assert header == ",".join(HISTORY_COLUMNS)
    hist = read_history(full_run / "history.csv")
    assert set(hist[:, 0].astype(int)) == {0, 1}
    assert (full_run / "checkpoint.npz").exists()
    compaction = runs.compaction_packings(json.loads((full_run / "compaction.json").read_text()))
    assert all(abs(c["pressure_over_target"] - 1) < 1e-3 for c in compaction)


def test_cli_resume_to_a_larger_strain_is_bit_identical(full_run, tmp_path):
    out = tmp_path / "part"
    assert shear_cmd.main(ARGS + ["--strain", "0.002", "--snapshots", "0", "0.002", "0.004",
                                  "--out", str(out)]) == 2  # 0.004 > --strain: rejected
    assert shear_cmd.main(ARGS + ["--strain", "0.002", "--snapshots", "0", "0.002",
                                  "--out", str(out)]) == 0
    assert shear_cmd.main(["--resume", "--strain", "0.004", "--snapshots", "0", "0.002",
                           "0.004", "--quiet", "--out", str(out)]) == 0
    for name in ("a000_strain0.00400.npz", "a001_strain0.00400.npz", "a001_strain0.00200.npz"):
        with np.load(full_run / "snapshots" / name) as a, np.load(out / "snapshots" / name) as b:
            for key in a.files:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}:{key}")
