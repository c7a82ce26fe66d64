"""One run over several processes: ``jax.distributed`` with JAX's own CPU collectives.

Every process runs the same program on the same inputs (the same command line, the same
seeds); the batch of assemblies is sharded over the devices of all of them (each process
contributes its first ``devices`` local devices, :func:`granjax.dem.engine.default_devices`),
and after each chunk the state is gathered to every process for the host loop. Process 0
alone writes the run folder (:func:`is_writer`) and holds its lock
(:class:`granjax.runs.RunLock`); the others write nothing. A resumed run reads its checkpoint
on process 0, which sends it to the others (:func:`from_writer`), so the folder need not be
shared between hosts.

On CPU the collectives are gloo's (``jax_cpu_collectives_implementation``); on GPUs JAX's
default (NCCL).

Where the three settings come from, first match: the arguments (``granjax shear
--coordinator --num-processes --process-id``), then JAX's ``JAX_COORDINATOR_ADDRESS`` and
this module's ``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID``, then SLURM's ``SLURM_NTASKS`` /
``SLURM_PROCID`` (with the coordinator left to JAX's SLURM detection: the first node of the
job step).
"""

from __future__ import annotations

import io as _io
import os
import pickle
from typing import NamedTuple

#: The CPU collectives implementation used between processes.
CPU_COLLECTIVES = "gloo"


class Cluster(NamedTuple):
    """Where a process stands: ``coordinator`` ("HOST:PORT", or None for JAX's own cluster
    detection), ``num_processes`` (>= 1) and ``process_id`` (0 .. num_processes - 1)."""

    coordinator: str | None
    num_processes: int
    process_id: int


def _env_int(*names: str) -> int | None:
    for name in names:
        value = os.environ.get(name)
        if value not in (None, ""):
            try:
                return int(value)
            except ValueError:
                raise ValueError(f"{name} = {value!r} is not an integer") from None
    return None


def resolve(coordinator: str | None = None, num_processes: int | None = None,
            process_id: int | None = None) -> Cluster:
    """The :class:`Cluster` of the arguments, with the environment's values as defaults
    (see the module docstring); a single process (``Cluster(None, 1, 0)``) when nothing
    names more than one.

    Raises:
      ValueError: ``num_processes`` < 1, ``process_id`` outside 0 .. num_processes - 1, a
        coordinator that is not HOST:PORT with a port in 1 .. 65535, or several processes
        without a coordinator outside SLURM.
    """
    slurm = "SLURM_NTASKS" in os.environ and "SLURM_PROCID" in os.environ
    if num_processes is None:
        num_processes = _env_int("JAX_NUM_PROCESSES", "SLURM_NTASKS")
    if process_id is None:
        process_id = _env_int("JAX_PROCESS_ID", "SLURM_PROCID")
    if coordinator is None:
        coordinator = os.environ.get("JAX_COORDINATOR_ADDRESS") or None
    num_processes = 1 if num_processes is None else int(num_processes)
    if num_processes < 1:
        raise ValueError(f"--num-processes = {num_processes} must be >= 1")
    if num_processes == 1:
        return Cluster(None, 1, 0)
    if process_id is None:
        raise ValueError(f"--process-id is needed with --num-processes = {num_processes} "
                         f"(allowed: 0 .. {num_processes - 1})")
    process_id = int(process_id)
    if not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id = {process_id} is out of range (allowed: 0 .. "
                         f"{num_processes - 1})")
    if coordinator is None and not slurm:
        raise ValueError("--coordinator HOST:PORT is needed with --num-processes = "
                         f"{num_processes} (the address of process 0, the same for all)")
    if coordinator is not None:
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ValueError(f"--coordinator = {coordinator!r} is not HOST:PORT (a port in "
                             "1 .. 65535)")
    return Cluster(coordinator, num_processes, process_id)


def initialize(cluster: Cluster) -> None:
    """Start ``jax.distributed`` for ``cluster`` (nothing for a single process); must run
    before any JAX computation. CPU collectives are :data:`CPU_COLLECTIVES`."""
    if cluster.num_processes == 1:
        return
    import jax

    jax.config.update("jax_cpu_collectives_implementation", CPU_COLLECTIVES)
    jax.distributed.initialize(coordinator_address=cluster.coordinator,
                               num_processes=cluster.num_processes,
                               process_id=cluster.process_id)


def process_count() -> int:
    """The number of processes of the run (1 when JAX is not imported)."""
    import sys

    if "jax" not in sys.modules:
        return 1
    import jax

    return jax.process_count()


def is_writer() -> bool:
    """Whether this process writes the run folder (process 0; always true alone)."""
    if process_count() == 1:
        return True
    import jax

    return jax.process_index() == 0


def from_writer(make):
    """The value of ``make()`` computed on process 0 and sent to every process (pickled; the
    call itself alone otherwise). An exception raised by ``make`` on process 0 is raised on
    every process."""
    if process_count() == 1:
        return make()
    import numpy as np
    from jax.experimental import multihost_utils

    if is_writer():
        try:
            payload = ("ok", make())
        except Exception as e:  # sent to the others, raised everywhere
            payload = ("error", e)
        data = np.frombuffer(pickle.dumps(payload), np.uint8)
    else:
        data = np.zeros(0, np.uint8)
    # the length as 8 bytes: uint8 is uint8 with or without jax_enable_x64
    size = np.frombuffer(np.asarray(data.size, "<u8").tobytes(), np.uint8)
    size = np.asarray(multihost_utils.broadcast_one_to_all(size), np.uint8)
    buf = np.zeros(int(np.frombuffer(size.tobytes(), "<u8")[0]), np.uint8)
    if is_writer():
        buf[:] = data
    buf = np.asarray(multihost_utils.broadcast_one_to_all(buf))
    kind, value = pickle.load(_io.BytesIO(buf.tobytes()))
    if kind == "error":
        raise value
    return value


def barrier(name: str) -> None:
    """Wait until every process reaches the barrier ``name`` (nothing alone)."""
    if process_count() == 1:
        return
    from jax.experimental import multihost_utils

    multihost_utils.sync_global_devices(name)


def finish(name: str) -> bool:
    """End the run's collaboration: every process waits at the barrier ``name``, then
    ``jax.distributed`` is shut down (nothing alone). Afterwards each process computes on its
    own devices only (no collectives, no :func:`from_writer`): e.g. process 0 alone analyses
    what the run wrote while the others exit. Returns :func:`is_writer` (as it was)."""
    writes = is_writer()
    if process_count() > 1:
        import jax

        barrier(name)
        jax.distributed.shutdown()
    return writes
