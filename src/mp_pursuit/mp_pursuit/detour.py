"""Going around obstacles: shortest collision-free route in a static free space.

A visibility graph: the free space's boundary vertices, joined where the straight segment
between them stays in the free space. The map is static, so the vertex graph is built once;
a query only joins the start and the goal to the vertices they see (one vectorised
visibility test), then runs Dijkstra (scipy's, on a sparse matrix). The route is a shortest
path among polygonal obstacles (Lozano-Perez and Wesley), so it needs no smoothing. Other
robots are discs a query may give: segments that pass closer to one than its clearance are
not used (robots get no vertices of their own, so the route goes around them by the map's
vertices, or there is none).
"""

from typing import Optional, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
import shapely
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry
from shapely.prepared import prep

Disc = tuple[float, float, float]
"""(x, y, clearance): a segment must stay at least clearance from (x, y)."""


class DetourPlanner:
    """Routes in one free space (a polygon or multipolygon with holes)."""

    def __init__(self, free: BaseGeometry):
        self._free = prep(free)
        self._geom = free
        shapely.prepare(self._geom)  # for the vectorised predicates below
        self._vertices = [tuple(c) for c in shapely.get_coordinates(free.boundary)]
        self._vertices = list(dict.fromkeys(self._vertices))
        xy = np.array(self._vertices, dtype=float).reshape(-1, 2)
        n = len(xy)
        i, j = np.triu_indices(n, k=1)
        # Every vertex pair at once (shapely's vectorised predicate on a prepared geometry).
        seen = self._covers(xy[i], xy[j]) if n > 1 else np.zeros(0, dtype=bool)
        self._edges = np.stack([i[seen], j[seen]], axis=1).astype(int).reshape(-1, 2)
        self._xy = xy
        self._length = np.hypot(*(xy[self._edges[:, 1]] - xy[self._edges[:, 0]]).T)

    def _covers(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return, per segment a-b, whether it stays in the free space."""
        if not len(a):
            return np.zeros(0, dtype=bool)
        return shapely.covers(self._geom, shapely.linestrings(np.stack([a, b], axis=1)))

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
        if self._free.covers(LineString([start, goal])) and \
                _clear(np.array([start]), np.array([goal]), direct).all():
            return [goal]
        n = len(self._vertices)
        ok = _clear(self._xy[self._edges[:, 0]], self._xy[self._edges[:, 1]], discs)
        rows, cols, weights = [self._edges[ok, 0]], [self._edges[ok, 1]], [self._length[ok]]
        for node, p, own in ((n, start, first), (n + 1, goal, last)):
            ends = self._xy
            here = np.repeat([p], n, axis=0)
            seen = self._covers(here, ends) & _clear(here, ends, own)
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


def _relaxed(discs: np.ndarray, p: Sequence[float]) -> np.ndarray:
    """Return the discs with each clearance cut to the distance of ``p`` from its centre."""
    out = discs.copy()
    out[:, 2] = np.minimum(discs[:, 2], np.hypot(discs[:, 0] - p[0], discs[:, 1] - p[1]) - 1e-9)
    return out


def _clear(a: np.ndarray, b: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Return, per segment a-b, whether it keeps every disc's clearance from its centre."""
    if not len(discs) or not len(a):
        return np.ones(len(a), dtype=bool)
    d = b - a  # (S, 2)
    rel = discs[None, :, :2] - a[:, None, :]  # (S, D, 2)
    dd = np.einsum('sj,sj->s', d, d)[:, None]
    t = np.clip(np.einsum('sdj,sj->sd', rel, d) / np.maximum(dd, 1e-300), 0.0, 1.0)
    closest = a[:, None, :] + t[..., None] * d[:, None, :]
    dist = np.hypot(*(closest - discs[None, :, :2]).transpose(2, 0, 1))
    return np.all(dist >= discs[None, :, 2], axis=1)
