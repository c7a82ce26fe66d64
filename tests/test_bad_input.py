"""Every bad input a user can give, in one table, each answered before any compile.

A command-line row runs ``granjax.cli.main(ARGV)`` in this process and must exit with a
non-zero status (2), print a message naming the argument or the file and what is allowed,
compile nothing (no ``/jax/core/compile/*`` event of :mod:`jax.monitoring`), reach no
simulation, analysis or export (those entry points raise here), and leave every folder as it
was (``--out`` absent). A ``granjax shear`` / ``reproduce`` / ``sensitivity`` row is also
answered before JAX is imported (one subprocess runs them all). An API row calls the public
function and must raise ValueError with that message, compiling nothing. The API's own unit
cases stay beside their modules (tests/test_dem_sizes.py, test_entropy_models.py,
test_topology_graph.py, ...); here are the rows they lack.

The documentation's bad-input page (docs/reference/bad-input.md) holds a table rendered from
:data:`TABLE` (``python tests/test_bad_input.py`` prints it; a test keeps the two equal).

Placeholders in an ARGV: OUT (a folder that does not exist), MISSING (nor does this),
EMPTY (an empty folder), OTHER (a folder of something else), FILE (a plain file), USED
(a folder that holds a reproduction), GOOD.npz (a valid snapshot; TWIN.npz another of the
same file name), and the defective snapshots, dumps and configuration files the table
names.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TABLE_PAGE = ROOT / "docs" / "reference" / "bad-input.md"
TABLE_BEGIN = "<!-- bad-input table: rendered from tests/test_bad_input.py -->"
TABLE_END = "<!-- end of the bad-input table -->"


@dataclasses.dataclass(frozen=True)
class Bad:
    """One bad input: ``what`` is wrong, ``argv`` (a command line after ``granjax``) or
    ``call`` (an API call, with its text in ``argv``), and the ``message`` the user reads
    (a regular expression searched in stderr / the error)."""

    what: str
    argv: str
    message: str
    call: Callable | None = None


def _lammps_dump(folder: Path, name: str, edit: Callable[[str], str]) -> Path:
    path = folder / name
    path.write_text(edit((ROOT / "tests" / "data" / "lammps" / "atoms.dump").read_text()))
    return path


def _read_dump(folder: Path, name: str, edit):
    from granjax import lammps

    return lammps.read_dump(_lammps_dump(folder, name, edit))


def _from_lammps(folder: Path, name: str, edit):
    from granjax import lammps

    return lammps.from_lammps(_lammps_dump(folder, name, edit),
                              ROOT / "tests" / "data" / "lammps" / "pairs.dump")


def _nan_x(text: str) -> str:
    lines = text.splitlines()
    k = lines.index("ITEM: ATOMS id radius x y fx fy") + 1
    fields = lines[k].split()
    fields[2] = "nan"
    lines[k] = " ".join(fields)
    return "\n".join(lines) + "\n"


def _maxent(*args):
    from granjax import entropy

    return entropy.maxent_particles(*args)


_SHEAR = "shear --out OUT"
TABLE: tuple[Bad, ...] = (
    # granjax shear: the scene
    Bad("fewer than 2 disks", f"{_SHEAR} --disks 1", "--disks: 1 must be >= 2"),
    Bad("a negative size", f"{_SHEAR} --diameters 1.0 -1.5",
        "--diameters: .* finite diameters > 0"),
    Bad("a zero size", f"{_SHEAR} --diameters 1.0 0", "--diameters: .* finite diameters > 0"),
    Bad("fractions not summing to one", f"{_SHEAR} --diameters 1.0 1.5 --fractions 0.5 0.4",
        "--fractions: .* summing to 1"),
    Bad("μ < 0", f"{_SHEAR} --friction 0.5 -0.1", "--friction: .* must all be >= 0"),
    Bad("increment 0", f"{_SHEAR} --increment 0", "--increment: 0.0 must be > 0"),
    Bad("increment < 0", f"{_SHEAR} --increment=-1e-6", "--increment: -1e-06 must be > 0"),
    Bad("increment above the final strain", f"{_SHEAR} --increment 0.3 --strain 0.25",
        "--increment: 0.3 is larger than --strain"),
    Bad("final strain out of range", f"{_SHEAR} --strain 0.95", r"--strain: .* in \(0, 0.9\)"),
    Bad("a snapshot beyond the final strain", f"{_SHEAR} --snapshots 0.1 0.3 --strain 0.25",
        r"--snapshots: strain 0.3 is outside \[0, --strain = 0.25\]"),
    Bad("snapshots unsorted", f"{_SHEAR} --snapshots 0.2 0.1",
        "--snapshots: .* must be strictly increasing"),
    Bad("no assembly", f"{_SHEAR} --assemblies 0", "--assemblies: 0 must be >= 1"),
    Bad("an unstable time step", f"{_SHEAR} --dt-ratio 0.9", "--dt-ratio: .* stability limit"),
    Bad("negative damping", f"{_SHEAR} --damping=-1", "--damping: -1.0 must be >= 0"),
    Bad("a negative seed", f"{_SHEAR} --seed -1", "--seed: -1 must be >= 0"),
    Bad("indentation out of range", f"{_SHEAR} --indentation 0.1",
        r"--indentation: .* in \(0, 0.05\)"),
    Bad("cycles without an amplitude", f"{_SHEAR} --cycles 2",
        "--cycles: --cycles and --amplitude go together"),
    Bad("a final strain with cycles", f"{_SHEAR} --cycles 2 --amplitude 0.01 --strain 0.1",
        "--strain: is not used with --cycles"),
    Bad("constant volume in a biaxial run", f"{_SHEAR} --constant-volume",
        "--constant-volume: applies to --protocol simple-shear"),
    Bad("a target pressure of 0", f"{_SHEAR} --pressure 2e-4 0", "--pressure: 0.0 must be > 0"),
    Bad("a law that does not exist", f"{_SHEAR} --law hooke",
        "argument --law: invalid choice: 'hooke'"),
    Bad("the Hertz law without a modulus", f"{_SHEAR} --law hertz",
        "--modulus: None must be > 0"),
    Bad("a negative modulus", f"{_SHEAR} --law hertz --modulus -5",
        "--modulus: -5.0 must be > 0"),
    Bad("a modulus for the linear law", f"{_SHEAR} --modulus 200",
        "--modulus: applies to --law hertz"),
    Bad("Poisson's ratio 0.5", f"{_SHEAR} --law hertz --modulus 200 --poisson-ratio 0.5",
        r"--poisson-ratio: 0.5 must be in \(-1, 0.5\)"),
    Bad("a restitution above 1", f"{_SHEAR} --restitution 0.8 1.2",
        r"--restitution: 1.2 must be in \(0, 1\]"),
    Bad("Mindlin's law without Hertz's", f"{_SHEAR} --tangential-law mindlin",
        "--tangential-law: mindlin needs --law hertz"),
    Bad("a tangential law that does not exist", f"{_SHEAR} --tangential-law cattaneo",
        "argument --tangential-law: invalid choice: 'cattaneo'"),
    Bad("a negative rolling friction", f"{_SHEAR} --rolling-friction 0.1 -0.2",
        "--rolling-friction: -0.2 must be >= 0"),
    Bad("a restitution of 0", f"{_SHEAR} --restitution 0", r"--restitution: 0.0 must be in"),
    Bad("restitution and damping together", f"{_SHEAR} --restitution 0.8 --damping 0.3",
        "--restitution: and --damping exclude each other"),
    Bad("--initial files for another batch", f"{_SHEAR} --assemblies 2 --initial FILE",
        "--initial: 1 files for --assemblies 2"),
    Bad("--out a plain file", "shear --out FILE", "--out: FILE is a file, not a folder"),
    Bad("--resume into a folder that does not exist", "shear --resume --out MISSING",
        "--resume: no checkpoint in MISSING"),
    Bad("--resume into a folder of something else", "shear --resume --out OTHER",
        "--resume: no checkpoint in OTHER"),
    Bad("NaN friction", f"{_SHEAR} --friction nan", "--friction: .*nan.* not a finite number"),
    Bad("NaN increment", f"{_SHEAR} --increment nan", "--increment: .*nan.* not a finite"),
    Bad("NaN strain", f"{_SHEAR} --strain nan", "--strain: nan is not a finite number"),
    Bad("NaN snapshot strain", f"{_SHEAR} --snapshots 0 nan", "--snapshots: .* not a finite"),
    Bad("infinite time step", f"{_SHEAR} --dt-ratio inf", "--dt-ratio: inf is not a finite"),
    Bad("NaN damping", f"{_SHEAR} --damping nan", "--damping: nan is not a finite number"),
    Bad("NaN in a configuration file", f"{_SHEAR} --config NAN.toml",
        "--increment: nan is not a finite number"),
    Bad("a defective configuration file", f"{_SHEAR} --config TYPO.toml",
        "TYPO.toml: unknown key 'asemblies'"),
    Bad("several processes without a coordinator", f"{_SHEAR} --num-processes 2 --process-id 0",
        "--coordinator: HOST:PORT is needed"),
    Bad("a process id out of range",
        f"{_SHEAR} --num-processes 2 --process-id 2 --coordinator 127.0.0.1:1",
        r"--process-id: 2 is out of range \(allowed: 0 .. 1\)"),
    Bad("a coordinator without a port",
        f"{_SHEAR} --num-processes 2 --process-id 1 --coordinator host0",
        "--coordinator: 'host0' is not HOST:PORT"),
    # granjax reproduce
    Bad("--resume with nothing to resume", "reproduce --resume --out EMPTY",
        "--resume: EMPTY holds no reproduction"),
    Bad("--out holding a reproduction", "reproduce --out USED",
        "--out: USED already holds a reproduction"),
    Bad("--main-run that does not exist", "reproduce --out OUT --main-run MISSING",
        "--main-run: MISSING is not a folder"),
    Bad("--main-run of something else", "reproduce --out OUT --main-run OTHER",
        "--main-run: OTHER has no history.csv"),
    Bad("an unknown scale", "reproduce --out OUT --scale huge",
        "argument --scale: invalid choice: 'huge'"),
    Bad("--chunk 0", "reproduce --out OUT --chunk 0", "--chunk: 0 must be >= 1"),
    Bad("--chunk below a run's batch", "reproduce --out OUT --chunk 1",
        r"--chunk: scale.limit_assemblies = 4 must be <= chunk \(1\)"),
    Bad("NaN rate", "reproduce --out OUT --rate nan", "--rate: nan is not a finite number"),
    Bad("no process", "reproduce --out OUT --num-processes 0",
        "--num-processes: 0 must be >= 1"),
    # granjax analyze
    Bad("a snapshot folder that does not exist", "analyze MISSING --out OUT",
        "MISSING: no such file or folder"),
    Bad("a folder without snapshots", "analyze EMPTY --out OUT", "no .npz snapshot found in EMPTY"),
    Bad("a folder of something else", "analyze OTHER --out OUT", "no .npz snapshot found in OTHER"),
    Bad("a file that is no .npz", "analyze GOOD.npz BROKEN.npz --out OUT",
        "BROKEN.npz: cannot read as .npz"),
    Bad("a snapshot without a key", "analyze GOOD.npz NOKEY.npz --out OUT",
        "NOKEY.npz: missing key 'shifts'"),
    Bad("a negative normal force", "analyze GOOD.npz NEGFORCE.npz --out OUT",
        "NEGFORCE.npz: normal_force: negative value"),
    Bad("a contact index out of range", "analyze GOOD.npz BADINDEX.npz --out OUT",
        r"BADINDEX.npz: contacts: index 99 out of range \[0, 9\)"),
    Bad("NaN in a snapshot", "analyze GOOD.npz NAN.npz --out OUT",
        r"NAN.npz: positions: non-finite value at index \[0, 0\]"),
    Bad("NaN force threshold", "analyze GOOD.npz --out OUT --force-tol nan",
        "--force-tol nan: expected a finite value >= 0"),
    Bad("a negative force threshold", "analyze GOOD.npz --out OUT --force-tol -1",
        "--force-tol -1.0: expected a finite value >= 0"),
    Bad("negative journal seeds", "analyze GOOD.npz --out OUT --seeds -1",
        "--seeds -1: expected >= 0"),
    Bad("negative worker count", "analyze GOOD.npz --out OUT --jobs -1",
        "--jobs -1: expected >= 0, 0 for one per core"),
    # granjax sensitivity
    Bad("an unknown parameter", "sensitivity --out OUT --wrt mu",
        "--wrt: 'mu' is not a parameter"),
    Bad("an unknown output", "sensitivity --out OUT --wrt friction --output stress",
        "--output: output 'stress' is not an output"),
    Bad("a piecewise-constant output", "sensitivity --out OUT --wrt friction --output "
        "contacts_per_disk", "--output: output 'contacts_per_disk' is refused: piecewise "
        "constant"),
    Bad("no steps", "sensitivity --out OUT --wrt friction --steps 0",
        "--steps: 0 must be >= 1"),
    Bad("a finite-difference step of 0", "sensitivity --out OUT --wrt friction --step 0",
        "--step: 0.0 must be > 0"),
    Bad("kn at the critical state", "sensitivity --out OUT --critical-state --wrt kn",
        "--wrt: 'kn' is not varied at the critical state"),
    Bad("a window without --critical-state", "sensitivity --out OUT --wrt kn --window 0 1",
        "--window: applies to --critical-state"),
    Bad("a relative step of 1 at the critical state",
        "sensitivity --out OUT --critical-state --wrt friction --step 1",
        r"--step: step = \[1.0\] must be in \(0, 1\)"),
    Bad("a scene flag out of range", "sensitivity --out OUT --wrt kn --disks 1",
        "granjax sensitivity: error: --disks: 1 must be >= 2"),
    # granjax export
    Bad("export of a folder that does not exist", "export MISSING --format lammps --out OUT",
        "MISSING: no such file or folder"),
    Bad("export of a folder of something else", "export OTHER --format extxyz --out OUT",
        "no .npz snapshot found in OTHER"),
    Bad("export of a file that is no .npz", "export GOOD.npz BROKEN.npz --format lammps --out OUT",
        "BROKEN.npz: cannot read as .npz"),
    Bad("two snapshots of one name", "export GOOD.npz TWIN.npz --format lammps --out OUT",
        "two snapshots named 'good'"),
    Bad("export of NaN", "export GOOD.npz NAN.npz --format extxyz --out OUT",
        "NAN.npz: positions: non-finite value"),
    Bad("an unknown format", "export GOOD.npz --format vtk --out OUT",
        "argument --format: invalid choice: 'vtk'"),
    # granjax models
    Bad("n̄ = 2", "models --mean-coordination 2",
        r"--mean-coordination: 2.0 must lie in \(2.333, 6\)"),
    Bad("n̄ below Model I's range", "models --mean-coordination 2.2",
        r"--mean-coordination: 2.2 must lie in \(2.333, 6\)"),
    Bad("n̄ above Model I's range", "models --mean-coordination 6.5 --n-max 8",
        r"--mean-coordination: 6.5 must lie in \(2.333, 6\)"),
    Bad("NaN n̄", "models --mean-coordination nan", "--mean-coordination: nan is not a finite"),
    Bad("fewer fractions than sizes", "models --diameters 1 2 --fractions 1",
        r"--fractions: \[1.0\] must be one number >= 0 per diameter \(2\)"),
    Bad("model fractions not summing to one", "models --fractions 0.5 0.4",
        r"--fractions: .* must sum to 1 \(within 1e-3\)"),
    Bad("a negative model size", "models --diameters 1.0 -1.5",
        "--diameters: .* must all be > 0"),
    Bad("μ < 0 for Model II", "models --friction -0.1", "--friction: -0.1 must be >= 0"),
    # the public API (the rows its modules' own tests lack)
    Bad("a LAMMPS dump without its timestep", "granjax.lammps.read_dump(NOSTEP.dump)",
        "NOSTEP.dump: 'ITEM: TIMESTEP' without a timestep number",
        lambda d: _read_dump(d, "NOSTEP.dump", lambda t: t.replace("59000", "abc", 1))),
    Bad("a LAMMPS dump with bad box bounds", "granjax.lammps.read_dump(BOUNDS.dump)",
        "BOUNDS.dump: timestep 59000: the box bounds are not numbers",
        lambda d: _read_dump(d, "BOUNDS.dump",
                             lambda t: t.replace("1.3083890169899544e+00 8.489", "x 8.489", 1))),
    Bad("NaN in a LAMMPS dump", "granjax.lammps.from_lammps(NANX.dump, PAIRS.dump)",
        "NANX.dump: timestep 59000: a non-finite value in column x",
        lambda d: _from_lammps(d, "NANX.dump", _nan_x)),
    Bad("NaN n̄ for Model I", "granjax.entropy.maxent_particles(nan)",
        "mean_coordination must be finite", lambda d: _maxent(float("nan"))),
)

# --- the folders a row's placeholders name ------------------------------------------------


def _snapshot(**edits):
    from test_topology_support import lattice

    d = {k: (v.copy() if isinstance(v, np.ndarray) else v)
         for k, v in lattice("square", 3, 3).items()}
    for key, edit in edits.items():
        if edit is None:
            d.pop(key)
        else:
            edit(d)
    return d


def _places(tmp: Path) -> dict[str, Path]:
    """The placeholders' files and folders, made under ``tmp`` (OUT and MISSING are not)."""
    from granjax import io

    p = {"OUT": tmp / "out", "MISSING": tmp / "missing", "EMPTY": tmp / "empty",
         "OTHER": tmp / "other", "FILE": tmp / "file.txt", "USED": tmp / "used"}
    p["EMPTY"].mkdir()
    p["OTHER"].mkdir()
    (p["OTHER"] / "notes.txt").write_text("not a run\n")
    p["FILE"].write_text("a file\n")
    p["USED"].mkdir()
    (p["USED"] / "plan.json").write_text("{}")
    p["GOOD.npz"] = io.write_snapshot(tmp / "good.npz", **_snapshot())
    p["TWIN.npz"] = io.write_snapshot(tmp / "twin" / "good.npz", **_snapshot())
    p["BROKEN.npz"] = tmp / "broken.npz"
    p["BROKEN.npz"].write_bytes(b"not a zip file")
    for name, edits in {
        "NOKEY.npz": {"shifts": None},
        "NEGFORCE.npz": {"f": lambda d: d["normal_force"].__setitem__(0, -1.0)},
        "BADINDEX.npz": {"i": lambda d: d["contacts"].__setitem__((0, 1), 99)},
        "NAN.npz": {"x": lambda d: d["positions"].__setitem__((0, 0), np.nan)},
    }.items():
        p[name] = tmp / name.lower()
        np.savez(p[name], **_snapshot(**edits))  # not io.write_snapshot: it checks
    p["NAN.toml"] = tmp / "nan.toml"
    p["NAN.toml"].write_text("increment = nan\n")
    p["TYPO.toml"] = tmp / "typo.toml"
    p["TYPO.toml"].write_text("asemblies = 3\n")
    return p


def _placeholders(places: dict[str, Path]) -> re.Pattern:
    names = sorted(places, key=len, reverse=True)
    return re.compile("|".join(re.escape(n) for n in names) or r"(?!)")  # (?!): no match


def _argv(row: Bad, places: dict[str, Path]) -> list[str]:
    """The row's command line with the placeholders' paths."""
    pattern = _placeholders(places)
    return [pattern.sub(lambda m: str(places[m.group(0)]), word) for word in row.argv.split()]


def _message(row: Bad, places: dict[str, Path]) -> str:
    """The row's message (a regular expression) with the placeholders' paths."""
    return _placeholders(places).sub(lambda m: re.escape(str(places[m.group(0)])), row.message)


def _tree(root: Path) -> dict[str, str]:
    """Every file and folder under ``root``: path -> digest of its bytes (folders: "")."""
    out = {}
    for path in sorted(root.rglob("*")):
        out[str(path.relative_to(root))] = (
            hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "")
    return out


@pytest.fixture
def compiles():
    """The /jax/core/compile/* events (tracing, lowering, backend compiles) while in use."""
    import jax

    events: list[str] = []

    def listen(event, duration, **kwargs):
        if event.startswith("/jax/core/compile/"):
            events.append(event)

    jax.monitoring.register_event_duration_secs_listener(listen)
    yield events
    jax.monitoring.unregister_event_duration_listener(listen)


def _tripwire(name):
    def reached(*args, **kwargs):
        raise AssertionError(f"a bad input reached {name}")

    return reached


@pytest.fixture
def guarded(monkeypatch, tmp_path):
    """No simulation, analysis or export can start; no cluster settings from outside; the
    working folder is a fresh one."""
    import granjax.dem
    import granjax.reproduce
    from granjax import io, lammps, topology

    for module, name in [(granjax.dem, "compact"), (granjax.dem, "shear"),
                         (granjax.dem, "pressure_for_indentation"),
                         (granjax.reproduce, "reproduce"), (topology, "load_bearing_graph"),
                         (lammps, "write_snapshot_dumps"), (io, "write_extxyz")]:
        monkeypatch.setattr(module, name, _tripwire(f"{module.__name__}.{name}"))
    for name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID",
                 "SLURM_NTASKS", "SLURM_PROCID"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)


CLI = [row for row in TABLE if row.call is None]
API = [row for row in TABLE if row.call is not None]


@pytest.mark.parametrize("row", CLI, ids=[row.what for row in CLI])
def test_a_bad_command_line_is_refused_before_any_compile(row, tmp_path, guarded, compiles,
                                                          capsys):
    from granjax import cli

    places = _places(tmp_path)
    before = _tree(tmp_path)
    try:
        status = cli.main(_argv(row, places))
    except SystemExit as e:  # argparse and --config errors
        status = e.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert re.search(_message(row, places), err), err
    assert compiles == []
    assert _tree(tmp_path) == before  # nothing written, --out absent
    assert not places["OUT"].exists()


@pytest.mark.parametrize("row", API, ids=[row.what for row in API])
def test_a_bad_api_input_is_refused_before_any_compile(row, tmp_path, compiles):
    names = {n: tmp_path / n for n in re.findall(r"[A-Z]+\.dump", row.argv)}
    with pytest.raises(ValueError, match=_message(row, names)):
        row.call(tmp_path)
    assert compiles == []


def test_shear_and_reproduce_refuse_before_jax_starts(tmp_path):
    """The shear, reproduce and sensitivity rows in one fresh interpreter: each exits 2 with
    its message, and JAX is never imported."""
    rows = [row for row in CLI if row.argv.split()[0] in ("shear", "reproduce", "sensitivity")
            and "--config" not in row.argv  # argparse ends the interpreter for these
            and not row.message.startswith("argument ")]
    places = _places(tmp_path)
    code = (
        "import json, sys\n"
        "from granjax import cli\n"
        f"print(json.dumps([cli.main(a) for a in {[_argv(r, places) for r in rows]!r}]"
        " + ['jax' in sys.modules]))\n"
    )
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    *statuses, jax_loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert statuses == [2] * len(rows)
    assert not jax_loaded
    lines = [line for line in proc.stderr.splitlines() if line.startswith("granjax ")]
    assert len(lines) == len(rows), proc.stderr
    for line, row in zip(lines, rows, strict=True):
        assert re.search(_message(row, places), line), (row.what, line)


# --- docs/reference/bad-input.md ---------------------------------------------------------


def _plain(message: str) -> str:
    """A row's message as the user reads it (the regular expression's escapes and ``.*``
    shown as ``…``)."""
    return re.sub(r"\\(.)", r"\1", message.replace(".*", "…"))


def readme_table() -> str:
    """The Markdown table of :data:`TABLE` that the bad-input page holds between its markers."""
    lines = [TABLE_BEGIN, "", "| bad input | command or call | message (excerpt) |",
             "|---|---|---|"]
    for row in TABLE:
        call = row.argv if row.call is not None else f"granjax {row.argv}"
        lines.append(f"| {row.what} | `{call}` | `{_plain(row.message)}` |")
    return "\n".join([*lines, "", TABLE_END])


def test_the_docs_table_is_this_table():
    text = TABLE_PAGE.read_text()
    begin, end = text.index(TABLE_BEGIN), text.index(TABLE_END) + len(TABLE_END)
    assert text[begin:end] == readme_table(), "run: python tests/test_bad_input.py"


if __name__ == "__main__":  # print the bad-input page's table
    os.chdir(ROOT)
    print(readme_table())
