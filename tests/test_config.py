"""Configuration files: the TOML writer round-trips, --config with flags overriding it, and a
run folder's run.toml repeating the run bit for bit."""

from __future__ import annotations

import argparse
import math
import tomllib

import numpy as np
import pytest

from granjax import config
from granjax._commands import reproduce as reproduce_cmd
from granjax._commands import shear as shear_cmd


def _parser(module):
    parser = argparse.ArgumentParser(prog=f"granjax {module.__name__.rsplit('.', 1)[-1]}")
    module.add_arguments(parser)
    return parser


def test_toml_writer_round_trips_through_tomllib():
    fields = {
        "name": 'a "quoted" \\ path\twith\nnewline, é, \x7f and \x01',
        "flag": True,
        "off": False,
        "count": -3,
        "big": 2**62,
        "small": 1e-300,
        "tiny": 5e-324,
        "third": 1 / 3,
        "neg-zero": -0.0,
        "up": math.inf,
        "down": -math.inf,
        "list": [0.1, 0.2, 1e-6],
        "words": ["x", "y"],
        "empty": [],
        "none_is_left_out": None,
    }
    text = config.to_toml(fields, header="two\nlines")
    back = tomllib.loads(text)
    assert set(back) == set(fields) - {"none_is_left_out"}
    for key, value in back.items():
        assert value == fields[key] and type(value) is type(fields[key]), key
    assert math.copysign(1.0, back["neg-zero"]) == -1.0
    assert math.isnan(tomllib.loads(config.to_toml({"x": math.nan}))["x"])
    with pytest.raises(ValueError, match="key"):
        config.to_toml({"a b": 1})
    with pytest.raises(ValueError, match="expected a string"):
        config.to_toml({"a": {"nested": 1}})


def test_flags_override_the_file_before_or_after_it(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('assemblies = 3\nfriction = [0.1, 0.2]\nseed = 7\ndtype = "float32"\n'
                    "dt-ratio = 0.05\nincrement = 1\n")
    parser = _parser(shear_cmd)
    args = parser.parse_args(["--seed", "0", "--config", str(path), "--out", "x",
                              "--friction", "0.9"])
    assert args.seed == 0  # given before --config, equal to the default: still the flag's
    assert args.friction == [0.9] and args.assemblies == 3 and args.dtype == "float32"
    assert args.dt_ratio == 0.05 and args.increment == [1.0] and type(args.increment[0]) is float
    assert args.disks == 676  # not in the file: the default
    assert _parser(shear_cmd).parse_args(["--out", "x"]).assemblies == 8  # nothing left over


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("asemblies = 3\n", "unknown key 'asemblies'; allowed: .*assemblies"),
        ("out = 'elsewhere'\n", "unknown key 'out'"),  # where a run goes is no configuration
        ("assemblies = 2.5\n", "assemblies = 2.5, expected an integer"),
        ("friction = '0.5'\n", "friction = '0.5', expected a number"),
        ("friction = []\n", "expected a non-empty list"),
        ("dtype = 'float16'\n", "expected one of float64, float32"),
        ("increment = true\n", "expected a number"),
        ("[scene]\nfriction = 1\n", "unknown key 'scene'"),
        ("assemblies = \n", "not valid TOML"),
    ],
)
def test_a_defective_file_stops_the_parse_naming_file_and_key(tmp_path, capsys, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SystemExit) as exc:
        _parser(shear_cmd).parse_args(["--config", str(path), "--out", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert str(path) in err
    assert __import__("re").search(match, err), err


def test_a_single_value_of_a_list_flag_reads_as_one_item(tmp_path):
    """``increment = 1e-6`` (a run.toml written when --increment took one value) still
    reads, as the list [1e-6] of today's per-assembly flag."""
    path = tmp_path / "old.toml"
    path.write_text("increment = 1e-06\ndamping = 0.37\nfriction = 0.5\n")
    args = _parser(shear_cmd).parse_args(["--config", str(path), "--out", "x"])
    assert args.increment == [1e-6] and args.damping == [0.37] and args.friction == [0.5]


def test_reproduce_configuration_round_trips(tmp_path):
    parser = _parser(reproduce_cmd)
    args = parser.parse_args(["--scale", "paper", "--chunk", "16", "--rate", "2.5e6",
                              "--out", str(tmp_path / "r"), "--quiet"])
    written = config.write_run_config(args, tmp_path, "reproduce")
    fields = tomllib.loads(written.read_text())
    assert fields == {"scale": "paper", "chunk": 16, "rate": 2.5e6, "sections": "results"}
    again = _parser(reproduce_cmd).parse_args(["--config", str(written)])
    assert config.configuration(again, parser) == config.configuration(args, parser)
    assert again.out is None and again.quiet is False  # not part of a configuration


# the shapes of tests/test_dem_cli.py's runs (2 assemblies of 20 disks, float64): compiled once
ARGS = ["--assemblies", "2", "--friction", "0.3", "0.6", "--disks", "20", "--increment",
        "1e-4", "--seed", "4", "--quiet", "--strain", "0.002", "--snapshots", "0", "0.002"]


def test_run_toml_repeats_the_run_bit_for_bit(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    assert shear_cmd.main(ARGS + ["--out", str(first)]) == 0
    recorded = tomllib.loads((first / config.RUN_CONFIG).read_text())
    assert recorded["friction"] == [0.3, 0.6] and recorded["disks"] == 20
    assert "out" not in recorded and "quiet" not in recorded
    assert shear_cmd.main(["--config", str(first / config.RUN_CONFIG), "--quiet",
                           "--out", str(second)]) == 0
    assert (second / config.RUN_CONFIG).read_text() == (first / config.RUN_CONFIG).read_text()
    names = sorted(p.name for p in (first / "snapshots").iterdir())
    assert names == sorted(p.name for p in (second / "snapshots").iterdir()) and len(names) == 4
    for name in names:
        a, b = (first / "snapshots" / name).read_bytes(), (second / "snapshots" / name).read_bytes()
        assert a == b, name
    with np.load(first / "snapshots" / names[-1]) as z:
        assert z["contacts"].shape[0] > 0  # a real packing, not two empty files
    # a resumed run updates the strain it ran to, and keeps the rest
    assert shear_cmd.main(["--resume", "--strain", "0.003", "--quiet", "--out", str(first)]) == 0
    resumed = tomllib.loads((first / config.RUN_CONFIG).read_text())
    assert resumed == {**recorded, "strain": 0.003}
