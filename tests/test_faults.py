"""Faults a long run meets: SIGKILL at any moment, two runs into one folder (a full disk:
test_checkpoints).

The kill test runs ``granjax shear`` in a child process (forked by :class:`Zygote`, which
has imported granjax once) and SIGKILLs it at least :data:`KILLS` times (real ``SIGKILL``,
never a clean exit), continuing with ``--resume`` after each. The moments are drawn from a
seeded RNG in two ways:

- at the N-th write of one kind, by a hook installed in the child before the command
  runs (:data:`ZYGOTE`'s ``install_hook``, given ``kind:N``): ``snapshot`` and
  ``checkpoint`` kill after the temporary file is written and before it is renamed,
  ``swap`` between the checkpoint's two renames (only ``checkpoint.prev.npz`` then exists),
  ``history`` after half of an append's bytes (a torn last line);
- at a random time within the first 70 % of the measured length of an uninterrupted warm run
  (mid-chunk, or during start-up and the compile cache's loads; a resumed attempt has less
  left to run, and a later moment would mostly let it finish).

The first attempt is killed at its first snapshot, before its first checkpoint, so the
``--resume`` after it starts the run afresh. After every kill each visible file of the
folder is complete (snapshots and history read, a trustworthy checkpoint); whenever an
attempt finishes the run, its snapshots and history are bit-identical to those of one
uninterrupted run and no temporary file is left, and the kills go on in a new folder (a
``--resume`` of a finished run has nothing left to kill) until every kind has killed at
least once. The compile cache is the session's (conftest), warmed by the uninterrupted run.
"""

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granjax import runs

ROOT = Path(__file__).resolve().parents[1]
KILLS = int(os.environ.get("GRANJAX_TEST_KILLS", "20"))
FLAGS = ["--assemblies", "2", "--disks", "40", "--increment", "1e-4", "--strain", "0.006",
         "--snapshots", "0", "0.001", "0.002", "0.003", "0.004", "0.005", "0.006",
         "--quiet", "--devices", "1"]

ZYGOTE = r"""
import json, os, signal, sys, threading, traceback

# The imports every attempt needs, once; no JAX backend is started before a fork (the child
# starts its own), and no thread runs here, so each forked child is a clean process.
import numpy
import jax
from granjax.cli import main
from granjax._commands import shear
from granjax.dem import biaxial, compaction, driver
from jax._src import xla_bridge

assert not xla_bridge._backends and threading.active_count() == 1


def install_hook(kind, n):
    seen = [0]

    def name_of(fd):
        try:
            return os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            return ""

    def hit():
        seen[0] += 1
        return seen[0] == n

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    fsync, write, replace = os.fsync, os.write, os.replace

    def hooked_fsync(fd):
        base = os.path.basename(name_of(fd))
        if ((kind == "snapshot" and base.startswith(".a")) or
                (kind == "checkpoint" and base.startswith(".checkpoint.npz."))) and hit():
            die()
        return fsync(fd)

    def hooked_write(fd, data):
        if kind == "history" and name_of(fd).endswith("history.csv") and hit():
            write(fd, bytes(data)[: max(1, len(data) // 2)])
            die()
        return write(fd, data)

    def hooked_replace(src, dst, *a, **k):
        out = replace(src, dst, *a, **k)
        if kind == "swap" and str(dst).endswith("checkpoint.prev.npz") and hit():
            die()
        return out

    os.fsync, os.write, os.replace = hooked_fsync, hooked_write, hooked_replace


print("ready", flush=True)
for line in sys.stdin:
    request = json.loads(line)
    pid = os.fork()
    if pid == 0:
        err = os.open(request["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(err, 2)
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        kind, _, n = request["fault"].partition(":")
        install_hook(kind, int(n or 0))
        try:
            code = main(request["argv"])
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stderr.flush()
        os._exit(code or 0)
    print(pid, flush=True)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""


class Zygote:
    """A process that imports granjax once and forks one ``granjax shear`` per attempt.

    Each attempt is the CLI's ``main`` in a forked child with the fault hook installed
    (``kind:N``); the child is a separate process, killed with a real SIGKILL, and its exit
    status is read back through the zygote. Forking skips the ~2 s of imports an attempt
    would otherwise pay again, and nothing else: JAX starts in the child (the persistent
    compile cache is the session's).
    """

    def __init__(self):
        env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu",
                   XLA_FLAGS="--xla_force_host_platform_device_count=1")
        self.proc = subprocess.Popen([sys.executable, "-c", ZYGOTE], cwd=ROOT, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "ready"

    def run(self, argv, stderr: Path, fault: str = "", kill_after: float | None = None):
        """(exit status, seconds); the child is SIGKILLed after ``kill_after`` seconds."""
        t0 = time.perf_counter()
        request = {"argv": argv, "stderr": str(stderr), "fault": fault}
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        pid = int(self.proc.stdout.readline())
        ready, _, _ = select.select([self.proc.stdout], [], [], kill_after)
        if not ready:
            os.kill(pid, signal.SIGKILL)
        status = int(self.proc.stdout.readline())
        return status, time.perf_counter() - t0

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


@pytest.fixture
def zygote():
    z = Zygote()
    yield z
    z.close()


def _shear(zygote: Zygote, out: Path, *extra: str, fault: str = "",
           kill_after: float | None = None):
    """Run ``granjax shear`` (with the hook); returns (exit status, seconds)."""
    err = out.parent / f"{out.name}.stderr"
    status, seconds = zygote.run(["shear", "--out", str(out), *FLAGS, *extra], err,
                                 fault=fault, kill_after=kill_after)
    assert status in (0, -signal.SIGKILL), err.read_text()[-3000:]
    return status, seconds


def _contents(folder: Path) -> dict[str, bytes]:
    out = {runs.HISTORY: (folder / runs.HISTORY).read_bytes()}
    for path in runs.snapshot_files(folder):
        with np.load(path) as z:
            out[path.name] = b"".join(k.encode() + z[k].tobytes() for k in sorted(z.files))
    return out


def _finished_like(folder: Path, reference: Path) -> None:
    """A finished run: snapshots and history bit-identical to the uninterrupted run's, no
    temporary file left."""
    assert _contents(folder) == _contents(reference)
    hidden = [p for p in folder.rglob(".*")]
    assert not hidden, hidden


def _all_complete(folder: Path) -> None:
    """Every visible file of the folder reads whole (what a user or ``--resume`` sees)."""
    for path in runs.snapshot_files(folder):
        with np.load(path) as z:
            [z[k] for k in z.files]
    if (folder / runs.HISTORY).exists():
        runs.read_history(folder / runs.HISTORY)
    if any((folder / n).exists() for n in (runs.CHECKPOINT, runs.CHECKPOINT_PREVIOUS)):
        runs.load_latest_checkpoint(folder)


@pytest.mark.slow
def test_sigkill_anywhere_then_resume_is_bit_identical(tmp_path, zygote):
    reference = tmp_path / "reference"
    assert _shear(zygote, reference)[0] == 0  # compiles (into the session's cache)
    # the length of a warm uninterrupted run, over which the "time" kills are drawn (the
    # first run's compile would put most of them after the end of a warm attempt)
    status, seconds = _shear(zygote, tmp_path / "warm")
    assert status == 0
    folders = [tmp_path / "killed_0"]
    out = folders[0]
    rng = np.random.default_rng(17)
    kills = {"snapshot": 0, "checkpoint": 0, "swap": 0, "history": 0, "time": 0}
    attempts = [_shear(zygote, out, fault="snapshot:1")]  # before the first checkpoint
    status = attempts[0][0]
    assert status == -signal.SIGKILL and not (out / runs.CHECKPOINT).exists()
    kills["snapshot"] += 1
    resume = ["--resume"]
    for _ in range(4 * KILLS):
        if sum(kills.values()) >= KILLS and min(kills.values()) > 0:
            break
        kind = rng.choice(["snapshot", "checkpoint", "swap", "history", "time"])
        if kind == "time":
            attempts.append(_shear(zygote, out, *resume,
                                   kill_after=rng.uniform(0.1, 0.7) * seconds))
        else:
            attempts.append(_shear(zygote, out, *resume, fault=f"{kind}:{rng.integers(1, 4)}"))
        killed = attempts[-1][0] == -signal.SIGKILL
        kills[kind] += killed
        _all_complete(out)
        resume = ["--resume"]
        if not killed:  # the run is finished: check it, and go on killing a new one
            _finished_like(out, reference)
            folders.append(tmp_path / f"killed_{len(folders)}")
            out, resume = folders[-1], []
    assert sum(kills.values()) >= KILLS and min(kills.values()) > 0, kills
    assert _shear(zygote, out, *resume)[0] == 0
    _finished_like(out, reference)
    print(f"kills survived: {kills} in {len(attempts)} attempts over {len(folders)} runs, "
          f"{sum(t for _, t in attempts):.1f} s (the uninterrupted run: {seconds:.1f} s)")


LIVE = r"""
import sys, time
from granjax import runs
with runs.hold(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""


def test_a_live_run_holds_its_folder_and_a_dead_one_does_not(tmp_path):
    from granjax._commands import shear as command

    folder = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    live = subprocess.Popen([sys.executable, "-c", LIVE, str(folder)], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert live.stdout.readline().strip() == "held"
        with pytest.raises(runs.RunLockedError, match=f"pid {live.pid} on host"):
            runs.RunLock(folder).acquire()
        argv = ["--out", str(folder), "--assemblies", "1", "--disks", "40", "--quiet"]
        assert command.main(argv) == 1  # refused before anything is compiled
        assert sorted(p.name for p in folder.iterdir()) == [runs.LOCK]
    finally:
        live.send_signal(signal.SIGKILL)
        live.wait()
    (folder / ".checkpoint.npz.ab12cd.npz").write_bytes(b"partial")
    with runs.hold(folder) as lock:  # the dead holder's lock file blocks nothing
        assert f'"pid": {os.getpid()}' in lock.path.read_text()
        with runs.hold(folder):  # nested in one process: shared
            pass
    assert not (folder / ".checkpoint.npz.ab12cd.npz").exists()
