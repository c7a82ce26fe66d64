"""The data layer: every file granjax reads or writes on the host, in one place (numpy only).

- atomic writes (:mod:`granjax.io._files`): a temporary file beside the target, then a rename;
  JSON records with ``format_version`` at their top (:func:`atomic_write_json`);
- the snapshot format (:mod:`granjax.io._snapshot`): :data:`SNAPSHOT_FIELDS`, the declared
  key/shape/dtype/unit table, :func:`write_snapshot` and the readers of its parts;
- extended XYZ exports (:mod:`granjax.io._extxyz`);
- the run folder (:mod:`granjax.io._runs`, public as :mod:`granjax.runs`): history.csv,
  snapshot names, checkpoints, run records, locks, merging;
- the schemas of the JSON records and run.toml and their validation
  (:mod:`granjax.io._validate`, ``granjax validate``).

The LAMMPS formats (data files, dumps, ``dump local``; :func:`granjax.lammps.from_lammps`
turns dumps into snapshots) are :mod:`granjax.lammps`'s; the validated reading of a snapshot
into a :class:`granjax.topology.Snapshot` is :func:`granjax.topology.read_snapshot`'s.
"""

from granjax.io._extxyz import format_extxyz as format_extxyz
from granjax.io._extxyz import read_extxyz as read_extxyz
from granjax.io._extxyz import write_extxyz as write_extxyz
from granjax.io._files import JSON_FORMAT_VERSION as JSON_FORMAT_VERSION
from granjax.io._files import atomic_savez as atomic_savez
from granjax.io._files import atomic_write_bytes as atomic_write_bytes
from granjax.io._files import atomic_write_json as atomic_write_json
from granjax.io._files import atomic_write_text as atomic_write_text
from granjax.io._snapshot import SNAPSHOT_FIELDS as SNAPSHOT_FIELDS
from granjax.io._snapshot import SNAPSHOT_FORMAT_VERSION as SNAPSHOT_FORMAT_VERSION
from granjax.io._snapshot import SNAPSHOT_KEYS as SNAPSHOT_KEYS
from granjax.io._snapshot import SnapshotField as SnapshotField
from granjax.io._snapshot import particle_types as particle_types
from granjax.io._snapshot import snapshot_forces as snapshot_forces
from granjax.io._snapshot import snapshot_format_version as snapshot_format_version
from granjax.io._snapshot import snapshot_meta as snapshot_meta
from granjax.io._snapshot import write_snapshot as write_snapshot

__all__ = [
    "JSON_FORMAT_VERSION",
    "SNAPSHOT_FIELDS",
    "SNAPSHOT_FORMAT_VERSION",
    "SNAPSHOT_KEYS",
    "SnapshotField",
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "format_extxyz",
    "particle_types",
    "read_extxyz",
    "snapshot_forces",
    "snapshot_format_version",
    "snapshot_meta",
    "write_extxyz",
    "write_snapshot",
]
