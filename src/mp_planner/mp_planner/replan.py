"""One replan of the detection mode: every pursuer's maximum-reward channel.

C-targets depend on each sensor's radius, so the cells are decomposed once per distinct
radius and shared by the pursuers that have it (without tracks, once for all radii);
coverage gains are computed per pursuer for all cell centroids of its decomposition in one
batched call. A :class:`CellCache` keeps the decompositions (with their cells' heading
intervals and the graph as the channel search reads it) across calls: the coordinator plans
its pursuers one at a time, and between replans the hypotheses often do not change. It also
keeps each pursuer's last plans by everything they are computed from: in a run most replans
come on the 1 Hz cadence with no pursuer moved and the same hypotheses, and a plan is a
pure function of those inputs, so the one kept is the one that would be computed. A plan
holds its decomposition, so plans go when their decomposition leaves the cache: what the
cache holds stays bounded by its size (and the one decomposition without tracks).
"""

from collections import OrderedDict
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from shapely.geometry.base import BaseGeometry

from mp_msgs_py.hypothesis import TrackHypothesis  # noqa: F401 (the planner's input type)
from mp_planner.channel import (
    best_channel,
    cell_graph,
    CellGraph,
    Channel,
    channel_waypoints,
    smooth_waypoints,
    Weights,
)
from mp_planner.coverage import (
    coverage_now,
    end_ranks,
    gains_from_intervals,
    heading_intervals,
    perimeter_rule,
)
from mp_planner.cspace import hypothesis_c_target
from mp_planner.decomposition import decompose, Decomposition


@dataclass(frozen=True)
class PursuerState:
    """Where a pursuer in detection mode is, and its sensor's radius."""

    x: float
    y: float
    sensor_radius: float


@dataclass(frozen=True)
class DetectionPlan:
    """A pursuer's channel and the (smoothed, collision-free) waypoints that follow it."""

    pursuer: int
    channel: Channel
    waypoints: tuple[tuple[float, float], ...]
    decomposition: Decomposition


@dataclass(frozen=True, eq=False)
class _Cells:
    """What a replan keeps of one decomposition (a :class:`CellCache` entry)."""

    decomposition: Decomposition
    intervals: tuple  # (lo, hi) of the cells' centroids, from heading_intervals
    graph: CellGraph
    observe: dict  # cell index -> the tracks whose C-target holds it
    indices: list  # the cells' indices, in order


PLANS_PER_PURSUER = 4
"""How many of a pursuer's last plans a :class:`CellCache` keeps (a replan plans a pursuer
up to three times: for its committed track, then alone, then without what others claimed)."""


class CellCache:
    """The decomposition and cell heading intervals per (radius, hypotheses), last used kept.

    Valid for one free space, boundary and quadrature (one per planner): the key holds only
    what changes during a run. It holds ``size`` entries and the decomposition without
    C-targets (:meth:`bare`, the smallest). With ``size`` 0 it keeps nothing, plans included.
    """

    def __init__(self, size: int = 16):
        self._size = size
        self._entries: OrderedDict = OrderedDict()
        self.hits = self.misses = 0
        self._sensors: tuple = (None, None)
        self._ranks: OrderedDict = OrderedDict()
        self._plans: dict = {}
        self.plan_hits = 0
        self._bare = None

    def plans(self, movable: tuple, key, cells: frozenset, make):
        """Return the plans of ``movable`` for ``key`` (all of their inputs), made if new.

        ``cells`` are the keys of the decompositions the plans are made on (:meth:`get`).
        The last :data:`PLANS_PER_PURSUER` keys of each ``movable`` are kept, while those
        decompositions are.
        """
        if not self._size:
            return make()
        kept = self._plans.setdefault(movable, OrderedDict())
        if key in kept:
            self.plan_hits += 1
            kept.move_to_end(key)
            return list(kept[key][1])
        value = make()
        if cells <= self._entries.keys():  # (a plan on an entry already evicted: not kept)
            kept[key] = (cells, value)
            if len(kept) > PLANS_PER_PURSUER:
                kept.popitem(last=False)
        return list(value)

    def _evicted(self, cells_key) -> None:
        """Forget the plans made on the decomposition ``cells_key`` (it left the cache)."""
        for kept in self._plans.values():
            for key in [k for k, (cells, _) in kept.items() if cells_key in cells]:
                del kept[key]

    def sensors(self, key, make):
        """Return the sensors' intervals, coverage and moved tables for ``key``, made if new.

        One entry: the plans of one replan (one call per pursuer planned) share the
        sensors' positions, which change from a replan to the next. The moved tables
        (``moved`` of :func:`mp_planner.coverage.gains_from_intervals`) fill as pursuers
        are planned: a pursuer planned again on other cells reads its own once more.
        """
        if self._sensors[0] != key:
            self._sensors = (key, make())
            self._ranks.clear()
        return self._sensors[1]

    def ranks(self, key, make):
        """Return the end ranks of cells ``key`` among the current sensors', made if new.

        They hold for the sensors of the last :meth:`sensors` call (they go with it): the
        pursuers planned on the same cells in one replan share them.
        """
        value = self._ranks.get(key)
        if value is None:
            value = self._ranks[key] = make()
            if len(self._ranks) > self._size:
                self._ranks.popitem(last=False)
        return value

    def bare(self, make):
        """Return the decomposition without C-targets and its graph, made if new.

        Without tracks the cells do not depend on the sensor's radius: the pursuers of
        every radius planned with none (all claimed by others) share one decomposition.
        """
        if not self._size:
            return make()
        if self._bare is None:
            self._bare = make()
        return self._bare

    def get(self, key, make):
        """Return the entry for ``key``, made by ``make()`` when absent."""
        if key in self._entries:
            self.hits += 1
            self._entries.move_to_end(key)
            return self._entries[key]
        self.misses += 1
        value = self._entries[key] = make()
        if len(self._entries) > self._size:
            self._evicted(self._entries.popitem(last=False)[0])
        return value


def _cells_key(radius: float, tracks: Sequence[TrackHypothesis],
               panels_per_metre: float) -> tuple:
    """Return the :class:`CellCache` key of the cells for one sensor radius."""
    return float(radius), tuple(tracks), panels_per_metre


def plan_detection(boundary: np.ndarray, free: BaseGeometry,
                   pursuers: Sequence[PursuerState], tracks: Sequence[TrackHypothesis],
                   k: int, weights: Weights, movable: Sequence[int] | None = None,
                   panels_per_metre: float = 1.0,
                   cache: CellCache | None = None) -> list[DetectionPlan]:
    """Return the channel of each movable pursuer (all by default), others held in place.

    Gains are P_S^k with the pursuer's sensor at a cell's centroid and the other sensors
    where they are, minus P_S^k now. ``cache`` (for one ``free`` and ``boundary``) keeps the
    decompositions, and each pursuer's last plans, between calls.
    """
    if cache is None:
        cache = CellCache()
    movable = tuple(range(len(pursuers)) if movable is None else movable)
    tracks = tuple(tracks)
    key = (tuple(pursuers), tracks, k, weights, panels_per_metre)
    # The decompositions the plans are made on (the plans are kept while they are).
    cells = frozenset(_cells_key(pursuers[i].sensor_radius, tracks, panels_per_metre)
                      for i in movable)
    return cache.plans(movable, key, cells, lambda: _plan_detection(
        boundary, free, pursuers, tracks, k, weights, movable, panels_per_metre, cache))


def _decomposed(free: BaseGeometry, regions: Sequence[BaseGeometry] = ()
                ) -> tuple[Decomposition, CellGraph]:
    d = decompose(free, regions)
    return d, cell_graph(d.links)


def _plan_detection(boundary: np.ndarray, free: BaseGeometry,
                    pursuers: Sequence[PursuerState], tracks: Sequence[TrackHypothesis],
                    k: int, weights: Weights, movable: Sequence[int], panels_per_metre: float,
                    cache: CellCache) -> list[DetectionPlan]:
    centres = np.array([(p.x, p.y) for p in pursuers], dtype=float).reshape(-1, 2)
    radii = np.array([p.sensor_radius for p in pursuers], dtype=float)
    rule = perimeter_rule(boundary, panels_per_metre)

    def sensors():
        lo, hi = heading_intervals(boundary, rule, centres, radii)
        # (and each moved sensor's tables, which all the cells' gains share)
        return lo, hi, coverage_now(rule, lo, hi, k), {}
    lo, hi, now, moved = cache.sensors((tuple(pursuers), k, panels_per_metre), sensors)
    per_radius: dict[float, tuple] = {}
    plans = []
    for i in movable:
        r = float(radii[i])
        if r not in per_radius:
            def cells(r=r):
                if tracks:
                    d, graph = _decomposed(free, [hypothesis_c_target(t.points, t.half_width, r)
                                                  for t in tracks])
                else:
                    d, graph = cache.bare(lambda: _decomposed(free))
                cents = np.array([c.centroid for c in d.cells]).reshape(-1, 2)
                observe = {c.index: frozenset(tracks[j].track_id for j in c.label)
                           for c in d.cells}
                return _Cells(d, heading_intervals(boundary, rule, cents, np.full(len(cents), r)),
                              graph, observe, [c.index for c in d.cells])
            key = _cells_key(r, tracks, panels_per_metre)
            per_radius[r] = key, cache.get(key, cells)
        key, entry = per_radius[r]
        d, (c_lo, c_hi) = entry.decomposition, entry.intervals
        start = d.locate(centres[i, 0], centres[i, 1], tolerance=0.5)
        if start is None:
            continue  # not in the free space (in collision): nothing to plan from
        ranks = None
        if np.count_nonzero(radii == r) > 1:
            # Others may be planned on these cells: the candidates' search among the
            # sensors' interval ends is made once for them all (the moved sensor's own ends
            # are then taken off).
            ranks = cache.ranks(key, lambda c_lo=c_lo, c_hi=c_hi: end_ranks(lo, hi, c_lo, c_hi))
        gains = gains_from_intervals(rule, lo, hi, k, i, c_lo, c_hi, now=now, ranks=ranks,
                                     moved=moved)
        gain = dict(zip(entry.indices, gains.tolist()))
        observe = entry.observe
        channel = best_channel(d.links, start, tuple(centres[i]), gain, observe, weights,
                               entry.graph)
        waypoints = smooth_waypoints(d.free, centres[i], channel_waypoints(d.links,
                                                                           channel.cells))
        plans.append(DetectionPlan(i, channel, tuple(waypoints), d))
    return plans
