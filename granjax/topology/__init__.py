"""Contact-network topology on host arrays (numpy): the paper's Section 2 machinery.

Snapshot -> load-bearing graph -> faces on the torus -> valence / coordination statistics,
and the (l, ΔM) journal of the spiral construction with its decoder, on the particle graph
and on its dual, the void graph. Every result is a frozen dataclass of numpy arrays::

    from granjax import topology

    snap = topology.read_snapshot("run/s000.npz")        # ValueError on any defect
    graph = topology.load_bearing_graph(snap)             # rattlers, islands, n per particle
    faces = topology.faces(graph)                         # voids, valence l, wrapping faces
    stats = topology.graph_statistics(graph, faces)       # histograms; pool_statistics(...)
    j = topology.journal(faces)                           # torus: every face once, (l, ΔM)
    m = topology.decode_torus_journal(j.entries, j.pseudo, j.forced, j.forced_walks)
    jl = topology.journal(faces, reading="lifted")        # a patch on the lifted plane
    patch = topology.decode_journal(jl.entries, jl.pseudo)  # encode_patch(patch) == jl
    h = topology.journal_statistics(j).entropy            # H_l, paper Eq. (Hl)
    jd = topology.dual_journal(faces)                     # (n, ΔM), paper Table 1
    d = topology.deficit_angles(snap, graph)              # 2π − Σθ per particle

No JAX and no matplotlib here (figures: :mod:`granjax.plotting`; CLI: ``granjax analyze``).
Small periodic test scenes (lattices, random packings): :mod:`granjax.topology.testing`.
"""

from granjax.topology._deficit import Deficits as Deficits
from granjax.topology._deficit import deficit_angles as deficit_angles
from granjax.topology._fabric import SLIDING_TOL as SLIDING_TOL
from granjax.topology._fabric import FabricStatistics as FabricStatistics
from granjax.topology._fabric import fabric_statistics as fabric_statistics
from granjax.topology._fabric import fabric_summary as fabric_summary
from granjax.topology._fabric import force_distribution as force_distribution
from granjax.topology._fabric import pool_fabric as pool_fabric
from granjax.topology._faces import Faces as Faces
from granjax.topology._faces import dual_faces as dual_faces
from granjax.topology._faces import faces as faces
from granjax.topology._graph import ContactGraph as ContactGraph
from granjax.topology._graph import load_bearing_graph as load_bearing_graph
from granjax.topology._graph import with_near_pairs as with_near_pairs
from granjax.topology._journal import BEHIND as BEHIND
from granjax.topology._journal import FACE_ORDER as FACE_ORDER
from granjax.topology._journal import FORCED as FORCED
from granjax.topology._journal import LAST_NEW as LAST_NEW
from granjax.topology._journal import NOT_REAL as NOT_REAL
from granjax.topology._journal import PARALLEL as PARALLEL
from granjax.topology._journal import PERIMETER_ORDER as PERIMETER_ORDER
from granjax.topology._journal import REAL as REAL
from granjax.topology._journal import RUN_END as RUN_END
from granjax.topology._journal import TERMINI as TERMINI
from granjax.topology._journal import Journal as Journal
from granjax.topology._journal import JournalError as JournalError
from granjax.topology._journal import Patch as Patch
from granjax.topology._journal import decode_journal as decode_journal
from granjax.topology._journal import default_seed as default_seed
from granjax.topology._journal import encode_patch as encode_patch
from granjax.topology._journal import lifted_journal as lifted_journal
from granjax.topology._journal import patch_faces as patch_faces
from granjax.topology._journal import random_seeds as random_seeds
from granjax.topology._snapshot import REQUIRED_KEYS as REQUIRED_KEYS
from granjax.topology._snapshot import Snapshot as Snapshot
from granjax.topology._snapshot import read_snapshot as read_snapshot
from granjax.topology._statistics import GraphStatistics as GraphStatistics
from granjax.topology._statistics import JournalStatistics as JournalStatistics
from granjax.topology._statistics import SeedStudy as SeedStudy
from granjax.topology._statistics import dual_journal as dual_journal
from granjax.topology._statistics import graph_statistics as graph_statistics
from granjax.topology._statistics import journal_statistics as journal_statistics
from granjax.topology._statistics import pool_statistics as pool_statistics
from granjax.topology._statistics import seed_study as seed_study
from granjax.topology._torus import READINGS as READINGS
from granjax.topology._torus import TorusMap as TorusMap
from granjax.topology._torus import decode_torus_journal as decode_torus_journal
from granjax.topology._torus import decoder_numbering as decoder_numbering
from granjax.topology._torus import journal as journal
from granjax.topology._torus import torus_journal as torus_journal
from granjax.topology._torus import torus_map_faces as torus_map_faces
