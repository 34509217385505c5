"""Going around obstacles: shortest collision-free route in a static free space.

A visibility graph: the free space's boundary vertices, joined where the straight segment
between them stays in the free space. The map is static, so the vertex graph is built once;
a query only joins the start and the goal to the vertices they see (one vectorised
visibility test), then searches it (:func:`shortest_path`: A*, the straight line to the
goal its heuristic). The route is a shortest
path among polygonal obstacles (Lozano-Perez and Wesley), so it needs no smoothing. Other
robots are discs a query may give: segments that pass closer to one than its clearance are
not used (robots get no vertices of their own, so the route goes around them by the map's
vertices, or there is none).

GEOS's ``covers`` of a segment that ends on the boundary (every segment to a vertex) takes
its slow path (a full relate), a few microseconds a segment. A segment to a vertex is
decided first by orientations whose sign is certain (:class:`_Boundary`): one that properly
crosses an edge leaves the free space; one that meets no edge but at its vertex's two, and
leaves the vertex into the free side of its corner, stays in it. GEOS judges only the
others (touching, collinear, doubtful), so the answers are GEOS's own.
"""

from collections import OrderedDict
import heapq
import math
import threading
from typing import Optional, Sequence

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

Disc = tuple[float, float, float]
"""(x, y, clearance): a segment must stay at least clearance from (x, y)."""


_SHARED: OrderedDict = OrderedDict()
"""Recently built planners by their free space's WKB: the pursuers of one run in one process
(the runner, a benchmark's job) with the same platform radius have equal free spaces, and a
planner is not changed by its queries."""
_SHARED_SIZE = 8
_SHARED_LOCK = threading.Lock()


def shared_planner(free: BaseGeometry) -> 'DetourPlanner':
    """Return a :class:`DetourPlanner` of ``free``, the one already built for an equal one."""
    key = shapely.to_wkb(free)
    with _SHARED_LOCK:
        hit = _SHARED.get(key)
        if hit is not None:
            _SHARED.move_to_end(key)
            return hit
    planner = DetourPlanner(free)
    with _SHARED_LOCK:
        planner = _SHARED.setdefault(key, planner)  # one built meanwhile by another thread
        while len(_SHARED) > _SHARED_SIZE:
            _SHARED.popitem(last=False)
    return planner


class DetourPlanner:
    """Routes in one free space (a polygon or multipolygon with holes)."""

    def __init__(self, free: BaseGeometry):
        self._geom = free
        shapely.prepare(self._geom)  # for the vectorised predicates below
        self._rings = _boundary_rings(free) if _crossing_decides(free) else None
        self._vertices = [tuple(c) for c in shapely.get_coordinates(free.boundary)]
        self._vertices = list(dict.fromkeys(self._vertices))
        xy = np.array(self._vertices, dtype=float).reshape(-1, 2)
        self._boundary = None if self._rings is None else _Boundary(free, xy, self._rings[1])
        n = len(xy)
        i, j = np.triu_indices(n, k=1)
        # Every vertex pair at once (shapely's vectorised predicate on a prepared geometry).
        seen = self._covers(xy[i], xy[j], i, j) if n > 1 else np.zeros(0, dtype=bool)
        self._edges = np.stack([i[seen], j[seen]], axis=1).astype(int).reshape(-1, 2)
        self._xy = xy
        self._ends = xy[self._edges[:, 0]], xy[self._edges[:, 1]]
        self._boxes = np.minimum(*self._ends), np.maximum(*self._ends)
        self._length = np.hypot(*(self._ends[1] - self._ends[0]).T)
        # Each vertex's edges as (other end, length, edge), for the search's inner loop.
        self._adjacent: list[list[tuple[int, float, int]]] = [[] for _ in range(n)]
        for e, ((a, b), length) in enumerate(zip(self._edges.tolist(), self._length.tolist())):
            self._adjacent[a].append((b, length, e))
            self._adjacent[b].append((a, length, e))

    def _covers(self, a: np.ndarray, b: np.ndarray, ia: Optional[np.ndarray] = None,
                ib: Optional[np.ndarray] = None) -> np.ndarray:
        """Return, per segment a-b, whether it stays in the free space.

        ``ib`` (and ``ia``) are the graph vertices b (a) are, when they are.
        """
        out = np.zeros(len(a), dtype=bool)
        if not len(a):
            return out
        # A segment crossing the boundary cannot stay inside: GEOS judges only the others.
        if self._boundary is not None and ib is not None:
            ask = np.zeros(len(a), dtype=bool)
            for s in range(0, len(a), 1024):  # (S, edges) arrays: a bounded size
                cut = slice(s, s + 1024)
                leaves, stays = self._boundary.decide(
                    a[cut], b[cut], None if ia is None else ia[cut], ib[cut])
                out[cut], ask[cut] = stays, ~(leaves | stays)
        elif self._rings is not None:
            ask = ~proper_crossings(a, b, *self._rings)
        else:
            ask = np.ones(len(a), dtype=bool)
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
        # A segment the free space covers has both ends in it: an end outside (a goal in an
        # obstacle, as an interception point may be) has no leg, so no route. One point test
        # instead of a search that finds none; the answer is the same.
        if not shapely.covers(self._geom, shapely.points([start, goal])).all():
            return None
        discs = np.array(blocked, dtype=float).reshape(-1, 3)
        first, last = _relaxed(discs, start), _relaxed(discs, goal)
        direct = np.minimum(first, last)
        a, b = np.array([start]), np.array([goal])
        if _clear(a, b, direct).all() and self._covers(a, b)[0]:
            return [goal]
        ok = _clear(*self._ends, discs, self._boxes).tolist()
        legs = []  # the vertices the start and the goal see, and the lengths to them
        for p, own in ((start, first), (goal, last)):
            here = np.repeat([p], len(self._xy), axis=0)
            seen = _clear(here, self._xy, own)
            idx = np.flatnonzero(seen)
            seen[idx] = self._covers(here[idx], self._xy[idx], None, idx)
            idx = np.flatnonzero(seen)
            # At least 1e-12 (a start or goal on a vertex): the lengths of routes before the
            # search replaced scipy's sparse graphs, which hold no zero weight.
            lengths = np.maximum(np.hypot(*(self._xy[idx] - np.asarray(p)).T), 1e-12)
            legs.append(dict(zip(idx.tolist(), lengths.tolist())))
        # The heuristic is the same hypot as a last leg: the straight line to the goal.
        to_goal = np.hypot(self._xy[:, 0] - goal[0], self._xy[:, 1] - goal[1]).tolist()
        path = shortest_path(self._adjacent, ok, legs[0], legs[1], to_goal)
        if path is None:
            return None
        return [self._vertices[v] for v in path] + [goal]


def shortest_path(adjacent: Sequence[Sequence[tuple[int, float, int]]], usable: Sequence[bool],
                  first: dict[int, float], last: dict[int, float],
                  to_goal: Sequence[float]) -> Optional[list[int]]:
    """Return the vertices of a shortest start-goal path (start and goal left out), or None.

    ``adjacent[v]`` are vertex v's edges ``(u, length, e)``, used where ``usable[e]``;
    ``first`` the lengths from the start to the vertices it sees, ``last`` from the vertices
    that see the goal to it; ``to_goal[v]`` the straight-line distance from v to the goal,
    A*'s heuristic: never more than a path's length, so the first path to reach the goal
    is a shortest one (to rounding; a vertex is searched again if a shorter way to it is
    found after, which a heuristic consistent but for rounding may need). Of routes of
    exactly equal length (a symmetric map) it takes the one the heap's order (length bound,
    length, vertex) meets first: always the same, not always the one scipy's Dijkstra,
    which this search replaced, took.
    """
    goal = -1
    dist = dict(first)
    came: dict[int, int] = dict.fromkeys(first, -2)  # -2: the start
    heap = [(d + to_goal[v], d, v) for v, d in first.items()]
    heapq.heapify(heap)
    inf = math.inf
    while heap:
        _, d, v = heapq.heappop(heap)
        if v == goal:
            break
        if d > dist.get(v, inf):
            continue  # reached since by a shorter way
        leg = last.get(v)
        if leg is not None and d + leg < dist.get(goal, inf):
            dist[goal] = d + leg
            came[goal] = v
            heapq.heappush(heap, (d + leg, d + leg, goal))
        for u, length, e in adjacent[v]:
            du = d + length
            if du < dist.get(u, inf) and usable[e]:
                dist[u] = du
                came[u] = v
                heapq.heappush(heap, (du + to_goal[u], du, u))
    else:
        return None
    path, v = [], came[goal]
    while v != -2:
        path.append(v)
        v = came[v]
    return path[::-1]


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


class _Boundary:
    """The free space's boundary edges, and what a segment to one of its vertices does.

    Orientations are certain beyond ``tol`` (:func:`_boundary_rings`); a doubt leaves the
    segment to GEOS. A vertex occurring once on the boundary has a corner: the free side
    between its edges (the free space on their left, each ring walked so), convex or
    reflex; other vertices (where rings meet, straight or repeated points) have none.
    """

    def __init__(self, free: BaseGeometry, vertices: np.ndarray, tol: float):
        self.tol = tol
        walls = []
        for part in getattr(free, 'geoms', [free]):
            for k, ring in enumerate([part.exterior, *part.interiors]):
                xy = shapely.get_coordinates(ring)[:-1]
                # Walk each ring with the free space on its left: shells CCW, holes CW.
                walls.append(xy if ring.is_ccw == (k == 0) else xy[::-1])
        w = np.concatenate(walls).reshape(-1, 2)
        nxt = np.concatenate([np.roll(np.arange(len(x)), -1) + off for x, off in
                              zip(walls, np.cumsum([0] + [len(x) for x in walls])[:-1])])
        prv = np.empty_like(nxt)
        prv[nxt] = np.arange(len(nxt))
        self.w, self.nxt = w, nxt  # edge e runs from w[e] to w[nxt[e]]
        self.edge = w[nxt] - w
        # Each graph vertex's side of every edge's line.
        det = self.edge[None, :, 0] * (vertices[:, None, 1] - w[None, :, 1]) - \
            self.edge[None, :, 1] * (vertices[:, None, 0] - w[None, :, 0])
        self.left, self.right = det > tol, det < -tol
        # Its corner: the edges leaving it (out) and reaching it (in), their directions.
        where: dict[tuple[float, float], list[int]] = {}
        for k, c in enumerate(map(tuple, w.tolist())):
            where.setdefault(c, []).append(k)
        at = np.array([where.get(tuple(v), [-1, -1])[0] if len(where.get(tuple(v), [])) == 1
                       else -1 for v in vertices.tolist()], dtype=int).reshape(-1)
        k = np.maximum(at, 0)
        self.out, self.into = k, prv[k]
        self.ahead = w[nxt[k]] - vertices  # along the edge leaving it
        self.back = w[prv[k]] - vertices  # back along the edge reaching it
        # (v - before) x (after - v): a left turn is a convex corner.
        turn = self.back[:, 1] * self.ahead[:, 0] - self.back[:, 0] * self.ahead[:, 1]
        self.convex = turn > tol
        self.corner = (at >= 0) & (np.abs(turn) > tol)

    def decide(self, a: np.ndarray, b: np.ndarray, ia: Optional[np.ndarray],
               ib: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return whether each segment a-b surely leaves / surely stays in the free space.

        b is the graph vertex ``ib`` (a is ``ia``'s, if given); neither: GEOS must tell.
        """
        tol, w = self.tol, self.w
        ax, ay = a[:, 0:1], a[:, 1:2]
        det = self.edge[:, 0] * (ay - w[:, 1]) - self.edge[:, 1] * (ax - w[:, 0])
        a_left, a_right = det > tol, det < -tol
        b_left, b_right = self.left[ib], self.right[ib]
        dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay
        det = dx * (w[:, 1] - ay) - dy * (w[:, 0] - ax)
        s_left, s_right = det > tol, det < -tol  # each boundary vertex's side of a-b
        e_left, e_right = s_left[:, self.nxt], s_right[:, self.nxt]  # (edge ends)
        leaves = np.any(((a_left & b_right) | (a_right & b_left)) &
                        ((s_left & e_right) | (s_right & e_left)), axis=1)
        apart = (a_left & b_left) | (a_right & b_right) | (s_left & e_left) | \
            (s_right & e_right)
        rows = np.arange(len(a))
        apart[rows, self.out[ib]] = apart[rows, self.into[ib]] = True
        stays = self._inward(ib, a - b)
        if ia is not None:
            apart[rows, self.out[ia]] = apart[rows, self.into[ia]] = True
            stays &= self._inward(ia, b - a)
        return leaves, stays & ~leaves & np.all(apart, axis=1)

    def _inward(self, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Return whether direction d (S, 2) leaves vertex v into its corner's free side.

        Strictly: along neither edge.
        """
        u, back, tol = self.ahead[v], self.back[v], self.tol
        # Left of the edge ahead, and right of the edge back (its reverse).
        after = u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0] > tol
        before = d[:, 0] * back[:, 1] - d[:, 1] * back[:, 0] > tol
        return self.corner[v] & np.where(self.convex[v], after & before, after | before)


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
