"""The (l, ΔM) journal of the paper's spiral construction (Section 2, Fig. 2): the record, the
seeds, and the *lifted* reading with its decoder (the torus reading is in ``_torus.py``).

Terminology (paper Section 2): the *patch* is the set of faces added so far; its *perimeter*
runs counter-clockwise (patch on the left); the *terminus* is the perimeter node from which
the next face is tried. In the lifted reading the patch lives on the periodic graph lifted to
the plane: a lifted node is (particle, cell offset), generated as needed, so a journal can run
for as many faces as asked (one cell's worth, L faces, by default), and faces of the cell are
entered once per lifted copy reached.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from granjax.topology._faces import Faces

REAL = 0
"""``Journal.reason`` of a real face."""
BEHIND = 1
"""Pseudo-face: condition 1 failed (an edge of the candidate lies behind the terminus)."""
FACE_ORDER = 2
"""Pseudo-face: condition 2 failed (the candidate's nodes, clockwise from the terminus, are not
existing nodes followed by new nodes; Fig. 2b)."""
PERIMETER_ORDER = 3
"""Pseudo-face: condition 3 failed (the perimeter nodes, counter-clockwise from the terminus,
are not nodes of the candidate followed by other nodes; Fig. 2c)."""
NOT_REAL = 4
"""Pseudo-face: the candidate is not a face that can be added (it wraps the torus, is the
outer face of a finite patch, or is already in the patch)."""

PARALLEL = 5
"""Pseudo-face: conditions 1-3 hold on the nodes, but the candidate's existing nodes are more
than the k + 1 nodes of its shared run: on graphs with parallel edges (the void graph) a
two-sided face would be stranded between two parallel edges; also when the candidate's walk
visits a node twice (a cut vertex)."""

FORCED = 6
"""A real face added by the closing rule of the torus reading (after a full lap of
pseudo-faces the face at the terminus is added whatever conditions 1-3 say)."""

RUN_END = "run-end"
"""Terminus rule: after a face shares the perimeter run t .. t+k, the next terminus is t+k, the
far end of the run (a pseudo-face, sharing t -> t+1, likewise ends at t+1)."""
LAST_NEW = "last-new"
"""Terminus rule: the last new node (the node just before t+k on the new perimeter), or t itself
when ΔM = 1."""
#: The terminus rules (``terminus=`` of the journal functions): :data:`RUN_END`, :data:`LAST_NEW`.
TERMINI = (RUN_END, LAST_NEW)

_CELL = 1 << 20  # cell offsets (ox, oy) are coded as ox * _CELL + oy; |oy| stays far below this


class JournalError(RuntimeError):
    """The spiral construction made no progress in a full lap of pseudo-faces."""


@dataclass(frozen=True)
class Journal:
    """One journal {s_i} = {(l_i, ΔM_i)} (paper Section 2, Fig. 2a).

    Entry 0 is the seed face, (l, l). Every further entry is a real face (l, ΔM), added with ΔM
    new edges (ΔM - 1 new nodes for a face of the spiral, ΔM = 1 .. l - 1), or a pseudo-face
    (2, 1) that moves the terminus one perimeter edge forward; ``pseudo`` tells them apart
    (the paper: "a list must be maintained"), ``reason`` says which condition made it a
    pseudo-face. In the torus reading ``forced`` flags the real faces added by the closing
    rule; for them (l, ΔM) do not say how the face meets the patch, and ``forced_walks``
    holds that (see :func:`~granjax.topology.decode_torus_journal`).

    Attributes:
      entries: (K, 2) int, (l, ΔM) per entry in order; pseudo-faces are (2, 1).
      pseudo: (K,) bool.
      reason: (K,) int8, ``REAL`` (0), ``FORCED`` (6), or the first failed condition
        ``BEHIND`` (1), ``FACE_ORDER`` (2), ``PERIMETER_ORDER`` (3), ``NOT_REAL`` (4) or
        ``PARALLEL`` (5).
      faces: (K,) int, the face of the map added by each real entry, -1 for pseudo-faces.
      cells: (K, 2) int, the cell of the lifted copy of that face (0 for pseudo-faces and in
        the torus reading).
      seed_face: index of the seed face in the map.
      seed_vertex: the seed vertex (a node of the map), the first terminus.
      perimeter: perimeter length (edges) when the journal ended (0 for a complete torus
        journal).
      reading: ``"lifted"`` or ``"torus"``.
      terminus: the terminus rule, ``"run-end"`` or ``"last-new"``.
      forced: (K,) bool, entries added by the closing rule (all False in the lifted reading).
      forced_walks: one (l, 2) int array per forced entry, in journal order: per corner of the
        face, starting at the terminus edge's far node and going counter-clockwise around
        the face, (decoder id of its node or -1 for a new node, decoder id of the existing
        half-edge that is the twin of the corner's outgoing edge or -1 for a new edge); ids
        count nodes and edges in the order the decoder creates them.
      starts: (K,) int, per real entry the half-edge of the map that begins the face's walk
        (the far side of the perimeter edge in front of the terminus), -1 for pseudo-faces;
        None in the lifted reading.
      termini: (K,) int, the terminus (a node of the map) after each entry, -1 after the
        last; entry 0's is the seed vertex. None in the lifted reading.
    """

    entries: np.ndarray
    pseudo: np.ndarray
    reason: np.ndarray
    faces: np.ndarray
    cells: np.ndarray
    seed_face: int
    seed_vertex: int
    perimeter: int
    reading: str = "lifted"
    terminus: str = LAST_NEW
    forced: np.ndarray | None = None
    forced_walks: tuple = ()
    starts: np.ndarray | None = None
    termini: np.ndarray | None = None

    def __post_init__(self):
        if self.forced is None:
            object.__setattr__(self, "forced", np.zeros(self.pseudo.shape[0], dtype=bool))

    @property
    def num_real(self) -> int:
        """Real faces, seed and forced entries included (the journal length L of the paper)."""
        return int((~self.pseudo).sum())

    @property
    def num_edges(self) -> int:
        """M of the patch: Σ ΔM over real faces, seed included (paper Eq. MDeltaN)."""
        return int(self.entries[~self.pseudo, 1].sum())

    @property
    def num_nodes(self) -> int:
        """1 + Σ (ΔM - 1) over real faces, seed included (Eq. MDeltaN): N of a lifted patch;
        N + 1 for a complete torus journal (the Euler term of the torus, N - M + L = 0)."""
        return int(1 + (self.entries[~self.pseudo, 1] - 1).sum())


def default_seed(faces: Faces) -> tuple[int, int]:
    """The default seed: (face, vertex).

    The real face whose centroid is nearest the cell centre (minimum-image distance), among
    the faces whose walk visits no node twice where there are any, and its vertex first
    counter-clockwise from the +x direction seen from that centroid (the vertex with the
    smallest polar angle in [0, 2π)).

    Raises:
      ValueError: if the map has no real face.
    """
    return _default_seed(faces, _distinct_nodes(faces))


def _default_seed(faces: Faces, distinct: np.ndarray) -> tuple[int, int]:
    """:func:`default_seed` given ``distinct`` (:func:`_distinct_nodes`)."""
    real = _seed_faces(faces, distinct)
    if real.size == 0:
        raise ValueError("default_seed: the map has no real (non-wrapping) face")
    box = faces.box
    d = faces.centroid[real] - box @ np.array([0.5, 0.5])
    frac = d @ np.linalg.inv(box).T
    frac -= np.round(frac)
    f = int(real[np.argmin(np.linalg.norm(frac @ box.T, axis=1))])
    return f, _first_ccw_vertex(faces, f)


def _distinct_nodes(faces: Faces) -> np.ndarray:
    """(L,) int, the distinct nodes on each face's walk (its valence unless the walk visits a
    node twice)."""
    size = max(faces.num_nodes, 1)
    keys = np.sort(faces.face.astype(np.int64) * size + faces.origin)
    keys = keys[np.concatenate([keys[:1] >= 0, keys[1:] != keys[:-1]])]  # unique (sorted)
    return np.bincount(keys // size, minlength=faces.num_faces)


def _seed_faces(faces: Faces, distinct: np.ndarray | None = None) -> np.ndarray:
    """Indices of the real faces a seed is drawn from: those whose walk visits no node twice
    (a seed (l, l) has l distinct nodes), or all real faces if none is."""
    real = faces.real.copy()
    if distinct is None:
        distinct = _distinct_nodes(faces)
    simple = real & (distinct == faces.valence)
    return np.flatnonzero(simple if simple.any() else real)


def _first_ccw_vertex(faces: Faces, f: int) -> int:
    walk = faces.face_walk(f)
    vertex = faces.node_positions[faces.origin[walk]] + faces.offset[walk] @ faces.box.T
    rel = vertex - faces.centroid[f]
    angle = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * np.pi)
    return int(faces.origin[walk[int(np.argmin(angle))]])


def random_seeds(faces: Faces, count: int, rng_seed: int = 0) -> list[tuple[int, int]]:
    """``count`` further seeds (face, vertex) from a fixed random generator.

    Faces are drawn uniformly among the real faces whose walk visits no node twice (all real
    faces if none is; without replacement while there are enough of them), and a vertex
    uniformly among each face's vertices, from
    ``numpy.random.default_rng(rng_seed)``, so the same call gives the same seeds.
    """
    if count < 0:
        raise ValueError(f"count: {count}, expected >= 0")
    rng = np.random.default_rng(rng_seed)
    real = _seed_faces(faces)
    if real.size == 0:
        raise ValueError("random_seeds: the map has no real (non-wrapping) face")
    chosen = rng.choice(real, size=count, replace=count > real.size)
    seeds = []
    for f in chosen.tolist():
        walk = faces.face_walk(f)
        seeds.append((f, int(faces.origin[walk[rng.integers(walk.size)]])))
    return seeds


def lifted_journal(
    faces: Faces,
    seed: tuple[int, int] | None = None,
    num_faces: int | None = None,
    terminus: str = LAST_NEW,
) -> Journal:
    """The spiral construction of paper Section 2 on the periodic map lifted to the plane.

    From the seed face (entry (l, l)) and the seed vertex (the first terminus t), repeatedly:
    the candidate is the face outside the perimeter edge in front of t (t -> t+1), which also
    holds the edge just clockwise of t+1 -> t around t. It is added, as (l, ΔM), when the
    paper's three conditions hold, checked as stated:

    1. no edge of the candidate that is already in the patch lies behind t: its existing edges
       are exactly the run of perimeter edges in front of t, t -> t+1 -> ... -> t+k;
    2. its nodes, from t clockwise around it (t, t+1, ...), are existing (perimeter) nodes
       followed by new nodes;
    3. the perimeter nodes, from t counter-clockwise, are nodes of the candidate followed by
       nodes not in it.

    Then ΔM = l - k new edges and ΔM - 1 new nodes replace the run t..t+k on the perimeter.
    Otherwise the entry is a pseudo-face (2, 1) and t moves one perimeter edge forward. A full
    lap of pseudo-faces (as many in a row as the perimeter has edges) raises
    :class:`JournalError`, never a hang.

    On a graph with parallel edges (the void graph) the node lists of conditions 2 and 3
    cannot see a two-sided face stranded between two parallel edges; after conditions 1-3 the
    existing nodes of the candidate must also be exactly the k + 1 nodes t .. t+k of the
    shared run (``reason = PARALLEL`` otherwise). On a simple graph this adds nothing.

    The construction assumes faces bounded by simple cycles (a 2-connected graph). A graph
    with a cut vertex or a bridge has faces whose walk visits a node twice; the journal is
    still defined, but :func:`decode_journal` rebuilds the patch cut open at those nodes, and a
    face wrapped around a pendant block may be addable from no terminus
    (:class:`JournalError`).

    Where the terminus goes after a face is added is the ``terminus`` rule: ``"last-new"``
    (the node just before the run's end t+k on the new perimeter, or t itself when ΔM = 1) or
    ``"run-end"`` (t+k). The lifted patch keeps a rough rim on disordered graphs, so
    <ΔM> = l̄/2 + P/(2L) (P the final perimeter) stays above n̄/(n̄ - 2) of Eq. avgMi; the
    torus reading (:func:`~granjax.topology.torus_journal`) enters every face once instead.

    Args:
      faces: the map (:func:`~granjax.topology.faces`, :func:`~granjax.topology.dual_faces`,
        or a decoded patch's :func:`patch_faces`).
      seed: (face, vertex) with the vertex on the face; default :func:`default_seed`.
      num_faces: real faces to add, seed included (default: the map's real face count L, one
        cell's worth; on the lifted periodic map it may be larger).
      terminus: ``"last-new"`` or ``"run-end"``.

    Returns:
      The :class:`Journal` (``reading = "lifted"``).

    Raises:
      ValueError: if the seed is not a real face or the vertex is not on it, or an unknown
        terminus rule.
      JournalError: on a full lap of pseudo-faces.
    """
    if terminus not in TERMINI:
        raise ValueError(f"terminus: {terminus!r}, expected one of {TERMINI}")
    run_end = terminus == RUN_END
    if seed is None:
        seed = default_seed(faces)
    seed_face, seed_vertex = int(seed[0]), int(seed[1])
    if not (0 <= seed_face < faces.num_faces) or not faces.real[seed_face]:
        raise ValueError(f"seed: face {seed_face} is not a real face of the map")
    if num_faces is None:
        num_faces = int(faces.real.sum())
    if num_faces < 1:
        raise ValueError(f"num_faces: {num_faces}, expected >= 1")

    nh = faces.origin.shape[0]
    nn = max(faces.num_nodes, 1)
    nf = faces.num_faces
    fc = faces.face.tolist()
    real = faces.real.tolist()
    ocode = faces.offset[:, 0] * _CELL + faces.offset[:, 1]
    dcode = faces.shift[:, 0] * _CELL + faces.shift[:, 1]
    hid = np.arange(nh)
    # Lifted keys: half-edge h of the face copy in cell code cf is cf * nh + wb[h]; its twin
    # is cf * nh + wa[h]; its tail node is cf * nn + wn[h]. Per face, in walk order.
    ptr = faces.face_ptr.tolist()
    order = faces.face_halfedges
    wb = (ocode * nh + hid)[order].tolist()
    wa = ((ocode + dcode) * nh + faces.twin)[order].tolist()
    wn = (ocode * nn + faces.origin)[order].tolist()
    place = np.empty(nh, dtype=np.int64)
    place[order] = hid - np.repeat(faces.face_ptr[:-1], np.diff(faces.face_ptr))
    place = place.tolist()
    ocode = ocode.tolist()
    tdelta = (dcode * nh + faces.twin - hid).tolist()  # twin key = key + tdelta[key % nh]
    valence_of = np.diff(faces.face_ptr).tolist()

    # the seed: face copy in cell 0; its walk is the first perimeter
    a0, b0 = ptr[seed_face], ptr[seed_face + 1]
    keys = wb[a0:b0]
    nodes0 = wn[a0:b0]
    tails = faces.origin[order[a0:b0]].tolist()
    if seed_vertex not in tails:
        raise ValueError(f"seed: vertex {seed_vertex} is not on face {seed_face}")
    start = tails.index(seed_vertex)
    size0 = len(keys)
    succ = {keys[k]: keys[(k + 1) % size0] for k in range(size0)}
    pred = {b: a for a, b in succ.items()}
    pnode = dict(zip(keys, nodes0, strict=True))  # perimeter half-edge -> its tail node
    count: dict[int, int] = {}
    for nk in nodes0:
        count[nk] = count.get(nk, 0) + 1
    in_patch = {seed_face}  # face keys: cell code * nf + face
    front = keys[start]
    perimeter = size0

    log = [(REAL, size0, size0, seed_face, 0)]  # (reason, l, ΔM, face, cell code)
    pseudo_rows = {
        r: (r, 2, 1, -1, 0) for r in (BEHIND, FACE_ORDER, PERIMETER_ORDER, NOT_REAL, PARALLEL)
    }
    n_real = 1
    lap = 0
    while n_real < num_faces:
        tk = front + tdelta[front % nh]
        c, h = divmod(tk, nh)
        f = fc[h]
        cf = c - ocode[h]
        fkey = cf * nf + f
        pb = pred[front]
        cb, hb = divmod(pb + tdelta[pb % nh], nh)  # across the perimeter edge behind t
        reason = REAL
        if not real[f] or fkey in in_patch:
            reason = NOT_REAL
        elif perimeter > valence_of[f] and (cb - ocode[hb]) * nf + fc[hb] == fkey:
            # fast path of condition 1: the candidate holds the edge just behind t, and it
            # cannot hold the whole perimeter (the only way that edge is "in front")
            reason = BEHIND
        else:
            a, b = ptr[f], ptr[f + 1]
            i = a + place[h]
            bh = cf * nh
            bn = cf * nn
            e = [bh + x for x in wb[i:b]] + [bh + x for x in wb[a:i]]  # e[0] = t+1 -> t
            ntw = [bh + x for x in wa[i:b]] + [bh + x for x in wa[a:i]]
            existing = 0
            for x in ntw:
                if x in succ:
                    existing += 1
            # condition 1: the existing edges are the run in front of t
            run = 0
            q = front
            eset = set(ntw)
            while q in eset and run < perimeter:
                run += 1
                q = succ[q]
            if existing != run:
                reason = BEHIND
            else:
                nodes = [bn + x for x in wn[i:b]] + [bn + x for x in wn[a:i]]
                # condition 2: clockwise from t: t, t+1 (tail of e[0]), tails of e[l-1] .. e[2]
                seen_new = False
                old_nodes = 0
                for nk in [nodes[1], nodes[0], *nodes[:1:-1]]:
                    if nk in count:
                        if seen_new:
                            reason = FACE_ORDER
                            break
                        old_nodes += 1
                    else:
                        seen_new = True
                if reason == REAL:
                    # condition 3: counter-clockwise from t, nodes of F then nodes not in F
                    mine = {nk for nk in nodes if nk in count}
                    prefix = 0
                    q = front
                    while prefix < perimeter and pnode[q] in mine:
                        prefix += 1
                        q = succ[q]
                    if prefix != sum(count[nk] for nk in mine):
                        reason = PERIMETER_ORDER
                    elif old_nodes != run + 1:  # parallel edges: see the docstring
                        reason = PARALLEL
        if reason != REAL:
            log.append(pseudo_rows[reason])
            front = succ[front]
            lap += 1
            if lap >= perimeter:
                raise JournalError(
                    f"journal: a full lap of {lap} pseudo-faces without progress (perimeter of "
                    f"{perimeter} edges, after {n_real} real faces)"
                )
            continue
        lap = 0
        valence = len(e)
        new = valence - run
        if new < 1:
            raise JournalError(
                f"journal: face {f} would close a hole of the patch (no new edge) after "
                f"{n_real} real faces"
            )
        before = pred[front]
        q = front
        for _ in range(run):
            nxt_q = succ.pop(q)
            del pred[q]
            nk = pnode.pop(q)
            if count[nk] == 1:
                del count[nk]
            else:
                count[nk] -= 1
            q = nxt_q
        after = q
        path = e[1 : new + 1]
        # the run is the whole perimeter when the face surrounds the patch (a pendant block)
        chain = [*path, path[0]] if run == perimeter else [before, *path, after]
        for x, y in zip(chain[:-1], chain[1:], strict=True):
            succ[x] = y
            pred[y] = x
        for k in range(1, new + 1):
            nk = nodes[k]
            pnode[e[k]] = nk
            count[nk] = count.get(nk, 0) + 1
        in_patch.add(fkey)
        if run_end:
            front = path[0] if run == perimeter else after
        else:
            front = path[-1]
        perimeter += new - run
        log.append((REAL, valence, new, f, cf))
        n_real += 1

    table = np.asarray(log, dtype=np.int64).reshape(-1, 5)
    cell = table[:, 4]
    ox = np.floor_divide(cell + _CELL // 2, _CELL)
    reason_arr = table[:, 0].astype(np.int8)
    return Journal(
        entries=table[:, 1:3].copy(),
        pseudo=reason_arr != REAL,
        reason=reason_arr,
        faces=table[:, 3].copy(),
        cells=np.stack([ox, cell - ox * _CELL], axis=1),
        seed_face=seed_face,
        seed_vertex=seed_vertex,
        perimeter=perimeter,
        reading="lifted",
        terminus=terminus,
    )


class HalfEdgeFaces:
    """Counts of a map stored as half-edges (``tail``) and faces (``face_ptr``): what
    :class:`Patch` and the torus decoder's map share."""

    tail: np.ndarray
    face_ptr: np.ndarray

    @property
    def num_faces(self) -> int:
        return int(self.face_ptr.shape[0] - 1)

    @property
    def num_edges(self) -> int:
        return int(self.tail.shape[0] // 2)

    @property
    def valence(self) -> np.ndarray:
        return np.diff(self.face_ptr)


@dataclass(frozen=True)
class Patch(HalfEdgeFaces):
    """A combinatorial patch (topological disk) rebuilt from a journal by :func:`decode_journal`.

    Half-edges come in pairs (``2e``, ``2e + 1``) per edge. Face 0 is the seed, with the seed
    vertex as node 0; faces are numbered in journal order.

    Attributes:
      num_nodes: nodes of the patch.
      tail: (2E,) int, tail node of each half-edge.
      face: (2E,) int, face on the left of each half-edge; -1 outside the patch.
      face_ptr: (F + 1,) int and face_halfedges: (Σ l,) int, each face's half-edges in
        counter-clockwise order, starting at the half-edge whose tail was the terminus.
      perimeter: (P,) int, the perimeter half-edges in counter-clockwise order.
    """

    num_nodes: int
    tail: np.ndarray
    face: np.ndarray
    face_ptr: np.ndarray
    face_halfedges: np.ndarray
    perimeter: np.ndarray


def decode_journal(
    entries: np.ndarray | Sequence, pseudo: np.ndarray | Sequence, terminus: str = LAST_NEW
) -> Patch:
    """Rebuilds the combinatorial patch from a lifted journal (the paper's uniqueness claim).

    Args:
      entries: (K, 2) int, (l, ΔM) per entry; entry 0 the seed (l, l).
      pseudo: (K,) bool, pseudo-face flags (entry 0 must be a real face).
      terminus: the terminus rule the journal was made with (``"last-new"``, ``"run-end"``).

    Returns:
      The :class:`Patch`; ``encode_patch(patch, terminus)`` gives the same journal back.

    Raises:
      ValueError: on a malformed journal: a bad seed, ΔM outside 1 .. l - 1, a face sharing
        more edges than the perimeter has, or a full lap of pseudo-faces without progress.
    """
    if terminus not in TERMINI:
        raise ValueError(f"terminus: {terminus!r}, expected one of {TERMINI}")
    run_end = terminus == RUN_END
    entries = np.asarray(entries, dtype=np.int64).reshape(-1, 2)
    pseudo = np.asarray(pseudo, dtype=bool).reshape(-1)
    if entries.shape[0] != pseudo.shape[0] or entries.shape[0] == 0:
        raise ValueError("decode_journal: entries and pseudo must be non-empty and of one length")
    l0, m0 = entries[0].tolist()
    if pseudo[0] or l0 != m0 or l0 < 2:
        raise ValueError(
            f"decode_journal: entry 0 must be a real seed (l, l), l >= 2, got {(l0, m0)}"
        )
    tail: list[int] = []
    face: list[int] = []

    def new_edge(u: int, v: int) -> int:
        tail.extend((u, v))
        face.extend((-1, -1))
        return len(tail) - 2  # half-edge u -> v; its twin is the returned id + 1

    walks = [[new_edge(k, (k + 1) % l0) for k in range(l0)]]
    for h in walks[0]:
        face[h] = 0
    num_nodes = l0
    perimeter = list(walks[0])
    ti = 0
    lap = 0
    for step, ((valence, dm), ps) in enumerate(
        zip(entries[1:].tolist(), pseudo[1:].tolist(), strict=True), 1
    ):
        size = len(perimeter)
        if ps:
            ti = (ti + 1) % size
            lap += 1
            if lap >= size:
                raise ValueError(
                    f"decode_journal: a full lap of {lap} pseudo-faces without progress at entry "
                    f"{step} (perimeter of {size} edges)"
                )
            continue
        lap = 0
        run = valence - dm
        if not (1 <= dm <= valence - 1) or run > size:
            raise ValueError(
                f"decode_journal: entry {step} = {(valence, dm)} needs 1 <= ΔM <= l - 1 and "
                f"l - ΔM <= {size} (the perimeter)"
            )
        idx = [(ti + k) % size for k in range(run)]
        shared = [perimeter[k] for k in idx]
        t = tail[shared[0]]
        end = tail[shared[-1] ^ 1]  # head of the last shared half-edge
        nodes = [t] + list(range(num_nodes, num_nodes + dm - 1)) + [end]
        num_nodes += dm - 1
        path = [new_edge(a, b) for a, b in zip(nodes[:-1], nodes[1:], strict=True)]
        fid = len(walks)
        walk = path + [h ^ 1 for h in reversed(shared)]
        for h in walk:
            face[h] = fid
        walks.append(walk)
        # replace the run by the new path on the perimeter
        if run == size:
            perimeter = path
            ti = 0 if run_end else len(path) - 1
        elif ti + run <= size:
            perimeter[ti : ti + run] = path
            ti = (ti + dm) % len(perimeter) if run_end else ti + dm - 1
        else:
            wrap = ti + run - size
            perimeter = perimeter[wrap:ti] + path
            ti = 0 if run_end else len(perimeter) - 1
    ptr = np.concatenate([[0], np.cumsum([len(w) for w in walks])])
    return Patch(
        num_nodes=num_nodes,
        tail=np.asarray(tail, dtype=np.int64),
        face=np.asarray(face, dtype=np.int64),
        face_ptr=ptr.astype(np.int64),
        face_halfedges=np.asarray([h for w in walks for h in w], dtype=np.int64),
        perimeter=np.asarray(perimeter, dtype=np.int64),
    )


def patch_faces(patch: Patch) -> Faces:
    """The patch as a planar map: its faces plus the outer face (last, not real).

    Shifts and offsets are zero (one copy), node positions and centroids are zero (the map is
    combinatorial); ``lifted_journal(patch_faces(p), seed=(0, 0))`` re-encodes it.
    """
    count = patch.tail.shape[0]
    twin = np.arange(count) ^ 1
    nxt = np.empty(count, dtype=np.int64)
    walks = np.split(patch.face_halfedges, patch.face_ptr[1:-1])
    outer = (patch.perimeter[::-1] ^ 1).astype(np.int64)
    for w in [*walks, outer]:
        nxt[w] = np.roll(w, -1)
    face = patch.face.copy()
    face[outer] = patch.num_faces
    rotation = np.empty(count, dtype=np.int64)
    rotation[nxt] = twin  # next = rotation^-1 o twin
    halfedges = np.concatenate([patch.face_halfedges, outer])
    ptr = np.concatenate([patch.face_ptr, [halfedges.shape[0]]])
    zeros2 = np.zeros((count, 2), dtype=np.int64)
    num_faces = patch.num_faces + 1
    return Faces(
        box=np.eye(2),
        node_positions=np.zeros((patch.num_nodes, 2)),
        origin=patch.tail.copy(),
        twin=twin,
        next=nxt,
        rotation=rotation,
        face=face,
        shift=zeros2,
        offset=zeros2.copy(),
        face_ptr=ptr.astype(np.int64),
        face_halfedges=halfedges,
        shift_sum=np.zeros((num_faces, 2), dtype=np.int64),
        centroid=np.zeros((num_faces, 2)),
        real=np.arange(num_faces) < patch.num_faces,
    )


def encode_patch(patch: Patch, terminus: str = LAST_NEW) -> Journal:
    """The lifted journal of a decoded patch from its seed (face 0, node 0), all its faces."""
    return lifted_journal(
        patch_faces(patch), seed=(0, 0), num_faces=patch.num_faces, terminus=terminus
    )
