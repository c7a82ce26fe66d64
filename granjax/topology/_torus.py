"""The journal on the torus: every face of the periodic map entered once, and its decoder.

The patch is a set of faces of the map itself (no lifting). Its perimeter is the set of
*boundary half-edges*: half-edges of patch faces whose twin lies in a face outside the patch,
each followed counter-clockwise around the patch (patch on the left) by the first boundary
half-edge met turning clockwise around its head. While the patch is a disk the perimeter is
one simple cycle and the construction is the paper's spiral; once the patch meets itself
across the periodic cell the faces left may all touch it twice, and the closing rule adds
them (see :func:`torus_journal`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from granjax.topology._faces import Faces
from granjax.topology._journal import (
    BEHIND,
    FACE_ORDER,
    FORCED,
    LAST_NEW,
    PARALLEL,
    PERIMETER_ORDER,
    REAL,
    RUN_END,
    TERMINI,
    HalfEdgeFaces,
    Journal,
    JournalError,
    _default_seed,
    _distinct_nodes,
    lifted_journal,
)

#: The journal's readings (``reading=``): every face of the torus once, or a patch lifted to
#: the plane.
READINGS = ("torus", "lifted")
"""The readings of the paper's journal: ``"torus"`` (every face of the periodic map once, the
default) and ``"lifted"`` (a patch on the periodic map lifted to the plane)."""

_DEFAULT_TERMINUS = {"torus": RUN_END, "lifted": LAST_NEW}


def journal(
    faces: Faces,
    seed: tuple[int, int] | None = None,
    num_faces: int | None = None,
    *,
    reading: str = "torus",
    terminus: str | None = None,
) -> Journal:
    """The (l, ΔM) journal of a map (paper Section 2, Fig. 2a) in one of two readings.

    Args:
      faces: the map; for ``reading="torus"`` a closed map whose faces are all disks (the
        faces of a cellular load-bearing graph, its dual, or :func:`torus_map_faces`).
      seed: (face, vertex); default :func:`~granjax.topology.default_seed`.
      num_faces: real faces to add, seed included; default L, the map's faces.
      reading: ``"torus"`` (:func:`torus_journal`) or ``"lifted"``
        (:func:`~granjax.topology.lifted_journal`).
      terminus: ``"run-end"`` or ``"last-new"``; default the reading's own (torus:
        ``"run-end"``; lifted: ``"last-new"``).

    Returns:
      The :class:`~granjax.topology.Journal`.

    Raises:
      ValueError: an unknown reading or terminus rule, or a bad seed or map.
      JournalError: (lifted reading) a full lap of pseudo-faces.
    """
    if reading not in READINGS:
        raise ValueError(f"reading: {reading!r}, expected one of {READINGS}")
    terminus = _DEFAULT_TERMINUS[reading] if terminus is None else terminus
    if reading == "lifted":
        return lifted_journal(faces, seed=seed, num_faces=num_faces, terminus=terminus)
    return torus_journal(faces, seed=seed, num_faces=num_faces, terminus=terminus)


def torus_journal(
    faces: Faces,
    seed: tuple[int, int] | None = None,
    num_faces: int | None = None,
    terminus: str = RUN_END,
) -> Journal:
    """The spiral construction of paper Section 2 on the periodic map, every face once.

    From the seed face (entry (l, l)) and the seed vertex (the first terminus t) the candidate
    is the face across the perimeter edge in front of t (t -> t+1), and it is added as (l, ΔM)
    when the paper's conditions hold, checked as in :func:`~granjax.topology.lifted_journal`:
    (1) its edges already in the patch are exactly the run of perimeter edges t -> ... -> t+k
    in front of t; (2) its nodes, from t clockwise, are existing nodes followed by new ones;
    (3) the perimeter nodes, from t counter-clockwise, are nodes of the candidate followed by
    other nodes (every occurrence on the perimeter counted); and its existing nodes are just
    the k + 1 nodes of the run (``PARALLEL``, for maps with parallel edges). Then ΔM = l - k
    new edges and ΔM - 1 new nodes. Otherwise a pseudo-face (2, 1) moves t one perimeter edge
    forward.

    Terminus rule ``"run-end"`` (default): after a face sharing the run t .. t+k the terminus
    is t+k, the far end of the run, so that a real face follows the rule of a pseudo-face (a
    two-edge face sharing t -> t+1 ends at t+1: it "skips to the next node", as the paper
    says of pseudo-face 4). A graph that reads as the text of Fig. 2a (face 9 refused as the
    fourth entry for the edge 3-8 behind node 3, pseudo-face 4 skipping to node 4, face 9
    added later from node 8) is in the tests; the text alone, without the figure, admits such
    a graph under ``"last-new"`` too. ``"last-new"`` (the last new node; t when ΔM = 1) grows
    lattices without a pseudo-face, where run-end defers the face at each corner of the spiral
    by a lap; both keep a lattice's patch round (perimeter ~ sqrt(L)). On critical-state
    packings the two differ in P_{l,ΔM}: with run-end ΔM = 1 and l - 1 are the most frequent,
    as the paper reports of its Fig. 4 (``experiments/journal_readings.py``).

    Closing rule: once the patch has grown round the torus and meets itself, the faces left
    form bands one face wide along the periodic directions, each touching the patch on both
    sides, and no candidate meets the conditions: a full lap of pseudo-faces (the terminus
    back at the perimeter edge where the lap began, with no face added; the lap begins at the
    first pseudo-face after the last entry added) follows. Then the face
    at the terminus is added anyway, flagged ``forced`` (reason ``FORCED``): ΔM = the edges it
    adds, whatever they are (ΔM = 0 for the last face, which shares its whole walk), and the
    terminus goes on by the same terminus rule from the first run it shares (in front of t).
    The perimeter may then have several cycles; the spiral follows the one it is on, and
    where a face closes that cycle it goes on from the oldest perimeter edge left (the first
    made, in the decoder's numbering). Faces whose walk visits a node twice (at a cut vertex)
    are never entries of the spiral (``PARALLEL``): (l, ΔM) cannot say so; the closing rule
    adds them. With
    every face entered once,

    .. math:: \\sum_i \\Delta M_i = M, \\qquad 1 + \\sum_i (\\Delta M_i - 1) = N + 1,
       \\qquad \\langle \\Delta M \\rangle = M / L = \\bar n / (\\bar n - 2)

    exactly (paper Eqs. MDeltaN and avgMi; the 1 is the Euler term of the torus,
    N - M + L = 0).

    Args:
      faces: a closed map whose faces are all disks: the faces of a cellular load-bearing
        graph, its dual (:func:`~granjax.topology.dual_faces`), or :func:`torus_map_faces`.
      seed: (face, vertex) with the vertex on the face; default
        :func:`~granjax.topology.default_seed`.
      num_faces: real faces to add, seed included, 1 .. L (default L: the whole map).
      terminus: ``"run-end"`` or ``"last-new"``.

    Returns:
      The :class:`~granjax.topology.Journal` (``reading = "torus"``, ``forced`` and
      ``forced_walks`` filled in).

    Raises:
      ValueError: a map with a face that is not a disk (it wraps the torus or is not
        ``real``), a bad seed, ``num_faces`` outside 1 .. L, an unknown terminus rule.
      JournalError: no perimeter left before ``num_faces`` faces (a defective map).
    """
    if terminus not in TERMINI:
        raise ValueError(f"terminus: {terminus!r}, expected one of {TERMINI}")
    nf = faces.num_faces
    if not faces.cellular or not bool(np.all(faces.real)):
        raise ValueError(
            f"torus_journal: {int((faces.wrapping | ~faces.real).sum())} face(s) of the map are "
            "not disks (they wrap the torus or are not real); the torus reading needs a "
            "cellular map"
        )
    distinct = _distinct_nodes(faces)
    if seed is None:
        seed = _default_seed(faces, distinct)
    seed_face, seed_vertex = int(seed[0]), int(seed[1])
    if not (0 <= seed_face < nf):
        raise ValueError(f"seed: face {seed_face} is not a face of the map")
    if num_faces is None:
        num_faces = nf
    if not (1 <= num_faces <= nf):
        raise ValueError(f"num_faces: {num_faces}, expected 1 .. {nf} (the faces of the map)")
    run_end = terminus == RUN_END

    origin = faces.origin
    twin_arr = faces.twin
    order_arr = faces.face_halfedges
    ptr_arr = faces.face_ptr
    count = origin.shape[0]
    num_nodes = max(faces.num_nodes, 1)
    twin = twin_arr.tolist()
    nxt = faces.next.tolist()
    org = origin.tolist()
    across = faces.face[twin_arr].tolist()  # the face on the other side of each half-edge
    turn = faces.next[twin_arr].tolist()  # next half-edge out of the head, clockwise
    order = order_arr.tolist()
    ptr = ptr_arr.tolist()
    valences = np.diff(ptr_arr)
    first = np.repeat(ptr_arr[:-1], valences)
    place_arr = np.empty(count, dtype=np.int64)
    place_arr[order_arr] = np.arange(order_arr.shape[0]) - first
    place = place_arr.tolist()
    walk_nodes = origin[order_arr].tolist()  # each face's nodes, counter-clockwise
    repeats = (distinct != valences).tolist()  # per face: its walk visits a node twice
    inp = [False] * nf  # face in the patch
    shared = [0] * nf  # half-edges of each face whose twin lies in the patch
    # A candidate's check reads only the faces around its nodes: a rejection at a perimeter
    # half-edge stays valid until a face touching one of those nodes is added (stamp).
    # the faces sharing a node with face f (f included), each once
    by_node = np.argsort(origin)
    degree = np.bincount(origin, minlength=num_nodes)
    node_start = np.cumsum(degree) - degree
    corner_degree = degree[origin]  # per half-edge h: the faces around its tail
    pair_face = np.repeat(faces.face, corner_degree)
    pair_slot = np.arange(pair_face.shape[0]) - np.repeat(
        np.cumsum(corner_degree) - corner_degree, corner_degree
    )
    pair_other = faces.face[by_node[np.repeat(node_start[origin], corner_degree) + pair_slot]]
    pair = np.sort(pair_face * nf + pair_other)
    pair = pair[np.concatenate([pair[:1] >= 0, pair[1:] != pair[:-1]])]
    near_ptr = np.searchsorted(pair, np.arange(nf + 1) * nf).tolist()
    near = (pair % nf).tolist()  # near[near_ptr[f] : near_ptr[f + 1]]
    stamp = [0] * nf  # n_real when a face sharing a node with this one was last added
    checked = [-1] * count  # n_real when the candidate at this half-edge was rejected
    verdict = [REAL] * count
    pc = [0] * num_nodes  # boundary half-edges per tail node

    seed_walk = faces.face_walk(seed_face).tolist()
    tails = [org[h] for h in seed_walk]
    if seed_vertex not in tails:
        raise ValueError(f"seed: vertex {seed_vertex} is not on face {seed_face}")
    h0 = seed_walk[tails.index(seed_vertex)]
    a = ptr[seed_face]
    i = a + place[h0]
    e = order[i : ptr[seed_face + 1]] + order[a:i]
    inp[seed_face] = True
    across_in = [False] * count  # half-edges whose twin lies in the patch: inp[across[h]]
    born = [-1] * count  # creation order of each edge's half-edge in its first face
    born_order = []  # the half-edges with a creation order, in that order
    oldest = 0  # born_order[:oldest] has left the perimeter for good
    for x in e:
        shared[across[x]] += 1
        across_in[twin[x]] = True
        if across[x] != seed_face:
            pc[org[x]] += 1
        if born[twin[x]] < 0:
            born[x] = len(born_order)
            born_order.append(x)
    if across[h0] == seed_face:
        raise ValueError(
            f"seed: the edge after vertex {seed_vertex} has face {seed_face} on "
            "both sides (a bridge); choose another vertex"
        )
    front = h0
    # the record: per entry its reason and the perimeter edge in front of the terminus after
    # it (-1 after the last); per real entry (l, ΔM, face, start)
    reasons = [REAL]
    fronts = [h0]
    real_rows = [len(e), len(e), seed_face, h0]
    n_real = 1
    lap_start = -1
    force = False
    add_reason = reasons.append
    add_front = fronts.append
    while n_real < num_faces:
        if not force:
            # rejections still valid (no face added near the candidate since): pseudo-faces
            while checked[front] >= stamp[across[front]]:
                if lap_start < 0:
                    lap_start = front
                add_reason(verdict[front])
                front = nxt[front]
                while across_in[front]:
                    front = turn[front]
                add_front(front)
                if front == lap_start:
                    force = True
                    break
            if force:
                continue
        tb = twin[front]
        f = across[front]
        # the run of perimeter edges in front of t shared with f; q: the perimeter edge after it
        q = nxt[front]  # across[front] is f: the run has at least one edge
        while across_in[q]:
            q = turn[q]
        after = q  # the perimeter edge after front
        run = 1
        while q != front and across[q] == f:
            run += 1
            q = nxt[q]
            while across_in[q]:
                q = turn[q]
        reason = REAL
        if not force:
            if shared[f] != run:
                reason = BEHIND  # condition 1: a shared edge outside the run in front of t
            else:
                # condition 2: clockwise from t: t, t+1, then tails of e[l-1] .. e[2]
                a = ptr[f]
                b = ptr[f + 1]
                i = a + (place[tb] + 1) % (b - a)  # t's corner, then clockwise round f
                cw = walk_nodes[i : a - 1 : -1] if a else walk_nodes[i::-1]
                cw += walk_nodes[b - 1 : i : -1]
                seen_new = False
                old_nodes = 0
                old_count = 0  # their boundary half-edges
                for v in cw:
                    count_v = pc[v]
                    if count_v:
                        if seen_new:
                            reason = FACE_ORDER
                            break
                        old_nodes += 1
                        old_count += count_v
                    else:
                        seen_new = True
                if reason == REAL and repeats[f]:
                    reason = PARALLEL  # the walk visits a node twice: (l, ΔM) cannot say so
                if reason == REAL:
                    # condition 3: counter-clockwise from t, nodes of f then nodes not in f
                    mine = cw[:old_nodes]  # distinct nodes: the old ones come first
                    members = set(mine)
                    prefix = 0
                    r = front
                    while org[r] in members:
                        prefix += 1
                        r = nxt[r]
                        while across_in[r]:
                            r = turn[r]
                        if r == front:
                            break
                    if prefix != old_count:
                        reason = PERIMETER_ORDER
                    elif old_nodes != run + 1:
                        reason = PARALLEL
        if reason != REAL:
            add_reason(reason)
            checked[front] = n_real
            verdict[front] = reason
            if lap_start < 0:
                lap_start = front
            front = after
            add_front(front)
            if front == lap_start:
                force = True  # a full lap of pseudo-faces: the closing rule
            continue
        a = ptr[f]
        i = a + place[tb]
        e = order[i : ptr[f + 1]] + order[a:i]
        valence = len(e)
        new = 0
        inner = 0
        for x in e:
            g = across[x]
            shared[g] += 1
            opposite = twin[x]
            across_in[opposite] = True
            if g == f:
                inner += 1  # an edge with f on both sides: one new edge, two half-edges
                if born[opposite] < 0:
                    born[x] = len(born_order)
                    born_order.append(x)
            elif inp[g]:
                pc[org[opposite]] -= 1
            else:
                new += 1
                pc[org[x]] += 1
                born[x] = len(born_order)
                born_order.append(x)
        new += inner // 2
        inp[f] = True
        mark = n_real + 1
        for g in near[near_ptr[f] : near_ptr[f + 1]]:
            stamp[g] = mark
        add_reason(FORCED if force else REAL)
        real_rows += (valence, new, f, tb)
        n_real += 1
        force = False
        lap_start = -1
        if n_real == num_faces:
            add_front(-1)
            break
        last = e[(valence - run) % valence]
        if not run_end and not across_in[last]:
            front = last
        elif across[q] != f and not across_in[q]:
            front = q
        else:  # the terminus's cycle closed: go on from the oldest perimeter edge left
            # (every perimeter half-edge has a creation order, and one that has left the
            # perimeter never comes back to it)
            while oldest < len(born_order) and across_in[born_order[oldest]]:
                oldest += 1
            if oldest == len(born_order):
                raise JournalError(f"torus_journal: no perimeter left after {n_real} faces")
            front = born_order[oldest]
        add_front(front)

    size = len(reasons)
    reason_arr = np.frombuffer(bytearray(reasons), dtype=np.int8)  # reasons are 0 .. 6
    pseudo = (reason_arr != REAL) & (reason_arr != FORCED)
    forced = reason_arr == FORCED
    rows = np.fromiter(real_rows, dtype=np.int64, count=len(real_rows)).reshape(-1, 4)
    real = np.flatnonzero(~pseudo)
    entries = np.empty((size, 2), dtype=np.int64)
    entries[:, 0] = 2
    entries[:, 1] = 1
    entries[real] = rows[:, :2]
    face_of = np.full(size, -1, dtype=np.int64)
    face_of[real] = rows[:, 2]
    starts = np.full(size, -1, dtype=np.int64)
    starts[real] = rows[:, 3]
    front_arr = np.fromiter(fronts, dtype=np.int64, count=size)
    termini = np.where(front_arr >= 0, origin[np.maximum(front_arr, 0)], -1).astype(np.int64)
    walks = _forced_walks(faces, rows[:, 2], rows[:, 3], forced[real], place_arr, born, twin)
    return Journal(
        entries=entries,
        pseudo=pseudo,
        reason=reason_arr,
        faces=face_of,
        cells=np.zeros((size, 2), dtype=np.int64),
        seed_face=seed_face,
        seed_vertex=seed_vertex,
        perimeter=int(sum(pc)),
        reading="torus",
        terminus=terminus,
        forced=forced,
        forced_walks=walks,
        starts=starts,
        termini=termini,
    )


def _forced_walks(faces, real_faces, real_starts, real_forced, place, born, twin) -> tuple:
    """The corner records of the forced entries: the real entries' walks replayed in order,
    nodes and half-edges numbered as the decoder creates them.

    Every face is entered at most once, so each half-edge occurs at most once in the replay: a
    node's id is the rank of its first occurrence, -1 at that occurrence; a corner's edge
    reference is the id of its twin when the twin came earlier, 2 x the rank of the edge's
    first occurrence: ``2 * born[twin]``, as the journal numbered the edges it made (-1 where
    the twin has no number: it came later, or never).
    """
    if not real_forced.any():
        return ()
    ptr = faces.face_ptr
    length = ptr[real_faces + 1] - ptr[real_faces]
    total = int(length.sum())
    entry_start = np.cumsum(length) - length
    k = np.arange(total) - np.repeat(entry_start, length)
    first = np.repeat(ptr[real_faces], length)
    size = np.repeat(length, length)
    walk = faces.face_halfedges[first + (np.repeat(place[real_starts], length) + k) % size]
    # nodes: -1 at the first occurrence, else the rank of that first occurrence
    node = faces.origin[walk]
    seen = np.full(max(faces.num_nodes, 1), total, dtype=np.int64)
    np.minimum.at(seen, node, np.arange(total))
    node_rank = np.cumsum(np.bincount(seen[seen < total], minlength=total + 1)) - 1
    first_seen = seen[node]
    node_ref = np.where(first_seen == np.arange(total), -1, node_rank[first_seen])
    out = []
    for a, n in zip(entry_start[real_forced].tolist(), length[real_forced].tolist(), strict=True):
        made = [born[twin[x]] for x in walk[a : a + n].tolist()]
        edge_ref = np.asarray([2 * b if b >= 0 else -1 for b in made], dtype=np.int64)
        out.append(np.stack([node_ref[a : a + n], edge_ref], axis=1))
    return tuple(out)


def decoder_numbering(j: Journal, faces: Faces) -> np.ndarray:
    """(2M,) int: the decoder's id of each half-edge of ``faces`` for a torus journal ``j`` of
    it (the isomorphism between the map and :func:`decode_torus_journal`'s result)."""
    if j.reading != "torus" or j.starts is None:
        raise ValueError("decoder_numbering: needs a torus journal")
    twin = faces.twin.tolist()
    hid = [-1] * len(twin)
    count = 0
    ptr = faces.face_ptr.tolist()
    order = faces.face_halfedges.tolist()
    for k in np.flatnonzero(~j.pseudo).tolist():
        h = int(j.starts[k])
        f = int(faces.face[h])
        w = order[ptr[f] : ptr[f + 1]]
        i = w.index(h)
        for x in w[i:] + w[:i]:
            if hid[twin[x]] >= 0:
                hid[x] = hid[twin[x]] ^ 1
            elif hid[x] < 0:
                hid[x], hid[twin[x]] = 2 * count, 2 * count + 1
                count += 1
    return np.asarray(hid, dtype=np.int64)


@dataclass(frozen=True)
class TorusMap(HalfEdgeFaces):
    """A combinatorial map rebuilt from a torus journal by :func:`decode_torus_journal`.

    Half-edges come in pairs (``2e``, ``2e + 1``) per edge; face 0 is the seed, with the seed
    vertex as node 0; faces are numbered in journal order (real entries).

    Attributes:
      num_nodes: nodes of the map.
      tail: (2E,) int, tail node of each half-edge.
      face: (2E,) int, face on the left of each half-edge (-1 where the journal stopped
        before that face was added).
      next: (2E,) int, the next half-edge counter-clockwise around its face (-1 likewise).
      face_ptr: (F + 1,) int and face_halfedges: (Σ l,) int, each face's half-edges in
        counter-clockwise order, starting at the far side of the terminus edge.
    """

    num_nodes: int
    tail: np.ndarray
    face: np.ndarray
    next: np.ndarray
    face_ptr: np.ndarray
    face_halfedges: np.ndarray

    @property
    def closed(self) -> bool:
        """Every half-edge lies in a face (the journal covered the whole map)."""
        return bool(np.all(self.face >= 0))


def decode_torus_journal(
    entries: np.ndarray | Sequence,
    pseudo: np.ndarray | Sequence,
    forced: np.ndarray | Sequence,
    forced_walks: Sequence,
    terminus: str = RUN_END,
) -> TorusMap:
    """Rebuilds the map from a torus journal (for a :class:`Journal` ``j``:
    ``decode_torus_journal(j.entries, j.pseudo, j.forced, j.forced_walks, j.terminus)``).

    What (l, ΔM) and the pseudo flags alone determine: every entry of the spiral, i.e. the
    patch up to the first forced entry exactly (a disk, as in the lifted reading), and after
    it every entry that is not forced, given the state the forced ones left. A forced entry's
    face touches the patch along several runs (or at isolated nodes), so its (l, ΔM) does not
    say where; its corner record in ``forced_walks`` does (the node and the shared half-edge
    of each corner, by decoder id). Σ ΔM = M and the valences hold with or without them.

    Args:
      entries: (K, 2) int, (l, ΔM) per entry; entry 0 the seed (l, l).
      pseudo: (K,) bool, pseudo-face flags.
      forced: (K,) bool, closing-rule flags.
      forced_walks: one (l, 2) int array per forced entry (:class:`Journal`).
      terminus: the terminus rule of the journal.

    Returns:
      The :class:`TorusMap`; :func:`torus_journal` on ``torus_map_faces(m)`` with seed
      (0, 0) gives the same journal back, and a complete journal gives a closed map.

    Raises:
      ValueError: a malformed journal (bad seed, ΔM outside 1 .. l - 1 for an entry of the
        spiral, a run longer than the perimeter cycle, a forced record that does not fit).
    """
    if terminus not in TERMINI:
        raise ValueError(f"terminus: {terminus!r}, expected one of {TERMINI}")
    entries = np.asarray(entries, dtype=np.int64).reshape(-1, 2)
    pseudo = np.asarray(pseudo, dtype=bool).reshape(-1)
    forced = np.asarray(forced, dtype=bool).reshape(-1)
    k_all = entries.shape[0]
    if k_all == 0 or pseudo.shape[0] != k_all or forced.shape[0] != k_all:
        raise ValueError(
            "decode_torus_journal: entries, pseudo and forced must be non-empty and of one length"
        )
    if int(forced.sum()) != len(forced_walks):
        raise ValueError(
            f"decode_torus_journal: {int(forced.sum())} forced entries but "
            f"{len(forced_walks)} forced walks"
        )
    l0, m0 = entries[0].tolist()
    if pseudo[0] or forced[0] or l0 != m0 or l0 < 1:
        raise ValueError(
            f"decode_torus_journal: entry 0 must be a real seed (l, l), got {(l0, m0)}"
        )
    run_end = terminus == RUN_END
    tail: list[int] = []
    face: list[int] = []
    nxt: list[int] = []
    walks: list[list[int]] = []
    num_nodes = 0

    def succ(q: int) -> int:
        x = nxt[q]
        while face[x ^ 1] >= 0:
            x = nxt[x ^ 1]
        return x

    def add_face(nodes: list[int], refs: list[int]) -> list[int]:
        """Face from corner nodes and (existing twin half-edge or -1) per corner."""
        fid = len(walks)
        w = []
        size = len(nodes)
        for c in range(size):
            if refs[c] >= 0:
                x = refs[c] ^ 1
                if x >= len(face) or face[x] >= 0 or tail[x] != nodes[c]:
                    raise ValueError(
                        f"decode_torus_journal: face {fid}: corner {c} does not fit the patch"
                    )
            else:
                x = len(tail)
                tail.extend((nodes[c], nodes[(c + 1) % size]))
                face.extend((-1, -1))
                nxt.extend((-1, -1))
            w.append(x)
        for c, x in enumerate(w):
            face[x] = fid
            nxt[x] = w[(c + 1) % size]
        walks.append(w)
        return w

    nodes0 = list(range(l0))
    num_nodes = l0
    w = add_face(nodes0, [-1] * l0)
    front = w[0]
    fw = iter(forced_walks)
    for step in range(1, k_all):
        valence, dm = entries[step].tolist()
        if pseudo[step]:
            front = succ(front)
            continue
        if forced[step]:
            rec = np.asarray(next(fw), dtype=np.int64).reshape(-1, 2)
            if rec.shape[0] != valence or rec[0, 1] != front:
                raise ValueError(
                    f"decode_torus_journal: entry {step}: the forced record does "
                    "not start across the terminus edge"
                )
            nodes = []
            for v in rec[:, 0].tolist():
                if v < 0:
                    v = num_nodes
                    num_nodes += 1
                nodes.append(v)
            refs = rec[:, 1].tolist()
            shared = {r for r in refs if 0 <= r < len(face) and face[r] >= 0 and face[r ^ 1] < 0}
        else:
            k = valence - dm
            if not (1 <= dm <= valence - 1):
                raise ValueError(
                    f"decode_torus_journal: entry {step} = {(valence, dm)} needs 1 <= ΔM <= l - 1"
                )
            run = [front]
            for _ in range(k - 1):
                run.append(succ(run[-1]))
                if run[-1] == front:
                    raise ValueError(
                        f"decode_torus_journal: entry {step} = {(valence, dm)} "
                        "shares more edges than the perimeter cycle has"
                    )
            inner = list(range(num_nodes, num_nodes + dm - 1))
            num_nodes += dm - 1
            # corners: t+1 (across the terminus edge), t, the new nodes, then back along the
            # run from its far end t+k to t+2; each shared corner's edge is the twin of a run edge
            nodes = [tail[front ^ 1], tail[front], *inner]
            refs = [front] + [-1] * dm
            for s in reversed(run[1:]):
                nodes.append(tail[s ^ 1])
                refs.append(s)
            shared = set(run)
        # the run in front of t shared with the new face, and the perimeter edge after it
        q = front
        run_len = 0
        while q in shared:
            run_len += 1
            q = succ(q)
            if q == front:
                break
        w = add_face(nodes, refs)
        if step == k_all - 1:
            break
        last = w[(valence - run_len) % valence]
        if not run_end and face[last ^ 1] < 0:
            front = last
        elif q not in shared and face[q ^ 1] < 0:
            front = q
        else:  # the terminus's cycle closed: the oldest perimeter edge left
            left = [x for x in range(len(face)) if face[x] >= 0 and face[x ^ 1] < 0]
            if not left:
                raise ValueError(f"decode_torus_journal: no perimeter left after entry {step}")
            front = min(left)
    ptr = np.concatenate([[0], np.cumsum([len(x) for x in walks])]).astype(np.int64)
    return TorusMap(
        num_nodes=num_nodes,
        tail=np.asarray(tail, dtype=np.int64),
        face=np.asarray(face, dtype=np.int64),
        next=np.asarray(nxt, dtype=np.int64),
        face_ptr=ptr,
        face_halfedges=np.asarray([x for w in walks for x in w], dtype=np.int64),
    )


def torus_map_faces(m: TorusMap) -> Faces:
    """A closed :class:`TorusMap` as a combinatorial :class:`~granjax.topology.Faces` (zero
    shifts, offsets and positions; every face real), so that :func:`torus_journal` re-encodes
    it: ``torus_journal(torus_map_faces(m), seed=(0, 0), terminus=...)``.

    Raises:
      ValueError: the map is not closed (a journal stopped before its last face).
    """
    if not m.closed:
        raise ValueError("torus_map_faces: the map is not closed (some half-edge has no face)")
    count = m.tail.shape[0]
    twin = np.arange(count) ^ 1
    rotation = np.empty(count, dtype=np.int64)
    rotation[m.next] = twin  # next = rotation^-1 o twin
    zeros2 = np.zeros((count, 2), dtype=np.int64)
    return Faces(
        box=np.eye(2),
        node_positions=np.zeros((m.num_nodes, 2)),
        origin=m.tail.copy(),
        twin=twin,
        next=m.next.copy(),
        rotation=rotation,
        face=m.face.copy(),
        shift=zeros2,
        offset=zeros2.copy(),
        face_ptr=m.face_ptr.copy(),
        face_halfedges=m.face_halfedges.copy(),
        shift_sum=np.zeros((m.num_faces, 2), dtype=np.int64),
        centroid=np.zeros((m.num_faces, 2)),
        real=np.ones(m.num_faces, dtype=bool),
    )
