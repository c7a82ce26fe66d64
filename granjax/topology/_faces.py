"""Faces (voids) of the contact graph on the torus, from half-edges and a rotation system."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granjax.topology._graph import ContactGraph


@dataclass(frozen=True)
class Faces:
    """A combinatorial map on the torus: half-edges, their rotation system and the face cycles.

    Half-edge ``h`` runs from node ``origin[h]`` to node ``origin[twin[h]]``; in the periodic
    lift its head lies ``shift[h]`` cells from its tail. Contact ``e`` of the graph gives the
    half-edges ``2e`` (i->j) and ``2e + 1`` (j->i). ``rotation[h]`` is the next half-edge
    counter-clockwise around ``origin[h]`` (sorted by the angle of the branch vector), and the
    face cycle is

    .. math:: \\mathrm{next}(h) = \\mathrm{rotation}^{-1}(\\mathrm{twin}(h)),

    the half-edge just clockwise of twin(h) at the head of h, so that every face lies to the
    left of its half-edges and is walked counter-clockwise.

    The same structure holds the void graph (:func:`dual_faces`): nodes are voids and faces are
    particles.

    Attributes:
      box: (2, 2) float, cell matrix H.
      node_positions: (num_nodes, 2) float, node positions (particle centres; for the dual,
        void centroids).
      origin, twin, next, rotation, face: (2M,) int, the half-edge arrays.
      shift: (2M, 2) int, cell offset from the tail to the head of each half-edge.
      offset: (2M, 2) int, cell of each half-edge's tail in its face's reference copy (the copy
        in which the face's first half-edge starts in cell (0, 0)).
      face_ptr: (L + 1,) int and face_halfedges: (2M,) int, the half-edges of face ``f`` in
        counter-clockwise order are ``face_halfedges[face_ptr[f]:face_ptr[f + 1]]``.
      shift_sum: (L, 2) int, sum of the shifts along each face; non-zero: the face wraps.
      centroid: (L, 2) float, mean of the walk's vertex positions in the reference copy.
      real: (L,) bool, faces the journal may add (non-wrapping; for a patch built by
        :func:`~granjax.topology.decode_journal` the outer face is not real).
      outside: (L,) bool or None, faces with zero shift sum but a clockwise walk (negative
        area): the outside of a graph that does not span the cell; counted in ``wrapping``.
    """

    box: np.ndarray
    node_positions: np.ndarray
    origin: np.ndarray
    twin: np.ndarray
    next: np.ndarray
    rotation: np.ndarray
    face: np.ndarray
    shift: np.ndarray
    offset: np.ndarray
    face_ptr: np.ndarray
    face_halfedges: np.ndarray
    shift_sum: np.ndarray
    centroid: np.ndarray
    real: np.ndarray
    outside: np.ndarray | None = None

    @property
    def num_nodes(self) -> int:
        return int(self.node_positions.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.origin.shape[0] // 2)

    @property
    def num_faces(self) -> int:
        """L, all faces of the map (wrapping ones included)."""
        return int(self.face_ptr.shape[0] - 1)

    @property
    def valence(self) -> np.ndarray:
        """(L,) int, edges on each face's boundary walk (l for a void, n for a particle)."""
        return np.diff(self.face_ptr)

    @property
    def wrapping(self) -> np.ndarray:
        """(L,) bool, faces that are not disks: their image shifts do not sum to zero (they
        wrap the torus), or (``outside``) the clockwise walk around a graph that does not
        span the cell."""
        wraps = np.any(self.shift_sum != 0, axis=1)
        return wraps if self.outside is None else wraps | self.outside

    @property
    def wrapping_faces(self) -> int:
        return int(self.wrapping.sum())

    @property
    def voids(self) -> int:
        """Faces that do not wrap the torus."""
        return self.num_faces - self.wrapping_faces

    @property
    def cellular(self) -> bool:
        """True when every face is a disk (no face wraps): then N - M + L = 0."""
        return self.wrapping_faces == 0

    def face_walk(self, f: int) -> np.ndarray:
        """(l,) int, the half-edges of face ``f`` in counter-clockwise order."""
        return self.face_halfedges[self.face_ptr[f] : self.face_ptr[f + 1]]


def _rotation(origin: np.ndarray, angle: np.ndarray, num_nodes: int) -> np.ndarray:
    """Counter-clockwise successor of each half-edge around its origin (by branch angle)."""
    count = origin.shape[0]
    by_angle = np.argsort(angle, kind="stable")  # = np.lexsort((angle, origin)): two stable
    order = by_angle[np.argsort(origin[by_angle], kind="stable")]  # sorts, last key first
    ptr = np.concatenate([[0], np.cumsum(np.bincount(origin, minlength=num_nodes))])
    k = np.arange(count)
    grp = origin[order]
    succ = k + 1
    succ = np.where(succ == ptr[grp + 1], ptr[grp], succ)
    rotation = np.empty(count, dtype=np.int64)
    rotation[order] = order[succ]
    return rotation


def _cycles(perm: np.ndarray, shift: np.ndarray):
    """Cycles of a permutation, vectorised with pointer doubling.

    Returns (face of each element, face_ptr, elements grouped by cycle in cycle order starting
    at the cycle's smallest element, exclusive prefix sums of ``shift`` along each cycle).
    """
    count = perm.shape[0]
    if count == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, np.zeros(1, dtype=np.int64), empty, np.zeros((0, 2), dtype=np.int64)
    steps = max(1, int(np.ceil(np.log2(max(count, 2)))) + 1)
    label = np.arange(count)
    p = perm.copy()
    for _ in range(steps):  # label = min over the next 2^k elements: the cycle minimum
        new = np.minimum(label, label[p])
        if np.array_equal(new, label):
            # label <= label at 2^k steps on, all round each cycle: all equal, the minimum
            break
        label = new
        p = p[p]
    end = perm == label  # the element just before the cycle minimum
    dist = np.where(end, 0, 1)
    q = np.where(end, np.arange(count), perm)
    for _ in range(steps):  # list ranking: steps from each element to its cycle's end
        dist = dist + dist[q]
        jumped = q[q]
        if np.array_equal(jumped, q):  # every pointer at its cycle's end: dist is final
            break
        q = jumped
    length = np.bincount(label, minlength=count)
    rank = length[label] - 1 - dist
    # elements by (cycle minimum, rank): each cycle's block starts after the shorter-labelled
    # cycles' blocks (the order np.lexsort((rank, label)) gives, without a sort)
    order = np.empty(count, dtype=np.int64)
    order[(np.cumsum(length) - length)[label] + rank] = np.arange(count)
    roots = label[order]
    first = np.concatenate([[True], roots[1:] != roots[:-1]])
    face_of_root = np.cumsum(first) - 1
    face = np.empty(count, dtype=np.int64)
    face[order] = face_of_root
    face_ptr = np.concatenate([np.flatnonzero(first), [count]])
    s = shift[order]
    cs = np.cumsum(s, axis=0) - s
    start = np.repeat(face_ptr[:-1], np.diff(face_ptr))
    offset = np.empty_like(shift)
    offset[order] = cs - cs[start]
    return face, face_ptr, order, offset


def _assemble(box, node_positions, origin, twin, nxt, rotation, shift, real=None) -> Faces:
    return _assemble_with_vertices(box, node_positions, origin, twin, nxt, rotation, shift, real)[0]


def _assemble_with_vertices(box, node_positions, origin, twin, nxt, rotation, shift, real=None):
    """The :class:`Faces` of a rotation system, and (2M, 2) float, the position of each
    half-edge's tail in its face's reference copy."""
    face, face_ptr, order, offset = _cycles(nxt, shift)
    num_faces = face_ptr.shape[0] - 1
    if num_faces:
        shift_sum = np.add.reduceat(shift[order], face_ptr[:-1], axis=0).astype(np.int64)
    else:
        shift_sum = np.zeros((0, 2), dtype=np.int64)
    vertex = node_positions[origin] + offset @ box.T
    count = np.diff(face_ptr)
    centroid = np.stack(
        [np.bincount(face, vertex[:, d], minlength=num_faces) / count for d in range(2)], axis=1
    )
    wrapping = np.any(shift_sum != 0, axis=1)
    return Faces(
        box=box,
        node_positions=node_positions,
        origin=origin,
        twin=twin,
        next=nxt,
        rotation=rotation,
        face=face,
        shift=shift,
        offset=offset,
        face_ptr=face_ptr,
        face_halfedges=order,
        shift_sum=shift_sum,
        centroid=centroid,
        real=~wrapping if real is None else real & ~wrapping,
    ), vertex


def faces(graph: ContactGraph) -> Faces:
    """The faces (voids) of a load-bearing graph on the torus.

    Each contact gives two half-edges; each particle's half-edges are sorted by the angle of
    the branch vector (the rotation system of the straight-line embedding), and the face
    cycles follow ``next(h)`` (see :class:`Faces`). The valence of a face is the number of
    edges on its boundary walk, so ``valence.sum() == 2 M`` always. A face whose shifts do not
    sum to zero wraps the torus (the embedding is not cellular); so does, in effect, the
    outside of a graph that spans neither direction (zero shift sum, walked clockwise). Such
    faces are reported by ``wrapping`` and ``real`` is False for them. For a cellular graph
    Euler's relation on the torus is checked,

    .. math:: N - M + L = 0, \\qquad \\bar l = 2M/L = 2\\bar n/(\\bar n - 2)
       \\quad\\text{(paper Eq. CoordValence)}.

    Args:
      graph: a :class:`ContactGraph` (usually from :func:`load_bearing_graph`).

    Returns:
      The :class:`Faces` of the graph; nodes are the graph's compact node indices.

    Raises:
      ValueError: if no face wraps but N - M + L != 0 (a graph that does not span the cell,
        or a straight-line embedding that is not planar: branch vectors cross).
    """
    m = graph.num_edges
    n = graph.num_nodes
    i, j = graph.edges.T if m else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    origin = np.stack([i, j], axis=1).reshape(-1)
    shift = np.stack([graph.shifts, -graph.shifts], axis=1).reshape(-1, 2)
    b = graph.branch
    vec = np.stack([b, -b], axis=1).reshape(-1, 2)
    angle = np.arctan2(vec[:, 1], vec[:, 0])
    twin = np.arange(2 * m) ^ 1
    rotation = _rotation(origin, angle, n)
    inverse = np.empty_like(rotation)
    inverse[rotation] = np.arange(2 * m)
    nxt = inverse[twin]
    result, tail = _assemble_with_vertices(
        graph.box, graph.positions, origin, twin, nxt, rotation, shift
    )
    # A face walked with zero shift sum is a disk iff it is walked counter-clockwise (positive
    # area); the outside of a cluster that does not span the cell is walked clockwise. On such
    # a face the head of each half-edge is the tail of the next one in the same copy (on a
    # wrapping face the last one's is not, but its area is not used).
    head = tail[nxt]
    cross = tail[:, 0] * head[:, 1] - tail[:, 1] * head[:, 0]
    area = 0.5 * np.bincount(result.face, cross, minlength=result.num_faces)
    outside = (area <= 0) & ~np.any(result.shift_sum != 0, axis=1)
    if outside.any():
        result = Faces(**{**result.__dict__, "real": result.real & ~outside, "outside": outside})
    if result.cellular and n and n - m + result.num_faces != 0:
        raise ValueError(
            f"faces: N - M + L = {n} - {m} + {result.num_faces} = {n - m + result.num_faces} "
            "for a graph with no wrapping face (expected 0 on the torus): the graph does not "
            "span the cell, or branch vectors cross"
        )
    return result


def dual_faces(primal: Faces, particle_positions: np.ndarray | None = None) -> Faces:
    """The void graph (dual map): nodes are voids, faces are particles (paper Table 1).

    Dual half-edge ``h`` crosses primal half-edge ``h`` from its right face to its left face,
    so the dual face of a particle walks its contacts counter-clockwise and its valence is the
    coordination number n.

    Args:
      primal: a cellular :class:`Faces` of a contact graph.
      particle_positions: (N, 2) float, used as the "centroid" of each dual face (default: the
        primal node positions).

    Returns:
      The dual :class:`Faces` (``node_positions`` = void centroids).

    Raises:
      ValueError: if the primal map has a wrapping face (the dual is then not a map on the
        torus with disk faces).
    """
    if not primal.cellular:
        raise ValueError(
            f"dual_faces: {primal.wrapping_faces} face(s) wrap the torus; the void graph of a "
            "non-cellular embedding is not defined"
        )
    twin = primal.twin
    origin = primal.face[twin]
    shift = primal.offset[twin] - primal.offset - primal.shift
    nxt = primal.rotation
    rotation = np.empty_like(nxt)  # rotation^-1 = next o twin
    rotation[nxt[twin]] = np.arange(nxt.shape[0])
    result = _assemble(primal.box, primal.centroid, origin, twin, nxt, rotation, shift)
    if particle_positions is None:
        particle_positions = primal.node_positions
    # dual face f is the particle at the tail of primal half-edge h0 = its first half-edge; in
    # the dual face's reference copy that particle sits in cell offset[twin h0] - shift[h0]
    h0 = result.face_halfedges[result.face_ptr[:-1]]
    cell = primal.offset[twin[h0]] - primal.shift[h0]
    centre = np.asarray(particle_positions)[primal.origin[h0]] + cell @ primal.box.T
    return Faces(**{**result.__dict__, "centroid": centre})
