"""Going around obstacles: shortest collision-free route in a static free space.

A visibility graph: the free space's boundary vertices, joined where the straight segment
between them stays in the free space. The map is static, so the vertex graph is built once;
a query only joins the start and the goal to the vertices they see, then runs Dijkstra
(networkx). The route is a shortest path among polygonal obstacles (Lozano-Perez and
Wesley), so it needs no smoothing. Other robots are discs a query may give: segments that
pass closer to one than its clearance are not used (robots get no vertices of their own,
so the route goes around them by the map's vertices, or there is none).
"""

from typing import Optional, Sequence

import networkx as nx
import numpy as np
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
        self._vertices = [tuple(c) for c in shapely.get_coordinates(free.boundary)]
        self._vertices = list(dict.fromkeys(self._vertices))
        edges = []
        for i, p in enumerate(self._vertices):
            for j in range(i + 1, len(self._vertices)):
                if self._free.covers(LineString([p, self._vertices[j]])):
                    edges.append((i, j))
        self._edges = np.array(edges, dtype=int).reshape(-1, 2)
        xy = np.array(self._vertices, dtype=float).reshape(-1, 2)
        self._xy = xy
        self._length = np.hypot(*(xy[self._edges[:, 1]] - xy[self._edges[:, 0]]).T)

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
        g = nx.Graph()
        g.add_nodes_from(range(len(self._vertices)))
        ok = _clear(self._xy[self._edges[:, 0]], self._xy[self._edges[:, 1]], discs)
        g.add_weighted_edges_from((int(i), int(j), float(w)) for (i, j), w in
                                  zip(self._edges[ok], self._length[ok]))
        for name, p, own in (('start', start, first), ('goal', goal, last)):
            g.add_node(name)
            seen = [i for i, v in enumerate(self._vertices)
                    if self._free.covers(LineString([p, v]))]
            if not seen:
                continue
            ends = self._xy[seen]
            clear = _clear(np.repeat([p], len(seen), axis=0), ends, own)
            for i, v, c in zip(seen, ends, clear):
                if c:
                    g.add_edge(name, i, weight=float(np.hypot(*(v - p))))
        try:
            path = nx.shortest_path(g, 'start', 'goal', weight='weight')
        except nx.NetworkXNoPath:
            return None
        return [self._vertices[i] for i in path[1:-1]] + [goal]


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
