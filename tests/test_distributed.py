"""One run over two processes (``jax.distributed`` on localhost, gloo CPU collectives): the
batch sharded over both, process 0 alone writing, the outputs those of one process, and the
run resumed with another number of processes.

A checkpoint written by this (one-device) process is continued through the CLI by two
processes of one CPU device each (``--coordinator --num-processes --process-id``) and, at the
same time, by one process with two CPU devices; both continuations are then resumed here, on
one device. Two devices in two processes run the same compiled program, with the same
summation order, as two devices in one process, so every comparison is bit for bit.

The same processes then run the DEM stages of ``granjax reproduce``'s chain (a plan of one
tiny run, compacted here) and end their collaboration as ``reproduce`` does before its
analysis (:func:`granjax.reproduce._chain.end_processes`)."""

import dataclasses
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granjax import distributed, runs
from granjax.dem import Scene, compact, shear
from granjax.reproduce._chain import plan, stage_compaction, start
from granjax.scales import Scale

ROOT = Path(__file__).resolve().parents[1]
# the scene of test_checkpoints (its compiled engines are shared within the session)
SCENE = Scene(n_small=28, n_large=12, increment=1e-4, strain=0.01, snapshot_strains=(0.01,))
STRAINS = (0.01, 0.02, 0.03)  # the base run, the CLI continuations, the resumes here
# the chain's plan: one run of 2 assemblies of SCENE's 40 disks (its engines), 100 steps
TINY = {"name": "tiny", "assemblies": 2, "increment": 1e-4, "strain": 0.01,
        "snapshots": (0.0, 0.01), "friction_sweep": (), "limit_increments": ()}
RECORD = {"scale": "tiny", "main_run": None, "disks": 40}
# `granjax shear ARGS` (the CLI, which starts jax.distributed), then the chain's DEM stages
# into ./chain (process 0's folder; process 1 has none) and the end of the collaboration
PROCESS = f"""
import json, sys
from pathlib import Path
from granjax import cli
status = cli.main(sys.argv[1:])
if status:
    sys.exit(status)
import jax, numpy as np
from granjax.reproduce._chain import end_processes, plan, simulate, start
from granjax.scales import Scale
p = plan(Scale(**{TINY!r}), disks=40)
start(p, "chain", {RECORD!r}, resume=True)
simulate(p, Path("chain"), progress=False, log=lambda *a: None,
         devices=len(jax.local_devices()))
writer = end_processes()
if writer:  # process 0 computes alone afterwards (as reproduce's analysis does)
    assert float(jax.jit(lambda x: 2 * x)(np.float64(1.5))) == 3.0
print(json.dumps({{"writer": writer}}))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(cwd: Path, devices: int, *flags: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    for name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID",
                 "SLURM_NTASKS", "SLURM_PROCID"):
        env.pop(name, None)
    argv = [sys.executable, "-c", PROCESS, "shear", "--resume", "--out", "run",
            "--strain", str(STRAINS[1]), "--snapshots", str(STRAINS[1]), "--quiet",
            "--devices", str(devices), *flags]
    return subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _files(folder: Path) -> dict[str, bytes]:
    """Snapshots and history of a run folder, as bytes (the snapshots' arrays, not the zip
    container, whose time stamps differ)."""
    out = {runs.HISTORY: (folder / runs.HISTORY).read_bytes()}
    for path in runs.snapshot_files(folder):
        with np.load(path) as z:
            out[path.name] = b"".join(z[k].tobytes() + str(z[k].dtype).encode()
                                      for k in sorted(z.files))
    return out


@pytest.fixture(scope="module")
def continued(tmp_path_factory):
    """Two folders continued from one checkpoint: by two processes, by one."""
    tmp = tmp_path_factory.mktemp("distributed")
    base = tmp / "base"
    shear(SCENE, compact(SCENE, [3, 4], progress=False), out=base, progress=False)
    chain = tmp / "chain"
    tiny = plan(Scale(**TINY), disks=40)
    start(tiny, chain, RECORD, resume=False)
    stage_compaction(tiny, chain, progress=False, log=lambda *a: None)
    (tmp / "p0").mkdir()
    (tmp / "p1").mkdir()  # process 1's working folder: its "run", "chain" must never appear
    (tmp / "one").mkdir()
    for where in ("p0", "one"):
        shutil.copytree(base, tmp / where / "run")
        shutil.copytree(chain, tmp / where / "chain")
    coordinator = ("--coordinator", f"127.0.0.1:{_free_port()}", "--num-processes", "2")
    procs = [_cli(tmp / "p0", 1, *coordinator, "--process-id", "0"),
             _cli(tmp / "p1", 1, *coordinator, "--process-id", "1"),
             _cli(tmp / "one", 2)]
    try:
        logs = [p.communicate(timeout=600)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for p, log, writer in zip(procs, logs, (True, False, True), strict=True):
        assert p.returncode == 0, log[-3000:]
        assert json.loads(log.strip().splitlines()[-1]) == {"writer": writer}, log[-3000:]
    return tmp


@pytest.mark.slow
def test_two_processes_write_what_one_writes(continued):
    two, one = continued / "p0" / "run", continued / "one" / "run"
    assert not (continued / "p1" / "run").exists()  # process 1 wrote nothing
    assert _read_json(two / runs.RUN_RECORD)["processes"] == 2
    assert _read_json(one / runs.RUN_RECORD)["processes"] == 1
    a, b = _files(two), _files(one)
    assert a.keys() == b.keys()
    assert runs.snapshot_name(1, STRAINS[1]) in a
    for name in a:
        assert a[name] == b[name], name
    assert runs.read_history(two / runs.HISTORY)[-1, 1] == pytest.approx(STRAINS[1])


@pytest.mark.slow
def test_a_two_process_run_resumes_in_one(continued):
    two, one = continued / "p0" / "run", continued / "one" / "run"
    scene = dataclasses.replace(SCENE, strain=STRAINS[2], snapshot_strains=(STRAINS[2],))
    for folder in (two, one):
        shear(scene, None, out=folder, resume=True, progress=False)
    a, b = _files(two), _files(one)
    assert runs.snapshot_name(0, STRAINS[2]) in a
    assert a == b


@pytest.mark.slow
def test_the_reproduce_chain_over_two_processes_writes_what_one_writes(continued):
    two, one = (continued / w / "chain" / "runs" / "main" for w in ("p0", "one"))
    assert not (continued / "p1" / "chain").exists()  # process 1 wrote nothing
    assert (two / runs.MERGED).exists()  # the merge stage ran, on process 0
    a, b = _files(two), _files(one)
    assert runs.snapshot_name(1, 0.01) in a
    assert a == b


def test_cluster_settings_are_checked(monkeypatch):
    for name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID",
                 "SLURM_NTASKS", "SLURM_PROCID"):
        monkeypatch.delenv(name, raising=False)
    assert distributed.resolve() == distributed.Cluster(None, 1, 0)
    assert distributed.resolve("h:1", 2, 1) == distributed.Cluster("h:1", 2, 1)
    for args, match in [((None, 2, 0), "--coordinator"), (("h:1", 2, 2), "--process-id"),
                        (("h:1", 0, 0), "--num-processes"), (("h", 2, 0), "HOST:PORT"),
                        (("h:1", 2, None), "--process-id")]:
        with pytest.raises(ValueError, match=match):
            distributed.resolve(*args)
    monkeypatch.setenv("SLURM_NTASKS", "4")
    monkeypatch.setenv("SLURM_PROCID", "3")
    assert distributed.resolve() == distributed.Cluster(None, 4, 3)


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text())
