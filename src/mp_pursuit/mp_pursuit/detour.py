"""Going around obstacles: shortest collision-free route in a static free space.

A visibility graph: the free space's boundary vertices, joined where the straight segment
between them stays in the free space. The map is static, so the vertex graph is built once;
a query only joins the start and the goal to the vertices they see, then runs Dijkstra
(networkx). The route is a shortest path among polygonal obstacles (Lozano-Perez and
Wesley), so it needs no smoothing.
"""

from typing import Optional, Sequence

import networkx as nx
import shapely
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry
from shapely.prepared import prep


class DetourPlanner:
    """Routes in one free space (a polygon or multipolygon with holes)."""

    def __init__(self, free: BaseGeometry):
        self._free = prep(free)
        self._vertices = [tuple(c) for c in shapely.get_coordinates(free.boundary)]
        self._vertices = list(dict.fromkeys(self._vertices))
        self._graph = nx.Graph()
        for i, p in enumerate(self._vertices):
            self._graph.add_node(i)
            for j in range(i + 1, len(self._vertices)):
                q = self._vertices[j]
                if self._free.covers(LineString([p, q])):
                    self._graph.add_edge(i, j, weight=_dist(p, q))

    def route(self, start: Sequence[float], goal: Sequence[float]
              ) -> Optional[list[tuple[float, float]]]:
        """Return the waypoints from ``start`` to ``goal`` (goal last), or None."""
        start, goal = tuple(start), tuple(goal)
        if self._free.covers(LineString([start, goal])):
            return [goal]
        g = self._graph.copy()
        for name, p in (('start', start), ('goal', goal)):
            g.add_node(name)
            for i, v in enumerate(self._vertices):
                if self._free.covers(LineString([p, v])):
                    g.add_edge(name, i, weight=_dist(p, v))
        try:
            path = nx.shortest_path(g, 'start', 'goal', weight='weight')
        except nx.NetworkXNoPath:
            return None
        return [self._vertices[i] for i in path[1:-1]] + [goal]


def _dist(p: Sequence[float], q: Sequence[float]) -> float:
    return ((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2) ** 0.5
