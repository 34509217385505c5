"""Going around obstacles: shortest collision-free route in a static free space.

A visibility graph: the free space's boundary vertices, joined where the straight segment
between them stays in the free space. The map is static, so the vertex graph is built once;
a query only joins the start and the goal to the vertices they see (one vectorised
visibility test), then runs Dijkstra (scipy's, on a sparse matrix). The route is a shortest
path among polygonal obstacles (Lozano-Perez and Wesley), so it needs no smoothing. Other
robots are discs a query may give: segments that pass closer to one than its clearance are
not used (robots get no vertices of their own, so the route goes around them by the map's
vertices, or there is none).

GEOS's ``covers`` of a segment that ends on the boundary (every segment to a vertex) takes
its slow path (a full relate), and most segments of a query cross an obstacle: those are
told apart first by an exact-sign crossing test (:func:`proper_crossings`), so GEOS only
judges the few segments that may stay in the free space. The answers are GEOS's own.
"""

from typing import Optional, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
import shapely
from shapely.geometry.base import BaseGeometry

Disc = tuple[float, float, float]
"""(x, y, clearance): a segment must stay at least clearance from (x, y)."""


class DetourPlanner:
    """Routes in one free space (a polygon or multipolygon with holes)."""

    def __init__(self, free: BaseGeometry):
        self._geom = free
        shapely.prepare(self._geom)  # for the vectorised predicates below
        self._rings = _boundary_rings(free) if _crossing_decides(free) else None
        self._vertices = [tuple(c) for c in shapely.get_coordinates(free.boundary)]
        self._vertices = list(dict.fromkeys(self._vertices))
        xy = np.array(self._vertices, dtype=float).reshape(-1, 2)
        n = len(xy)
        i, j = np.triu_indices(n, k=1)
        # Every vertex pair at once (shapely's vectorised predicate on a prepared geometry).
        seen = self._covers(xy[i], xy[j]) if n > 1 else np.zeros(0, dtype=bool)
        self._edges = np.stack([i[seen], j[seen]], axis=1).astype(int).reshape(-1, 2)
        self._xy = xy
        self._ends = xy[self._edges[:, 0]], xy[self._edges[:, 1]]
        self._boxes = np.minimum(*self._ends), np.maximum(*self._ends)
        self._length = np.hypot(*(self._ends[1] - self._ends[0]).T)

    def _covers(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return, per segment a-b, whether it stays in the free space."""
        out = np.zeros(len(a), dtype=bool)
        if not len(a):
            return out
        # A segment crossing the boundary cannot stay inside: GEOS judges only the others.
        ask = np.ones(len(a), dtype=bool) if self._rings is None else \
            ~proper_crossings(a, b, *self._rings)
        if ask.any():
            out[ask] = shapely.covers(self._geom,
                                      shapely.linestrings(np.stack([a[ask], b[ask]], axis=1)))
        return out

    def route(self, start: Sequence[float], goal: Sequence[float],
              blocked: Sequence[Disc] = ()) -> Optional[list[tuple[float, float]]]:
        """Return the waypoints from ``start`` to ``goal`` (goal last), or None.

        A disc of ``blocked`` that already holds the start (or the goal) only keeps the
        first (last) leg from getting closer to its centre than the start (goal) is: the
        robot may back out, and a goal next to a robot stays reachable.
        """
        start, goal = tuple(map(float, start)), tuple(map(float, goal))
        discs = np.array(blocked, dtype=float).reshape(-1, 3)
        first, last = _relaxed(discs, start), _relaxed(discs, goal)
        direct = np.minimum(first, last)
        a, b = np.array([start]), np.array([goal])
        if _clear(a, b, direct).all() and self._covers(a, b)[0]:
            return [goal]
        n = len(self._vertices)
        ok = _clear(*self._ends, discs, self._boxes)
        rows, cols, weights = [self._edges[ok, 0]], [self._edges[ok, 1]], [self._length[ok]]
        for node, p, own in ((n, start, first), (n + 1, goal, last)):
            ends = self._xy
            here = np.repeat([p], n, axis=0)
            seen = _clear(here, ends, own)
            seen[seen] = self._covers(here[seen], ends[seen])
            idx = np.flatnonzero(seen)
            rows.append(np.full(len(idx), node))
            cols.append(idx)
            # A zero weight would be no edge at all in a sparse matrix: a start on a vertex.
            weights.append(np.maximum(np.hypot(*(self._xy[idx] - np.asarray(p)).T), 1e-12))
        graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                           shape=(n + 2, n + 2))
        dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
        if not np.isfinite(dist[n + 1]):
            return None
        path, node = [], pred[n + 1]
        while node != n:
            path.append(self._vertices[node])
            node = pred[node]
        return path[::-1] + [goal]


def _crossing_decides(free: BaseGeometry) -> bool:
    """Return whether a proper crossing of ``free``'s boundary means a segment leaves it.

    True of a valid polygon (a crossed edge has the outside on one side); a multipolygon also
    needs parts that do not touch (a segment could pass through a point where two meet).
    """
    if not free.is_valid or free.geom_type not in ('Polygon', 'MultiPolygon'):
        return False
    parts = list(getattr(free, 'geoms', [free]))
    return not any(p.intersects(q) for i, p in enumerate(parts) for q in parts[i + 1:])


Ring = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One boundary ring: its edges' ends a (E, 2) and b (E, 2), and its box's corners."""


def _boundary_rings(free: BaseGeometry) -> tuple[list[Ring], float]:
    """Return ``free``'s boundary rings and the orientation tolerance of its coordinates.

    The tolerance bounds the rounding of ``dx * ey - dy * ex`` for any two differences of
    coordinates within the boundary's box (at most 8 w^2 in size, w the largest
    coordinate), with a margin far above the 3.3e-16 relative bound of Shewchuk's filter.
    """
    rings = []
    for ring in shapely.get_parts(free.boundary):
        xy = shapely.get_coordinates(ring)
        rings.append((xy[:-1], xy[1:], xy.min(axis=0), xy.max(axis=0)))
    w = float(np.abs(shapely.get_coordinates(free)).max(initial=1.0))
    return rings, 1e-12 * 8.0 * w * w


def _sides(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, px: np.ndarray,
           py: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Return where p is certainly left of / right of the line o + s d (arrays broadcast)."""
    det = dx * (py - oy) - dy * (px - ox)
    return det > tol, det < -tol


def proper_crossings(p: np.ndarray, q: np.ndarray, rings: Sequence[Ring],
                     tol: float) -> np.ndarray:
    """Return, per segment p-q (S, 2), whether it certainly crosses an edge of ``rings``.

    A proper crossing: each segment's ends strictly on either side of the other's line, by
    orientations whose sign is beyond ``tol`` (touching, collinear or doubtful: False). Only
    the rings whose box meets a segment's box are tested against it (a crossing point lies
    in both boxes; the comparisons are exact).
    """
    out = np.zeros(len(p), dtype=bool)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    for a, b, ring_lo, ring_hi in rings:
        m = np.flatnonzero(np.all(lo <= ring_hi, axis=1) & np.all(hi >= ring_lo, axis=1))
        if not len(m):
            continue
        px, py, qx, qy = p[m, 0:1], p[m, 1:2], q[m, 0:1], q[m, 1:2]
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        ex, ey = bx - ax, by - ay
        p_left, p_right = _sides(ax, ay, ex, ey, px, py, tol)
        q_left, q_right = _sides(ax, ay, ex, ey, qx, qy, tol)
        dx, dy = qx - px, qy - py
        a_left, a_right = _sides(px, py, dx, dy, ax, ay, tol)
        b_left, b_right = _sides(px, py, dx, dy, bx, by, tol)
        cross = ((p_left & q_right) | (p_right & q_left)) & \
            ((a_left & b_right) | (a_right & b_left))
        out[m] |= cross.any(axis=1)
    return out


def _relaxed(discs: np.ndarray, p: Sequence[float]) -> np.ndarray:
    """Return the discs with each clearance cut to the distance of ``p`` from its centre."""
    out = discs.copy()
    out[:, 2] = np.minimum(discs[:, 2], np.hypot(discs[:, 0] - p[0], discs[:, 1] - p[1]) - 1e-9)
    return out


def _clear(a: np.ndarray, b: np.ndarray, discs: np.ndarray,
           boxes: Optional[tuple[np.ndarray, np.ndarray]] = None) -> np.ndarray:
    """Return, per segment a-b, whether it keeps every disc's clearance from its centre.

    ``boxes`` are the segments' boxes (``np.minimum(a, b), np.maximum(a, b)``) if known.
    """
    out = np.ones(len(a), dtype=bool)
    if not len(discs) or not len(a):
        return out
    lo, hi = (np.minimum(a, b), np.maximum(a, b)) if boxes is None else boxes
    # Only a segment whose box comes within a clearance of a centre can fail (exact
    # comparisons, with a margin for the rounding of the distance the others get).
    near = np.zeros(len(a), dtype=bool)
    for x, y, clearance in discs.tolist():
        reach = clearance + 1e-9
        near |= (lo[:, 0] <= x + reach) & (hi[:, 0] >= x - reach) & \
            (lo[:, 1] <= y + reach) & (hi[:, 1] >= y - reach)
    rows = np.flatnonzero(near)
    if len(rows):
        out[rows] = _clear_rows(a[rows], b[rows], discs)
    return out


def _clear_rows(a: np.ndarray, b: np.ndarray, discs: np.ndarray) -> np.ndarray:
    d = b - a  # (S, 2)
    rel = discs[None, :, :2] - a[:, None, :]  # (S, D, 2)
    dd = np.einsum('sj,sj->s', d, d)[:, None]
    t = np.clip(np.einsum('sdj,sj->sd', rel, d) / np.maximum(dd, 1e-300), 0.0, 1.0)
    closest = a[:, None, :] + t[..., None] * d[:, None, :]
    dist = np.hypot(*(closest - discs[None, :, :2]).transpose(2, 0, 1))
    return np.all(dist >= discs[None, :, 2], axis=1)
