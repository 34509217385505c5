"""Rewards on the cell graph and the channel that maximises their sum (notes, section 5).

The reward of entering cell r from cell l is ``R = w1 P_R(r) + w2 dP(l, r) - w3 d(l, r)``:
``P_R`` credits an observation cell of a partially observed track, once per track and
channel (the first of its cells entered: how many cells a C-target is cut into depends on the
decomposition, not on the target); ``dP`` is the change of track coverage when this pursuer's
sensor moves from l's centroid to r's; ``d`` is the distance between the centroids (the
pursuer's own position stands for the start cell's). Along a channel the ``dP`` terms
telescope, so its reward is ``w1 |credited tracks| + w2 gain(last cell) - w3 length``.

:func:`best_channel` returns the simple path of maximum reward. It is a best-first
branch-and-bound over simple paths (A* with an admissible heuristic): the bound of a partial
path is the exact optimum of the relaxation in which cells may be revisited, computed once
for every (cell, credited set) state as a shortest path over the reversed product graph
(edge costs ``w3 d >= 0``; :func:`_bounds`: numpy rounds over all states, the values of a
multi-source Dijkstra to the bit). The search stops when no open path's bound exceeds the
best reward found, which is then the maximum, or after :data:`MAX_EXPANSIONS` paths expanded
(then the best found, not proven the maximum).
"""

import dataclasses
from dataclasses import dataclass
import heapq
import itertools
import math
from typing import Mapping, Sequence, TYPE_CHECKING, Union

import numpy as np
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry
from shapely.prepared import prep

if TYPE_CHECKING:
    import networkx as nx

    from mp_planner.decomposition import CellLinks

Graph = Union['nx.Graph', 'CellLinks']
"""A cell graph: a decomposition's links, or a networkx graph with the same attributes."""

MAX_CREDITED_TRACKS = 8
"""Tracks the search credits (the product graph has 2^m layers): with more, the first ones
by id; a channel that passes any other is credited for it too (:func:`best_channel`)."""
MAX_EXPANSIONS = 10_000
"""Partial paths the search expands at most: past them it returns the best channel found.

Simple paths are exponentially many and the bound (revisits allowed) is loose when many
tracks lie apart on a large map: a random-arrival scenario of 13 tracks on 808 cells took
6.7 million expansions (155 s) for one channel, the planner stuck in it. The shipped
scenarios (paper, paper_open) expand at most 7, the second-worst case of that run 4 038
(0.15 s). A count, not a time: the same channel in process and in the nodes, on any
machine."""


@dataclass(frozen=True)
class Weights:
    """The reward weights w1 (observation), w2 (coverage gain), w3 (distance)."""

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0


@dataclass(frozen=True)
class Channel:
    """A channel: the cells in order, the tracks it credits, its length and reward."""

    cells: tuple[int, ...]
    credited: frozenset
    length: float
    reward: float
    exact: bool = True
    """Whether the search proved it the maximum (False: it stopped at MAX_EXPANSIONS)."""


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def channel_reward(graph: Graph, cells: Sequence[int], start_xy: Sequence[float],
                   gain: Mapping[int, float], observe: Mapping[int, frozenset],
                   weights: Weights) -> float:
    """Return the reward of a channel as the sum of its arcs' rewards (eq. 19, no shortcut).

    ``gain[c]`` is P_S^k with this sensor at c's centroid minus P_S^k now (the start cell's
    gain is 0: the sensor is where it is); ``observe[c]`` the partially observed tracks whose
    C-target contains c.
    """
    total, seen = 0.0, set()
    prev_xy, prev_gain = start_xy, 0.0
    for c in cells[1:]:
        xy = graph.nodes[c]['centroid']
        new = set(observe.get(c, frozenset())) - seen
        seen |= new
        total += weights.w1 * len(new) + weights.w2 * (gain[c] - prev_gain) \
            - weights.w3 * _distance(prev_xy, xy)
        prev_xy, prev_gain = xy, gain[c]
    return total


class CellGraph:
    """A cell graph as :func:`best_channel` reads it: plain dicts, lists and arrays.

    Made once per graph by :func:`cell_graph` (the graph must not change afterwards): the
    planner searches the same graph for every pursuer and replan, and reading the graph's
    nested dicts (or networkx's views) each time costs more than the search on small graphs.
    """

    def __init__(self, graph: Graph):
        self.centroid = {c: graph.nodes[c]['centroid'] for c in graph.nodes}
        xy = self.centroid
        # (neighbour, centroid distance) in the graph's order: the search's tie-break.
        self.arcs: dict[int, list[tuple[int, float]]] = {
            c: [(n, data['distance'] if 'distance' in data else _distance(xy[c], xy[n]))
                for n, data in graph.adj[c].items()] for c in graph.nodes}
        self._components: dict[int, _Component] = {}

    def component(self, start: int) -> '_Component':
        """Return the connected component of ``start`` (made on first use)."""
        if start not in self._components:
            seen, todo = {start}, [start]
            while todo:
                for n, _ in self.arcs[todo.pop()]:
                    if n not in seen:
                        seen.add(n)
                        todo.append(n)
            comp = _Component(self, sorted(seen))
            for c in comp.cells:
                self._components[c] = comp
        return self._components[start]


class _Component:
    """A component's cells and its arcs as arrays, grouped by the cell they enter."""

    def __init__(self, graph: CellGraph, cells: list[int]):
        self.cells = cells
        self.at = {c: i for i, c in enumerate(cells)}
        src, dst, dist = [], [], []
        for c2 in cells:
            for c, d in graph.arcs[c2]:
                src.append(self.at[c2])
                dst.append(self.at[c])
                dist.append(d)
        order = np.argsort(np.array(dst, dtype=np.intp), kind='stable')
        self.src = np.array(src, dtype=np.intp)[order]
        self.dst = np.array(dst, dtype=np.intp)[order]
        self.dist = np.array(dist, dtype=float)[order]
        # The pursuers planned on these cells share _labels' relaxations (by cell mask).
        self.relaxations: dict = {}


def cell_graph(graph: Graph) -> CellGraph:
    """Return ``graph`` prepared for :func:`best_channel` (to keep while it does not change)."""
    return CellGraph(graph)


def _relaxations(src: np.ndarray, dst: np.ndarray, cell_mask: np.ndarray, layers: int,
                 start: int | None = None) -> tuple:
    """Return :func:`_labels`'s relaxations: one per (arc, layer of its dst solved).

    ``(into, read, arc, first)``: the flat state each relaxes and the one it reads,
    grouped by the state relaxed (one reduceat), and where each group starts. With
    ``start``, only the states of cell ``start`` that are not solved otherwise (those
    groups are apart from the others': the same members in the same order).
    """
    if start is None:
        wanted = (np.arange(layers)[None, :] & cell_mask[:, None]) == cell_mask[:, None]
        arc, layer = np.nonzero(wanted[dst])
        into = dst[arc] * layers + layer
        order = np.argsort(into, kind='stable')
        arc, layer, into = arc[order], layer[order], into[order]
    else:
        # The arcs into ``start`` (dst is sorted), layer by layer: the stable order.
        lo, hi = np.searchsorted(dst, [start, start + 1])
        own = cell_mask[start]
        extra = np.flatnonzero((np.arange(layers) & own) != own)
        arc = np.tile(np.arange(lo, hi), len(extra))
        layer = np.repeat(extra, hi - lo)
        into = start * layers + layer
    read_cell = src[arc]
    read = read_cell * layers + (layer | cell_mask[read_cell])
    first = np.flatnonzero(np.concatenate([[True], into[1:] != into[:-1]])) if len(into) \
        else np.zeros(0, np.intp)
    return into, read, arc, first


def _labels(src: np.ndarray, dst: np.ndarray, step: np.ndarray, cell_mask: np.ndarray,
            gains: np.ndarray, ones: list[int], w1: float, w2: float,
            start: int | None = None, cache: dict | None = None) -> np.ndarray:
    """Return the label (cells, credited sets) of the states a search reads: minus the bound.

    ``src, dst, step`` are the arcs of the reversed product graph's cells (grouped by
    ``dst``) and their costs ``w3 d``. The label of (c, m) is the minimum over walks from
    (c, m) to a state (t, M) of ``-(w1 |M| + w2 g[t]) + w3 dist``, entering a cell adding its
    tracks: the least solution of ``label(c, m) = min(terminal, label(n, m | mask[n]) + w3
    d)``, found by Bellman-Ford rounds over all states at once, each round relaxing only the
    arcs that read a state whose label changed in the previous one (an arc whose state is
    unchanged offers what it offered before). Every value is a sum along one walk, added in
    the order a Dijkstra search adds it (from the walk's end, ``label + w3 d``), and the
    minimum over walks is one (the greatest solution below the terminal values; zero-cost
    cycles admit others): these are that search's labels to the bit, for inputs without NaN
    (the weights and gains the planner gives are finite).
    Only the states that hold their cell's tracks (``m & mask == mask``) are solved, and
    every state of cell ``start`` (the search begins at (start, 0)); the others keep their
    terminal value (no walk is in them, no label reads them). ``cache`` (a dict kept with
    ``src, dst``) keeps the relaxations of each ``cell_mask`` between calls.
    """
    layers = len(ones)
    label = -(w1 * np.array(ones, dtype=float)[None, :] + w2 * gains[:, None])
    if not len(src):
        return label
    key = (layers, cell_mask.tobytes())
    plan = None if cache is None else cache.get(key)
    if plan is None:
        plan = _relaxations(src, dst, cell_mask, layers)
        if cache is not None:
            if len(cache) >= 8:  # masks of other tracks: keep a few
                cache.clear()
            cache[key] = plan
    into, read, arc, first = plan
    if start is not None:
        more = _relaxations(src, dst, cell_mask, layers, start)
        if len(more[0]):
            first = np.concatenate([first, more[3] + len(into)])
            into, read, arc = (np.concatenate([x, y]) for x, y in zip((into, read, arc), more))
    cost_step = step[arc]
    flat = label.reshape(-1)
    # The first round relaxes every arc: its groups are known.
    cost = flat.take(read) + cost_step
    targets = into[first]
    while True:
        best = np.minimum.reduceat(cost, first)
        lower = best < flat.take(targets)
        hit = targets[lower]
        flat[hit] = best[lower]
        # Only the arcs that read a state lowered in this round can lower another.
        changed = np.zeros(len(flat), bool)
        changed[hit] = True
        act = np.flatnonzero(changed.take(read))
        if not len(act):
            return label
        cost = flat.take(read.take(act)) + cost_step.take(act)
        targets = into.take(act)
        first = np.flatnonzero(np.concatenate([[True], targets[1:] != targets[:-1]]))
        targets = targets.take(first)


def _bounds(cells: list, nbrs: Mapping[int, list], mask: Mapping[int, int],
            g: Mapping[int, float], ones: list[int], w1: float, w2: float, w3: float,
            start: int | None = None) -> list[list[float]]:
    """Return, per cell of ``cells``, :func:`_labels` of every credited set (indexed by m).

    ``nbrs[c]`` are c's ``(neighbour, arc length)``, ``mask[c]`` its tracks' bits; every
    state of cell ``start`` is solved.
    """
    at = {c: i for i, c in enumerate(cells)}
    src = [at[c2] for c2 in cells for _ in nbrs[c2]]
    dst = [at[c] for c2 in cells for c, _ in nbrs[c2]]
    step = [w3 * d for c2 in cells for _, d in nbrs[c2]]
    order = np.argsort(np.array(dst, dtype=np.intp), kind='stable')
    return _labels(np.array(src, dtype=np.intp)[order], np.array(dst, dtype=np.intp)[order],
                   np.array(step, dtype=float)[order],
                   np.array([mask[c] for c in cells], dtype=np.int64),
                   np.array([g[c] for c in cells], dtype=float), ones, w1, w2,
                   None if start is None else at[start]).tolist()


def best_channel(graph: Graph, start: int, start_xy: Sequence[float],
                 gain: Mapping[int, float], observe: Mapping[int, frozenset],
                 weights: Weights, prepared: CellGraph | None = None,
                 max_expansions: int = MAX_EXPANSIONS) -> Channel:
    """Return the simple path from ``start`` of maximum reward (see the module doc).

    ``prepared`` is :func:`cell_graph` of ``graph``, for callers that search it often. With
    more than :data:`MAX_CREDITED_TRACKS` tracks observed, the path is the best for the first
    ones' credit (by id); every other track it passes is credited too, so its reward is
    still :func:`channel_reward` of its cells. Past ``max_expansions`` partial paths
    expanded, the best channel found so far is returned, with ``exact`` False.
    """
    if weights.w3 < 0.0:
        raise ValueError(f'w3 must be >= 0 (the bounds need arc costs >= 0), got {weights.w3}')
    prepared = cell_graph(graph) if prepared is None else prepared
    comp = prepared.component(start)
    component = comp.cells
    every = sorted(set().union(*observe.values()) if observe else set())
    tracks = every[:MAX_CREDITED_TRACKS]
    bit = {j: 1 << i for i, j in enumerate(tracks)}
    mask = dict.fromkeys(component, 0)
    of_set: dict = {}  # many cells hold the same tracks
    for c, seen in observe.items():
        if seen and c in mask:
            key = seen if isinstance(seen, frozenset) else frozenset(seen)
            if key not in of_set:
                of_set[key] = sum(bit[j] for j in seen if j in bit)
            mask[c] = of_set[key]
    xy = prepared.centroid
    xy_start = tuple(start_xy)
    w1, w2, w3 = weights.w1, weights.w2, weights.w3
    g = {c: (0.0 if c == start else gain[c]) for c in component}

    # From the start cell an arc is measured from the pursuer, not the centroid (the arcs
    # into the start cell too, for the bounds; the search never enters it again).
    arcs = prepared.arcs
    from_start = [(n, _distance(xy_start, xy[n])) for n, _ in arcs[start]]
    i_start = comp.at[start]
    dist = comp.dist.copy()
    for p in np.flatnonzero((comp.src == i_start) | (comp.dst == i_start)).tolist():
        other = comp.dst[p] if comp.src[p] == i_start else comp.src[p]
        dist[p] = _distance(xy_start, xy[component[other]])

    full = (1 << len(tracks)) - 1
    ones = [bin(m).count('1') for m in range(full + 1)]
    rows = _labels(comp.src, comp.dst, w3 * dist,
                   np.array([mask[c] for c in component], dtype=np.int64),
                   np.array([g[c] for c in component], dtype=float), ones, w1, w2,
                   i_start, comp.relaxations).tolist()
    row = dict(zip(component, rows))

    def terminal(c: int, m: int) -> float:
        return w1 * ones[m] + w2 * g[c]

    best = Channel((start,), frozenset(), 0.0, w2 * g[start])
    tie = itertools.count()
    open_paths = [(row[start][0], 0, next(tie), (start,), 0, 0.0)]
    expanded = 0
    while open_paths:
        neg_bound, _, _, path, m, length = heapq.heappop(open_paths)
        if -neg_bound <= best.reward + 1e-12:
            break
        expanded += 1
        if expanded > max_expansions:
            best = dataclasses.replace(best, exact=False)
            break
        last = path[-1]
        for n, d in (from_start if last == start else arcs[last]):
            if n in path:
                continue
            m2 = m | mask[n]
            l2 = length + d
            value = terminal(n, m2) - w3 * l2
            if value > best.reward + 1e-12:
                best = Channel(path + (n,), frozenset(j for j in tracks if m2 & bit[j]), l2,
                               value)
            bound = -row[n][m2] - w3 * l2
            if bound > best.reward + 1e-12:
                # Deeper paths first among equal bounds: with w3 = 0 all bounds tie.
                heapq.heappush(open_paths, (-bound, -len(path), next(tie), path + (n,), m2,
                                            l2))
    if len(every) > len(tracks):
        passed = set().union(*(observe.get(c, ()) for c in best.cells[1:])) - set(tracks)
        if passed:
            best = dataclasses.replace(best, credited=best.credited | passed,
                                       reward=best.reward + w1 * len(passed))
    return best


def channel_waypoints(graph: Graph, cells: Sequence[int]) -> list[tuple[float, float]]:
    """Return the waypoints of a channel: each shared edge's midpoint, then the last centroid.

    Consecutive waypoints lie on the boundary of one convex cell (or at its centroid), so
    the segments between them never leave the cells, that is the free space.
    """
    out = [tuple(graph.edges[a, b]['midpoint']) for a, b in zip(cells, cells[1:])]
    if len(cells) > 1:
        out.append(tuple(graph.nodes[cells[-1]]['centroid']))
    return out


def smooth_waypoints(free: BaseGeometry, start_xy: Sequence[float],
                     waypoints: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """Return the waypoints with every corner cut that stays inside ``free``.

    Greedy line of sight: from each point, jump to the farthest later waypoint whose segment
    lies in the free space. Midpoints of tall trapezoids' sides make long zig-zags; this
    keeps the same channel (and its last point) and is collision-free by construction.
    """
    pts = [tuple(start_xy), *[tuple(p) for p in waypoints]]
    if len(pts) <= 2:
        return [tuple(p) for p in waypoints]
    region = prep(free)
    out, i = [], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not region.covers(LineString([pts[i], pts[j]])):
            j -= 1
        out.append(pts[j])
        i = j
    return out
